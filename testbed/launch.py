"""Running trials: the simulation runtime and the Zenoh runtime (one process per node).

Both end a trial when the controller reports the end of the path or at
``run.duration_s``, write one MCAP per trial, and return its metrics.
"""

from __future__ import annotations

import io
import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from testbed import keys
from testbed.analysis import (
    EventSummary,
    OnlineMetrics,
    TrialMetrics,
    is_plant_truth,
    metrics,
    series_from_truth,
    truths_from_log,
)
from testbed.codec import DecodeError, decode
from testbed.impair import LinkTable
from testbed.mcaplog import McapLog, McapSink
from testbed.messages import ControllerStatus, RunEvent, TruthState
from testbed.node import Node, Out
from testbed.nodes import build_node, check_scenario, external, role_of
from testbed.recorder import run_metadata
from testbed.scenario import EventConfig, Scenario, for_trial, load_scenario, node_names
from testbed.sim import SimDriver

Progress = Callable[[float, ControllerStatus | None], None]


class LaunchError(RuntimeError):
    """A run that could not start or go on (a process that did not come up, an external
    node that never joined): told in one line by the CLI, with where to look."""


@dataclass
class TrialOutcome:
    """One trial's result; ``deaths`` lists every process that died, ``recovered`` those of
    them that came back (a scenario restart) before the trial ended."""

    trial: int
    mcap: Path | None
    metrics: TrialMetrics
    wall_s: float
    sim_s: float
    ended: str
    deaths: list[str] = field(default_factory=list)
    last_status: ControllerStatus | None = None
    recovered: list[str] = field(default_factory=list)
    events: EventSummary | None = None  # the run events' summary (sim runtime: online)

    @property
    def ok(self) -> bool:
        """The exit-code rule: converged, and every death recovered (README, Faults)."""
        return self.metrics.converged and set(self.deaths) <= set(self.recovered)


def admin_messages(run_id: str, ev: EventConfig, now_ns: int, seqs: dict[str, int]) -> list[Out]:
    """A scenario ``set`` or ``impair`` event as the admin message both runtimes send."""
    from testbed.messages import ImpairmentUpdate, ParamUpdate

    def seq(key: str) -> int:
        seqs[key] = seqs.get(key, -1) + 1
        return seqs[key]

    if ev.action == "set":
        k = keys.admin_set(run_id)
        return [(k, ParamUpdate(now_ns, seq(k), ev.key, ev.value))]
    k = keys.impair(run_id)  # the scenario checked that an impair event names a known profile
    return [(k, ImpairmentUpdate(now_ns, seq(k), ev.sender, ev.receiver, ev.keys,
                                 ev.profile, ""))]


def describe_event(ev: EventConfig) -> str:
    if ev.action == "set":
        return f"{ev.key} = {ev.value}"
    if ev.action == "impair":
        return f"{ev.sender}->{ev.receiver} {ev.keys} = {ev.profile}"
    return ev.node


class Monitor:
    """Follows the controller status to decide when a trial is over."""

    def __init__(self) -> None:
        self.last: ControllerStatus | None = None
        self.done = False
        self.ended = ""

    def on_status(self, st: ControllerStatus) -> None:
        self.last = st
        if self.done:
            return
        if st.path_done:
            self.done, self.ended = True, "end of path"
        elif st.holding and (st.hold_reason.endswith("(no more retries)")
                             or st.hold_reason.startswith("task failed")):
            # a push that cannot move the box, a mission that failed: more of the same is
            # no experiment
            self.done, self.ended = True, st.hold_reason


_STATUS_OWNER = keys.expected(keys.status("r")).publisher


def status_from(payload: bytes, sender: str) -> ControllerStatus | None:
    """A controller status the launcher may act on: valid, and from the controller (a
    forged ``path_done`` must not end a trial); None otherwise."""
    if sender != _STATUS_OWNER:
        return None
    try:
        msg = decode(payload)
    except DecodeError:
        return None
    return msg if isinstance(msg, ControllerStatus) else None


# -- simulation runtime -------------------------------------------------------

