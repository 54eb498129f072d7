"""The paper's metrics from a log, or online as a trial runs (:class:`OnlineMetrics`): e_CT,
d and the cluster-centre offset; and a trial's report.

Computed from ground truth (``plant/truth``), not from the controller's
estimates, so a bad estimator cannot flatter itself. Definitions follow
Sec. VI: statistics are taken after the box first reaches the line (|e_CT|
below ``reach_band_m`` or a sign change).

``settled`` means it reached the line and the mean |e_CT| over the last
``settle_window_s`` stayed within the scenario's ``trial.converge_band_m``
(this was ``converged`` before progress was measured). ``converged`` means
settled AND travelled the path (:func:`travelled`): a box that sits on the
line where it started has not been transported. ``progress_m`` is how far
the box moved along the path (arc length at the end minus at the start),
``progress_frac`` that as a fraction of the path that lay ahead of it. Each truth is
projected within a window around the last one's arc length
(:meth:`control.path.Path.project_near`), so on a closed loop the end is not the start.

:func:`trial_report` adds what the run events say (channels
``<run>/events/<source>``): which processes died, the controller's holds
and the trial's end reason; ``testbed run`` and ``testbed analyze`` print it.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import IO, Any

import numpy as np

from control.architecture import robots_in_object_frame
from control.cluster import SingularConfigurationError
from control.formation import Formation, push_frame
from testbed.mcaplog import read_messages
from testbed.messages import RunEvent, TruthState
from testbed.scenario import Scenario, build_path
from testbed.shapes import BODY_NAMES, object_masses, object_pose

# The paper's trial 1 (Sec. VI)
PAPER_TRIAL1 = {"mean_ect_m": -0.17, "rms_ect_m": 0.21, "d_offset_m": 0.13, "d_rms_m": 0.17,
                "yc_offset_m": 0.47}


@dataclass(frozen=True, slots=True)
class Series:
    t_s: np.ndarray
    e_ct_m: np.ndarray
    d_m: np.ndarray
    y_c_m: np.ndarray
    progress_m: np.ndarray
    box: np.ndarray  # (n, 3) world poses


# A trial travelled the path when the box covered this fraction of the path ahead of it.
# The controller stops end_tolerance_m short of the end (0.3 m of the paper trial's 11 m,
# i.e. at 97 %) and decides that on the tracker's estimate (sigma 0.2 m), so the truth may
# stop a few tenths earlier still; 0.9 leaves ~1 m for both on that path, while a stalled
# push (2 %) or a trial cut off half-way fails it. Short paths, where the end tolerance
# alone is more than 10 %, pass by reaching the end instead (see travelled()).
TRAVELLED_FRAC = 0.9


@dataclass(frozen=True, slots=True)
class TrialMetrics:
    reached: bool
    converged: bool  # settled and travelled the path
    t_reach_s: float
    mean_ect_m: float
    rms_ect_m: float
    d_offset_m: float
    d_rms_m: float
    yc_offset_m: float
    final_ect_m: float
    progress_m: float  # along the path: arc length at the end minus at the start
    duration_s: float
    settled: bool = False  # on the line at the end (the former meaning of converged)
    travelled: bool = False
    progress_frac: float = math.nan  # progress_m / (path length - arc length at the start)
    start_s_m: float = math.nan  # arc length of the box's projection at the start ...
    final_s_m: float = math.nan  # ... and at the end
    path_length_m: float = math.nan

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def progress_fraction(start_s_m: float, final_s_m: float, length_m: float) -> float:
    """Fraction of the path ahead of the box at the start that it covered.

    >>> progress_fraction(1.0, 11.7, 12.0)   # the paper trial: from s = 1 m to where it stops
    0.9727272727272727
    >>> round(progress_fraction(1.0, 1.2, 12.0), 3)   # a stalled push
    0.018
    """
    ahead = length_m - start_s_m
    return (final_s_m - start_s_m) / ahead if ahead > 0 else math.nan


def travelled(start_s_m: float, final_s_m: float, length_m: float, end_tolerance_m: float,
              band_m: float, frac: float = TRAVELLED_FRAC) -> bool:
    """The box covered ``frac`` of the path ahead of it, or reached the end.

    "Reached the end": within ``band_m`` (the scenario's converge band) of
    where the path law stops, ``length - end_tolerance``.

    >>> travelled(1.0, 10.95, 12.0, 0.3, 0.3), travelled(1.0, 1.2, 12.0, 0.3, 0.3)
    (True, False)
    >>> travelled(1.0, 2.45, 3.0, 0.3, 0.3)   # a 2 m task: 72 % covered, but at the end
    True
    """
    f = progress_fraction(start_s_m, final_s_m, length_m)
    return bool(final_s_m >= length_m - end_tolerance_m - band_m or f >= frac)


class OnlineMetrics:
    """The metrics' inputs gathered as a trial runs: one series row per plant truth and
    the run events, in log-time order (what :func:`trial_report` reads back from a log).

    :func:`series_from_truth` and :func:`trial_report` go through this same class, so
    a trial's online metrics equal those of its log exactly, not to rounding: every
    float is computed by the same operations from the same values (the codec carries
    float64 unchanged), and the statistics are taken over the whole series at the end
    (running sums would round differently). Fed as the simulation driver publishes:
    its clock never goes back, so publish order is the log's log-time order (ties in
    file order, which is publish order).
    """

    def __init__(self, sc: Scenario) -> None:
        self.sc = sc
        self._path = build_path(sc.path)
        # the controller's formation (testbed.placement): its cluster gives d and y_c, in its
        # push frame; the paper's two robots: TwoRobotCluster's numbers exactly
        self._formation = metrics_formation(sc)
        self._cluster = self._formation.cluster() if self._formation is not None else None
        self._names = [f"robot_{i}" for i in sc.robot_ids]
        self._masses = object_masses(sc.object_spec)  # the object: its bodies' mass centre
        self._parts = BODY_NAMES[:len(self._masses)]
        self._rows: list[tuple[float, ...]] = []
        self._t0: int | None = None
        self._s_prev: float | None = None  # the last truth's progress along the path
        self.events: list[tuple[int, str, RunEvent]] = []

    def truth(self, ts: TruthState) -> None:
        """One plant truth (the caller checks it is the plant's)."""
        if self._t0 is None:
            self._t0 = ts.stamp_ns  # the first truth's stamp, even one skipped below
        by = {b.name: b for b in ts.bodies}
        if any(n not in by for n in (*self._parts, *self._names)):
            return  # not a truth of this scenario's bodies (a forged one under the name)
        pose = object_pose([(by[n].x_m, by[n].y_m, by[n].heading_rad) for n in self._parts],
                           self._masses)
        # windowed on the last truth's progress: a closed loop's end is not its start
        proj = self._path.project_near(pose[0], pose[1], self._s_prev)
        self._s_prev = proj.s_m
        if self._cluster is None:  # no cluster to measure: the object's path metrics only
            self._rows.append(((ts.stamp_ns - self._t0) * 1e-9, proj.e_ct_m, math.nan,
                               math.nan, proj.s_m, *pose))
            return
        assert self._formation is not None
        try:
            c = self._cluster.forward(robots_in_object_frame(
                [(by[n].x_m, by[n].y_m, by[n].heading_rad) for n in self._names],
                push_frame(pose, self._formation.direction_rad)))
        except SingularConfigurationError:
            return
        self._rows.append(((ts.stamp_ns - self._t0) * 1e-9, proj.e_ct_m, c[3], c[1], proj.s_m,
                           *pose))

    def event(self, log_time_ns: int, source: str, ev: RunEvent) -> None:
        """One run event from ``<run>/events/<source>``, in log-time order."""
        self.events.append((log_time_ns, source, ev))

    def series(self) -> Series:
        a = np.array(self._rows) if self._rows else np.zeros((0, 8))
        return Series(a[:, 0], a[:, 1], a[:, 2], a[:, 3], a[:, 4], a[:, 5:8])

    def metrics(self) -> TrialMetrics:
        return metrics(self.series(), self.sc)

    def report(self) -> TrialReport:
        return TrialReport(self.metrics(), summarize_events(self.events))


def series_from_truth(truths: list[TruthState], sc: Scenario) -> Series:
    acc = OnlineMetrics(sc)
    for ts in truths:
        acc.truth(ts)
    return acc.series()


def metrics_formation(sc: Scenario) -> Formation | None:
    """The formation whose d and y_c the metrics measure: the built-in controller's
    (testbed.placement.formation_for); None where it has none (one robot, a start it
    cannot make a formation of: a scenario for a controller of the user's own)."""
    from testbed.config import ConfigError
    from testbed.placement import formation_for

    if sc.robots < 2:
        return None
    try:
        return formation_for(sc)
    except (ConfigError, ValueError):
        return None


def d_setpoint(sc: Scenario) -> float:
    """The cluster size d's set point [m]: the formation's, ``controller.c_d[3]`` for the
    paper's two robots; nan without a formation."""
    fm = metrics_formation(sc)
    if fm is None:
        return math.nan
    return sc.controller.c_d[3] if fm.c_d is None else fm.c_d[3]


def metrics(s: Series, sc: Scenario, reach_band_m: float = 0.05,
            settle_window_s: float = 10.0) -> TrialMetrics:
    nan = math.nan
    length = float(build_path(sc.path).length_m)
    if len(s.t_s) == 0:
        return TrialMetrics(False, False, nan, nan, nan, nan, nan, nan, nan, nan, 0.0,
                            path_length_m=length)
    s0, s1 = float(s.progress_m[0]), float(s.progress_m[-1])
    went = travelled(s0, s1, length, sc.controller.path.end_tolerance_m,
                     sc.trial.converge_band_m)
    e = s.e_ct_m
    sign0 = np.sign(e[0])
    hit = np.nonzero((np.abs(e) < reach_band_m) | (np.sign(e) != sign0))[0]
    d_set = d_setpoint(sc)
    t_reach = mean_e = rms_e = d_off = d_rms = yc_off = nan
    settled = False
    if len(hit):
        k = int(hit[0])
        after = slice(k, None)
        window = s.t_s >= s.t_s[-1] - settle_window_s
        settled = bool(np.mean(np.abs(e[window])) <= sc.trial.converge_band_m)
        d_err = s.d_m[after] - d_set
        t_reach, mean_e = float(s.t_s[k]), float(np.mean(e[after]))
        rms_e = float(np.sqrt(np.mean(e[after] ** 2)))
        d_off, d_rms = float(np.mean(d_err)), float(np.sqrt(np.mean(d_err**2)))
        yc_off = float(np.mean(s.y_c_m[after]))
    return TrialMetrics(
        bool(len(hit)), settled and went, t_reach, mean_e, rms_e, d_off, d_rms, yc_off,
        float(e[-1]), s1 - s0, float(s.t_s[-1]), settled=settled, travelled=went,
        progress_frac=progress_fraction(s0, s1, length), start_s_m=s0, final_s_m=s1,
        path_length_m=length)


def truths_from_log(stream: IO[bytes], run_prefix: str | None = None) -> list[TruthState]:
    """The plant's ground truth: only what the plant published (a log also holds whatever
    else arrived on the key, forged or fuzzed, as it came)."""
    out = []
    for rec, msg in read_messages(stream):
        if isinstance(msg, TruthState) and is_plant_truth(rec.topic, rec.publisher):
            if run_prefix is None or rec.topic.startswith(run_prefix):
                out.append(msg)
    return out


def is_plant_truth(topic: str, publisher: str) -> bool:
    """The plant's own truth ("": logs before channels named their publisher)."""
    return topic.endswith("/plant/truth") and publisher in ("plant", "")


@dataclass(frozen=True, slots=True)
class EventSummary:
    """What a trial's run events say.

    ``deaths``: processes lost or killed before the trial's end (in order);
    ``back``: those of them that came up again. ``holds``: how often the
    controller went from running to holding after it first ran (the wait for
    first data is not a hold); ``held_s``: their total time; ``hold_kinds``:
    each hold's first reason up to its colon (e.g. ``stalled``);
    ``held_at_end``: the reason of a hold still on at the end, else "".
    ``end``: the reason of the trial's end event ("" if the log has none).
    ``phases``: the task state machine's phases (control.task) as the controller entered
    them, each with its time [s after the first event]; empty without the task.
    """

    end: str = ""
    deaths: tuple[str, ...] = ()
    back: tuple[str, ...] = ()
    holds: int = 0
    held_s: float = 0.0
    hold_kinds: tuple[str, ...] = ()
    held_at_end: str = ""
    phases: tuple[tuple[str, float], ...] = ()


_DEATH_WORDS = ("lost", "killed")  # recorder "<n> lost", drivers "<n> killed (scenario event)"
_BACK_WORDS = ("up", "restarted", "back")  # recorder "<n> up", "<n> restarted (...)", "<n> back"


def summarize_events(events: list[tuple[int, str, RunEvent]]) -> EventSummary:
    """``events`` = (log time [ns], source, event) in log-time order.

    >>> ev = lambda k, d: RunEvent(0, 0, k, d)
    >>> s = summarize_events([(0, "driver", ev("trial", "start")),
    ...     (0, "controller", ev("hold", "stale: box")), (2 * 10**8, "controller", ev("resume", "")),
    ...     (5 * 10**9, "driver", ev("process", "robot_1 killed (scenario event)")),
    ...     (5 * 10**9, "controller", ev("hold", "peer lost: robot_1")),
    ...     (9 * 10**9, "controller", ev("hold", "stale: force_1")),
    ...     (10 * 10**9, "controller", ev("resume", "")),
    ...     (30 * 10**9, "controller", ev("hold", "stalled: no progress at 150 N for 5.0 s")),
    ...     (40 * 10**9, "driver", ev("trial", "end: timeout")),
    ...     (41 * 10**9, "recorder", ev("process", "plant lost"))])
    >>> s.end, s.deaths, s.holds, s.held_s, s.hold_kinds, s.held_at_end[:8]
    ('timeout', ('robot_1',), 2, 15.0, ('peer lost', 'stalled'), 'stalled:')
    >>> summarize_events([(0, "driver", ev("trial", "start")),
    ...     (10**8, "controller", ev("task", "START -> APPROACH: mission start")),
    ...     (4 * 10**10, "controller", ev("task", "robot_1: at its standoff pose")),
    ...     (5 * 10**10, "controller", ev("task", "APPROACH -> ENGAGE: all robots at ..."))]).phases
    (('APPROACH', 0.1), ('ENGAGE', 50.0))
    """
    end, end_ns = "", None
    deaths: list[str] = []
    back: list[str] = []
    down: set[str] = set()
    ran = False
    holds, held_ns = 0, 0
    kinds: list[str] = []
    hold_since: int | None = None
    hold_reason = ""
    last_ns = 0
    phases: list[tuple[str, float]] = []
    t0_ns = events[0][0] if events else 0
    for t_ns, source, ev in events:
        if end_ns is not None:
            break  # what follows the end (processes stopping) is not part of the trial
        last_ns = t_ns
        if ev.kind == "trial" and ev.detail.startswith("end"):
            end, end_ns = ev.detail.partition(":")[2].strip(), t_ns
        elif ev.kind in ("process", "death", "recovery"):
            name, _, rest = ev.detail.partition(" ")
            word = rest.split(" ")[0] if rest else ""
            if ev.kind == "death" or word in _DEATH_WORDS:
                if name not in down:
                    down.add(name)
                    if name not in deaths:
                        deaths.append(name)
            elif (ev.kind == "recovery" or word in _BACK_WORDS) and name in down:
                down.discard(name)
                if name not in back:
                    back.append(name)
        elif source == "controller" and ev.kind == "task" and "->" in ev.detail:
            phases.append((ev.detail.split("->", 1)[1].split(":")[0].strip(), (t_ns - t0_ns) / 1e9))
        elif source == "controller" and ev.kind == "resume":
            if hold_since is not None and ran:
                held_ns += t_ns - hold_since
            ran, hold_since = True, None
        elif source == "controller" and ev.kind == "hold":
            if hold_since is None and ran:
                holds += 1
                kinds.append(ev.detail.split(":")[0])
            if hold_since is None:
                hold_since = t_ns
            hold_reason = ev.detail
    if hold_since is not None and ran:
        held_ns += (end_ns if end_ns is not None else last_ns) - hold_since
    return EventSummary(end, tuple(deaths), tuple(b for b in back if b not in down), holds,
                        held_ns / 1e9, tuple(kinds), hold_reason if hold_since is not None else "",
                        tuple(phases))


@dataclass(frozen=True, slots=True)
class TrialReport:
    """A trial's metrics (truth-based) and what its run events say."""

    metrics: TrialMetrics
    events: EventSummary = field(default_factory=EventSummary)

    @property
    def stalled(self) -> bool:
        return "stalled" in self.events.hold_kinds

    def as_dict(self) -> dict[str, Any]:
        return {**self.metrics.as_dict(), **asdict(self.events)}


def trial_report(stream: IO[bytes], sc: Scenario | None = None) -> TrialReport:
    """The full report of one trial from its MCAP stream (one pass over the log), from the
    plant's own truth as :func:`truths_from_log` reads it (a forged truth on the key from
    another publisher is not the trial's).

    ``sc``: the scenario; None = the one stored in the log's metadata.
    """
    from testbed.mcaplog import read_metadata
    from testbed.scenario import scenario_from_metadata

    if sc is None:
        sc = scenario_from_metadata(read_metadata(stream))
        stream.seek(0)
    acc = OnlineMetrics(sc)
    for rec, msg in read_messages(stream):
        if isinstance(msg, TruthState) and is_plant_truth(rec.topic, rec.publisher):
            acc.truth(msg)
        elif isinstance(msg, RunEvent) and "/events/" in rec.topic:
            acc.event(rec.log_time_ns, rec.topic.rsplit("/", 1)[-1], msg)
    return acc.report()


def _num(v: float | None, signed: bool = True) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "—"
    return f"{v:+.2f}" if signed else f"{v:.2f}"


def metrics_table(rows: list[tuple[str, TrialReport | TrialMetrics]]) -> list[list[str]]:
    """Rows for printing under :data:`TABLE_HEADER`: the paper's trial 1 first, then each trial.

    A bare :class:`TrialMetrics` (no log events) shows "—" in the event columns.
    """
    p = PAPER_TRIAL1
    dash = "—"
    table = [["paper trial 1", _num(p["mean_ect_m"]), _num(p["rms_ect_m"], False),
              _num(p["d_offset_m"]), _num(p["d_rms_m"], False), _num(p["yc_offset_m"]), dash,
              dash, "yes", "yes", dash, dash, dash]]
    for name, r in rows:
        m = r.metrics if isinstance(r, TrialReport) else r
        ev = r.events if isinstance(r, TrialReport) else None
        prog = dash if math.isnan(m.progress_m) else (
            f"{m.progress_m:.1f}" + ("" if math.isnan(m.progress_frac)
                                     else f" ({100 * m.progress_frac:.0f}%)"))
        if ev is None:
            holds = deaths = end = dash
        else:
            holds = f"{ev.holds} ({ev.held_s:.1f})" if ev.holds else "0"
            if ev.holds:
                holds += ": " + ", ".join(dict.fromkeys(ev.hold_kinds))
            deaths = ", ".join(d + (" (back)" if d in ev.back else "") for d in ev.deaths) or dash
            end = ev.end or dash
            if ev.phases:  # the task's last phase: PARKED when the mission was done
                end += f" ({ev.phases[-1][0]})"
            if ev.held_at_end:
                end += f"; held: {ev.held_at_end.split(':')[0]}"
        table.append([name, _num(m.mean_ect_m), _num(m.rms_ect_m, False), _num(m.d_offset_m),
                      _num(m.d_rms_m, False), _num(m.yc_offset_m),
                      f"{m.t_reach_s:.1f}" if m.reached else dash, prog,
                      "yes" if m.settled else "NO", "yes" if m.converged else "NO", holds,
                      deaths, end])
    return table


TABLE_HEADER = ["trial", "mean e_CT [m]", "RMS e_CT [m]", "d offset [m]", "RMS d err [m]",
                "y_c offset [m]", "t reach [s]", "progress [m] (%)", "settled",
                "converged", "holds (held [s])", "deaths", "end"]