class _TrialSink:
    """What the simulation runtime does with every publish: the log (if one is kept), the
    trial monitor, and the metrics online (:class:`~testbed.analysis.OnlineMetrics`),
    fed exactly what a reader of the log would get: the plant's truths and the run
    events, decoded from the payloads the driver sent (so what would not read back from
    the log, e.g. a runaway body's out-of-range truth, is skipped here too)."""

    def __init__(self, mlog: McapLog | None, prefix: str, monitor: Monitor, acc: OnlineMetrics,
                 record_decisions: bool) -> None:
        self.mlog, self.prefix, self.monitor, self.acc = mlog, prefix, monitor, acc
        self._rec = McapSink(mlog, prefix, record_decisions) if mlog is not None else None
        # the driver installs no link hooks when nothing records the decisions
        self.record_decisions = self._rec is not None and record_decisions
        if self._rec is not None:  # one call less per decision
            self.on_decision = self._rec.on_decision  # type: ignore[method-assign]
        self._seq: dict[str, int] = {}

    def on_publish(self, key: str, payload: bytes, msg: Any, sender: str, now_ns: int,
                   epoch: int | None = None) -> None:
        if self._rec is not None:
            self._rec.on_publish(key, payload, msg, sender, now_ns, epoch)
        kind = type(msg)  # published messages are of the registered types exactly (encode)
        if kind is ControllerStatus:
            if sender == _STATUS_OWNER:  # the trial ends on the controller's word only
                self.monitor.on_status(msg)
        elif kind is TruthState:
            if is_plant_truth(key, sender):
                read = self._read_back(payload)
                if isinstance(read, TruthState):
                    self.acc.truth(read)
        elif kind is RunEvent and "/events/" in key:
            read = self._read_back(payload)
            if isinstance(read, RunEvent):
                self.acc.event(now_ns, key.rsplit("/", 1)[-1], read)

    @staticmethod
    def _read_back(payload: bytes) -> Any:
        try:
            return decode(payload)
        except DecodeError:
            return None

    def on_decision(self, link: str, key: str, action: str, delay_s: float, now_ns: int,
                    msg_seq: int = -1, order: int = -1) -> None:
        if self._rec is not None:
            self._rec.on_decision(link, key, action, delay_s, now_ns, msg_seq, order)

    def event(self, kind: str, detail: str, now_ns: int) -> None:
        """A run event of the driver's own (``<run>/events/driver``)."""
        topic = f"{self.prefix}/events/driver"
        if self.mlog is not None:
            seq = self.mlog.next_seq(topic)
        else:
            seq = self._seq[topic] = self._seq.get(topic, -1) + 1
        ev = RunEvent(now_ns, seq, kind, detail)
        if self.mlog is not None:
            self.mlog.write_msg(topic, ev, now_ns)
        self.acc.event(now_ns, "driver", ev)


def _schedule_events(drv: SimDriver, sc: Scenario, box_pose: tuple[float, float, float],
                     say: Callable[[str, str, int], None]) -> None:
    """Scenario events: kills are the driver's; set and impair go out as admin messages,
    delivered and applied by each node's driver core exactly as under Zenoh. ``say``
    records a driver run event (kind, detail, now)."""
    seqs: dict[str, int] = {}
    for ev in sc.events:
        def fire(now: int, e: Any = ev) -> list[Out]:
            if e.action == "kill":
                drv.kill(e.node)
                say("process", f"{e.node} killed (scenario event)", now)
                return []
            if e.action == "restart":
                drv.restart(build_node(e.node, sc, box_pose))
                say("process", f"{e.node} restarted (scenario event)", now)
                return []
            say(e.action, describe_event(e), now)
            return admin_messages(sc.run.run_id, e, now, seqs)
        drv.call_at(round(ev.at_s * 1e9), fire, sender="launcher")


def run_sim_trial(sc: Scenario, box_pose: tuple[float, float, float], out: Path | None,
                  overrides: list[str] | None = None, progress: Progress | None = None,
                  record_decisions: bool = True, log: bool = True) -> TrialOutcome:
    """One trial in one process on the virtual clock (deterministic).

    The metrics and the run events' summary are computed online from the plant's truth
    (``TrialOutcome.metrics``, ``.events``): equal to :func:`testbed.analysis.trial_report`
    of the trial's log. ``log=False``: no MCAP at all (nothing is encoded for a recorder;
    the nodes' messages still cross the codec, the links and the receivers' checks, so
    the trial, and its metrics, are those of the logged run); ``out`` must then be None.
    ``log=True``: the MCAP is built in memory and written to ``out`` if given.
    """
    if not log and out is not None:
        raise ValueError(f"run_sim_trial: out={out} with log=False (no MCAP is kept)")
    t_wall = time.perf_counter()
    prefix = keys.run_prefix(sc.run.run_id)
    buf = io.BytesIO()
    mlog = None
    if log:
        md = run_metadata(sc.text, sc.run.seed, overrides or [], "sim")
        md.update(run_id=sc.run.run_id, box_pose=json.dumps(list(box_pose)))  # resim's input
        mlog = McapLog(buf, md)
    monitor = Monitor()
    acc = OnlineMetrics(sc)
    sink = _TrialSink(mlog, prefix, monitor, acc, record_decisions)
    nodes: list[Node] = [build_node(n, sc, box_pose) for n in node_names(sc)]
    drv = SimDriver(nodes, LinkTable(sc.links, sc.run.seed), sink, run_id=sc.run.run_id,
                    trust=sc.trust)
    _schedule_events(drv, sc, box_pose, sink.event)
    sink.event("trial", "start", 0)
    end_ns = round(sc.run.duration_s * 1e9)
    ended = "timeout"
    for k in range(1, int(sc.run.duration_s) + 2):
        drv.run_until(min(k * 1_000_000_000, end_ns), lambda: monitor.done)
        if progress:
            progress(drv.now_ns * 1e-9, monitor.last)
        if monitor.done:
            ended = monitor.ended
            break
        if drv.now_ns >= end_ns:
            break
    drv.stop()
    sink.event("trial", f"end: {ended}", drv.now_ns)
    if mlog is not None:
        mlog.close()
        if out is not None:
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_bytes(buf.getvalue())
    report = acc.report()
    return TrialOutcome(0, out, report.metrics, time.perf_counter() - t_wall, drv.now_ns * 1e-9,
                        ended, sorted(drv.killed), monitor.last, sorted(drv.killed - drv.dead),
                        report.events)


# -- Zenoh runtime ------------------------------------------------------------

def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class Proc:
    name: str
    popen: subprocess.Popen[bytes]
    log_path: Path


def spawn(name: str, argv: list[str], log_dir: Path) -> Proc:
    log_dir.mkdir(parents=True, exist_ok=True)
    log_path = log_dir / f"{name}.log"
    f = open(log_path, "wb")
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    p = subprocess.Popen(argv, stdout=f, stderr=subprocess.STDOUT, env=env,
                         start_new_session=True)
    f.close()
    return Proc(name, p, log_path)


def stop_all(procs: list[Proc], timeout_s: float = 5.0) -> list[str]:
    """SIGTERM every process, then SIGKILL stragglers; returns those that had to be killed."""
    for p in procs:
        if p.popen.poll() is None:
            p.popen.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + timeout_s
    killed = []
    for p in procs:
        try:
            p.popen.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.popen.kill()
            p.popen.wait()
            killed.append(p.name)
    return killed


def node_argv(name: str, scenario_path: str, overrides: list[str], trial: int, seed: int | None,
              endpoint: str, epoch_ns: int) -> list[str]:
    role_of(name)  # a known node name, or a configuration error now
    argv = [sys.executable, "-m", "testbed.nodeproc", "--node", name, "--scenario",
            scenario_path, "--trial", str(trial), "--epoch-ns", str(epoch_ns),
            "--mode", "client", "--connect", endpoint]
    if seed is not None:
        argv += ["--seed", str(seed)]
    for o in overrides:
        argv += ["--set", o]
    return argv


def _wait_alive(session: Any, run_id: str, names: list[str], timeout_s: float) -> set[str]:
    deadline = time.monotonic() + timeout_s
    seen: set[str] = set()
    while time.monotonic() < deadline and not set(names) <= seen:
        for reply in session.liveliness().get(f"{keys.run_prefix(run_id)}/alive/*", timeout=0.5):
            try:
                seen.add(str(reply.ok.key_expr).rsplit("/", 1)[-1])
            except Exception:
                pass
        time.sleep(0.05)
    return seen


class ZenohSystem:
    """A router in this process plus node processes connected to it.

    ``with ZenohSystem(...) as sys_:`` gives ``sys_.session`` (the router's
    own session, usable to publish and subscribe) and ``sys_.start(names)``.
    Everything is stopped on exit.
    """

    def __init__(self, scenario_path: str, overrides: list[str], trial: int, seed: int | None,
                 log_dir: Path, endpoint: str | None = None) -> None:
        from testbed.transport.zenoh import Router

        self.scenario_path, self.overrides, self.trial, self.seed = scenario_path, overrides, trial, seed
        self.sc, _ = for_trial(load_scenario(scenario_path, overrides), trial, seed)
        check_scenario(self.sc)  # an unknown implementation fails here, not in a node process
        self.run_id = self.sc.run.run_id
        self.endpoint = endpoint or f"tcp/127.0.0.1:{free_port()}"
        self.log_dir = log_dir
        self.procs: list[Proc] = []  # every process started, restarts included
        self.epoch_ns = time.time_ns()
        self._router = Router((self.endpoint,))
        self.session: Any = None
        self._seqs: dict[str, int] = {}
        self._attachment = b""
        self.recorder_closed = False  # the recorder exited by itself, log closed

    def __enter__(self) -> ZenohSystem:
        from testbed.core import attachment

        self.session = self._router.__enter__()
        self._attachment = attachment("launcher", time.time_ns())
        return self

    def __exit__(self, *exc: object) -> None:
        try:
            stop_all([p for p in self.procs if p.name != "recorder"])
            rec = [p for p in self.procs if p.name == "recorder"]
            killed = stop_all(rec)
            self.recorder_closed = bool(rec) and not killed and all(
                p.popen.returncode == 0 for p in rec)
        finally:
            self._router.__exit__(*exc)

    def start_recorder(self, out: Path) -> None:
        argv = [sys.executable, "-m", "testbed.recorder", "--run", self.run_id, "--out", str(out),
                "--scenario", self.scenario_path, "--seed", str(self.sc.run.seed),
                "--mode", "client", "--connect", self.endpoint]
        for o in self.overrides:
            argv += ["--set", o]
        out.parent.mkdir(parents=True, exist_ok=True)
        self.procs.append(spawn("recorder", argv, self.log_dir))
        if "recorder" not in self.wait_alive(["recorder"], 20.0):
            raise LaunchError(f"recorder did not come up; see {self.log_dir}/recorder.log")

    def start(self, names: list[str], timeout_s: float = 30.0) -> None:
        for n in names:
            self.procs.append(spawn(n, node_argv(n, self.scenario_path, self.overrides, self.trial,
                                                 self.seed, self.endpoint, self.epoch_ns),
                                    self.log_dir))
        missing = sorted(set(names) - self.wait_alive(names, timeout_s))
        if missing:
            raise LaunchError(f"nodes did not come up: {missing}; see {self.log_dir}")

    def restart(self, name: str) -> None:
        """Start a node again (after a kill): a new process, a new publisher session."""
        self.kill(name)
        self.procs.append(spawn(name, node_argv(name, self.scenario_path, self.overrides,
                                                self.trial, self.seed, self.endpoint,
                                                self.epoch_ns), self.log_dir))

    def wait_alive(self, names: list[str], timeout_s: float) -> set[str]:
        """Wait until every name holds a liveliness token; stops early (with an error naming
        the process and its log's last line) when one of them exits instead."""
        deadline = time.monotonic() + timeout_s
        seen: set[str] = set()
        while time.monotonic() < deadline and not set(names) <= seen:
            seen |= _wait_alive(self.session, self.run_id, names, 0.2)
            for p in self.current():
                if p.name in names and p.name not in seen and p.popen.poll() is not None:
                    tail = p.log_path.read_text(errors="replace").strip().splitlines()[-1:] \
                        if p.log_path.exists() else []
                    raise LaunchError(f"{p.name} exited with code {p.popen.returncode} before "
                                       f"it came up: {' '.join(tail) or 'no output'} "
                                       f"(log {p.log_path})")
        return seen

    def current(self) -> list[Proc]:
        """The latest process of each name."""
        return list({p.name: p for p in self.procs}.values())

    def kill(self, name: str, sig: int = signal.SIGKILL) -> None:
        for p in self.procs:
            if p.name == name and p.popen.poll() is None:
                os.kill(p.popen.pid, sig)
                p.popen.wait(5)

    def dead(self) -> list[str]:
        """Names whose latest process has exited."""
        return [p.name for p in self.current() if p.popen.poll() is not None]

    def publish(self, outs: list[Out]) -> None:
        from testbed.codec import encode

        for key, msg in outs:
            self.session.put(key, encode(msg), attachment=self._attachment)

    def event(self, kind: str, detail: str) -> None:
        """A launcher run event (recorded like any node's)."""
        k = keys.events(self.run_id, "launcher")
        self._seqs[k] = self._seqs.get(k, -1) + 1
        self.publish([(k, RunEvent(time.time_ns(), self._seqs[k], kind, detail))])


def _read_metrics(out: Path, sc: Scenario, recorder_ok: bool) -> tuple[TrialMetrics, str]:
    """Metrics from the trial's log; a log its recorder did not close is recovered first
    (the damaged file is kept beside it)."""
    from testbed.recover import recover

    note = ""
    if not recorder_ok:
        damaged = out.with_name(out.stem + ".damaged" + out.suffix)
        os.replace(out, damaged)
        n = recover(str(damaged), str(out))
        note = f"recorder did not close the log: recovered {n} messages (damaged file {damaged})"
    try:
        with open(out, "rb") as f:
            return metrics(series_from_truth(truths_from_log(f), sc), sc), note
    except Exception as exc:  # a log that still does not read: no metrics, say why
        if recorder_ok:
            return _read_metrics(out, sc, False)
        return metrics(series_from_truth([], sc), sc), f"{note}; unreadable: {exc}"


def run_zenoh_trial(scenario_path: str, overrides: list[str], trial: int, seed: int | None,
                    out: Path, progress: Progress | None = None,
                    kill_after: dict[str, float] | None = None,
                    say: Callable[[str], None] | None = None,
                    hook: Callable[[ZenohSystem, float], None] | None = None,
                    endpoint: str | None = None) -> TrialOutcome:
    """One trial as separate OS processes over Zenoh on loopback.

    The launcher's own session is the router (``tcp/127.0.0.1:<free port>``);
    every node connects to it in client mode with scouting off. The
    scenario's ``[[events]]`` run here on the wall clock from the trial's
    start: ``kill`` SIGKILLs the process, ``restart`` starts it again, ``set``
    and ``impair`` go out as admin messages. ``kill_after`` maps node names to
    seconds after start to SIGKILL them (tests). Deaths and recoveries are
    told to ``say`` and recorded as run events when liveliness reports them.
    ``hook(system, elapsed_s)`` is called every loop (benches: sample processes, inject).
    A role whose ``module`` is ``"external"`` is not started: the launcher tells ``say``
    where to connect and waits for its liveliness token (``endpoint`` fixes the router's).
    """
    from testbed.transport.zenoh import LivelinessWatch, Subscriber

    t_wall = time.perf_counter()
    monitor = Monitor()
    ended = "timeout"
    deaths: list[str] = []
    recovered: list[str] = []
    say = say or (lambda text: None)
    with ZenohSystem(scenario_path, overrides, trial, seed, out.parent / f"{out.stem}-logs",
                     endpoint) as zs:
        sc = zs.sc
        status_sub = Subscriber(zs.session, keys.status(zs.run_id))
        alive = LivelinessWatch(zs.session, zs.run_id)
        try:
            zs.start_recorder(out)
            outside = [n for n in node_names(sc) if external(sc, n)]
            zs.start([n for n in node_names(sc) if n not in outside])
            if outside:
                say(f"trial {trial + 1}: waiting for {', '.join(outside)} (external) on "
                    f"{zs.endpoint}, run {zs.run_id}")
                missing = sorted(set(outside) - zs.wait_alive(outside, 60.0))
                if missing:
                    raise LaunchError(f"external {', '.join(missing)} did not join run "
                                       f"{zs.run_id} at {zs.endpoint} within 60 s")
            start = time.monotonic()
            elapsed = 0.0
            zs.event("trial", "start")
            timeline = sorted([(ev.at_s, i, ev) for i, ev in enumerate(sc.events)]
                              + [(at, -1, name) for name, at in (kill_after or {}).items()],
                              key=lambda x: (x[0], x[1]))
            admin_seqs: dict[str, int] = {}
            lost_at: dict[str, float] = {}
            next_report = start
            last_status = start
            forged = 0
            while True:
                now = time.monotonic()
                elapsed = now - start
                for _, _, payload, sender in status_sub.drain():
                    msg = status_from(payload, sender)
                    if msg is None:
                        forged += 1
                        if forged == 1:  # the first at once; the count at the end
                            zs.event("rejected", f"controller status from {sender!r} ignored")
                        continue
                    monitor.on_status(msg)
                    last_status = now
                while timeline and elapsed >= timeline[0][0]:
                    _, _, ev = timeline.pop(0)
                    if isinstance(ev, str) or ev.action == "kill":
                        name = ev if isinstance(ev, str) else ev.node
                        zs.kill(name)
                        zs.event("process", f"{name} killed (scenario event)")
                    elif ev.action == "restart":
                        zs.restart(ev.node)
                        zs.event("process", f"{ev.node} restarted (scenario event)")
                    else:
                        zs.event(ev.action, describe_event(ev))
                        zs.publish(admin_messages(zs.run_id, ev, time.time_ns(), admin_seqs))
                for _, name, up in alive.drain():
                    if not up and name not in lost_at:
                        lost_at[name] = elapsed
                        if name not in deaths:
                            deaths.append(name)
                        say(f"trial {trial + 1}: {name} lost at t={elapsed:.1f} s")
                        zs.event("death", f"{name} lost (liveliness)")
                    elif up and name in lost_at:
                        gone = elapsed - lost_at.pop(name)
                        if name not in recovered:
                            recovered.append(name)
                        say(f"trial {trial + 1}: {name} back at t={elapsed:.1f} s "
                            f"(after {gone:.1f} s)")
                        zs.event("recovery", f"{name} back after {gone:.2f} s")
                for name in zs.dead():  # exited without liveliness noticing yet
                    if name not in deaths:
                        deaths.append(name)
                if hook is not None:
                    hook(zs, elapsed)
                if progress and now >= next_report:
                    # a status older than a second says nothing about now
                    progress(elapsed, monitor.last if now - last_status < 1.0 else None)
                    next_report += 1.0
                if monitor.done:
                    ended = monitor.ended
                    break
                if elapsed >= sc.run.duration_s:
                    break
                if "recorder" in zs.dead():
                    ended = "recorder died"
                    break
                time.sleep(0.02)
            recovered = [n for n in recovered if n not in lost_at]  # lost again: not recovered
            if forged:
                zs.event("rejected", f"{forged} controller statuses not from the controller")
            zs.event("trial", f"end: {ended}")
            time.sleep(0.3)  # let the recorder take the last messages
        finally:
            alive.close()
            status_sub.close()
    m, note = _read_metrics(out, sc, zs.recorder_closed)
    if note:
        ended = f"{ended}; {note}"
    wall = time.perf_counter() - t_wall
    return TrialOutcome(trial, out, m, wall, elapsed, ended, sorted(deaths), monitor.last,
                        sorted(recovered))
