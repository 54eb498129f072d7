"""The ``testbed`` command: run trials, run one node, record, inspect, inject."""

from __future__ import annotations

import argparse
import dataclasses
import math
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

from testbed.config import ConfigError

N = TypeVar("N", int, float)


def _print_metrics(title: str, rows: list[tuple[str, Any]]) -> None:
    from rich.console import Console
    from rich.markup import escape
    from rich.measure import Measurement
    from rich.table import Table

    from testbed.analysis import TABLE_HEADER, metrics_table

    table = Table(title=escape(title))
    for h in TABLE_HEADER:
        table.add_column(escape(h))  # "[m]" is rich markup otherwise, and vanishes
    for row in metrics_table(rows):
        table.add_row(*map(escape, row))
    # 13 columns do not fit 80: print them whole (the terminal wraps long lines) rather
    # than squeeze every number to "…"
    console = Console()
    natural = Measurement.get(console, console.options.update(width=1000), table).maximum
    Console(width=max(console.width, natural)).print(table)
    for name, r in rows:  # the task's phases, when it ran: when each began
        phases = getattr(getattr(r, "events", None), "phases", ())
        if phases:
            console.print(escape(f"{name} phases: " + ", ".join(f"{p} {t:.1f} s" for p, t in phases)))


def _report(res: Any, sc: Any) -> Any:
    """A trial's report (:func:`testbed.analysis.trial_report`) from its log; from the
    outcome alone when there is no log or it does not read."""
    from testbed.analysis import EventSummary, TrialReport, trial_report

    if getattr(res, "events", None) is not None:  # the simulation runtime's, equal to the log's
        return TrialReport(res.metrics, res.events)
    if res.mcap is not None and Path(res.mcap).exists():
        try:
            with open(res.mcap, "rb") as f:
                return trial_report(f, sc)
        except Exception:  # whatever broke the log, the table still prints
            pass
    return TrialReport(res.metrics, EventSummary(end=res.ended, deaths=tuple(res.deaths),
                                                 back=tuple(getattr(res, "recovered", ()))))


def _converged_note(sc: Any) -> str:
    from testbed.analysis import TRAVELLED_FRAC

    return (f"settled: mean |e_CT| over the last 10 s within {sc.trial.converge_band_m} m; "
            f"converged: settled and travelled the path (>= {TRAVELLED_FRAC:.0%} of the path "
            "ahead of the box, or reached its end). holds: after the controller first ran.")


class CliError(Exception):
    """A failure the user can fix, told in one line with exit code 2 (see :func:`_guard`)."""


class LogError(CliError):
    """A file that is not a readable MCAP log."""


MCAP_MAGIC = b"\x89MCAP0\r\n"


def _log_errors() -> tuple[type[BaseException], ...]:
    """What the MCAP reader raises on damaged bytes (found by corrupting logs: record lengths
    out of range, chunks that do not decompress, indexes that point nowhere, cut records)."""
    import struct

    from mcap.exceptions import McapError

    errors: tuple[type[BaseException], ...] = (McapError, struct.error, EOFError, KeyError,
                                               IndexError, ValueError, OverflowError)
    try:
        from zstandard import ZstdError

        errors += (ZstdError,)
    except ImportError:  # pragma: no cover - mcap needs it for our zstd chunks
        pass
    return errors


def read_log(path: str) -> tuple[bytes, list[Any]]:
    """A log's bytes and records (:class:`testbed.mcaplog.Record`), read once through, or
    :class:`LogError` naming the file and what to do: so a damaged file is one line, and what
    fails after this is a bug with its traceback."""
    import io

    from testbed.mcaplog import read_metadata, read_records

    data = Path(path).read_bytes()
    if not data:
        raise LogError(f"{path}: empty file, not an MCAP log")
    if not data.startswith(MCAP_MAGIC):
        raise LogError(f"{path}: not an MCAP file (it does not start with MCAP's magic bytes)")
    try:
        recs = list(read_records(io.BytesIO(data)))
        read_metadata(io.BytesIO(data))
    except _log_errors() as exc:
        why = f"{type(exc).__name__}: {exc}"
        raise LogError(f"{path}: damaged MCAP log ({why[:90]}); if its recorder was killed, "
                       f"`testbed recover {path} FIXED.mcap` salvages what it can") from None
    return data, recs


@dataclasses.dataclass
class TrialProgress:
    """One trial's row of :class:`ProgressBoard`."""

    t_s: float = 0.0
    status: Any = None  # the last ControllerStatus (None: none for a second)
    first: tuple[float, float] | None = None  # (t, progress) of the first running status
    ended: str = ""


def _clock(t_s: float) -> str:
    t = max(0, round(t_s))
    return f"{t // 60}:{t % 60:02d}"


def eta_s(row: TrialProgress, path_length_m: float, duration_s: float) -> tuple[float, bool]:
    """Seconds until the trial ends, and whether that is a path estimate (False: only the
    trial's duration bounds it). At the progress rate since the first status, once the box
    has moved: ``(length - progress) / rate``, capped by the time the duration leaves."""
    if row.ended:
        return 0.0, True
    left_s = max(0.0, duration_s - row.t_s)
    st, first = row.status, row.first
    if st is None or first is None:
        return left_s, False
    dt, ds = row.t_s - first[0], st.progress_m - first[1]
    if dt < 3.0 or ds <= 0.01:
        return left_s, False
    by_path = max(0.0, path_length_m - st.progress_m) / (ds / dt)
    return (by_path, True) if by_path < left_s else (left_s, False)


def progress_table(rows: dict[int, TrialProgress], path_length_m: float,
                   duration_s: float) -> Any:
    """The rich table of :class:`ProgressBoard` (a function of its rows, for tests)."""
    from rich.markup import escape
    from rich.table import Table

    table = Table(title=f"trials (path {path_length_m:.1f} m, at most {duration_s:.0f} s each)")
    for h in ("trial", "t [s]", "e_CT [m]", "d [m]", "F_x [N]", "progress [m] (%)", "state",
              "ETA"):
        table.add_column(escape(h), justify="left" if h in ("trial", "state") else "right",
                         no_wrap=True, max_width=40 if h == "state" else None,
                         overflow="ellipsis")
    for k in sorted(rows):
        r = rows[k]
        st = r.status
        eta, sure = eta_s(r, path_length_m, duration_s)
        when = "done" if r.ended else (_clock(eta) if sure else f"≤ {_clock(eta)}")
        if st is None:
            state = r.ended or ("starting" if r.t_s == 0 else "no controller status")
            table.add_row(str(k + 1), f"{r.t_s:.0f}", "", "", "", "", escape(state), when)
            continue
        frac = st.progress_m / path_length_m if path_length_m > 0 else math.nan
        state = r.ended or (f"HOLD ({st.hold_reason})" if st.holding else "run")
        table.add_row(str(k + 1), f"{r.t_s:.0f}", f"{st.e_ct_m:+.2f}", f"{st.c[3]:.2f}",
                      f"{st.tau_m[0]:.1f}",
                      f"{st.progress_m:.1f} ({100 * frac:.0f}%)" if math.isfinite(frac) else
                      f"{st.progress_m:.1f}", escape(state), when)
    return table


class ProgressBoard:
    """Parallel trials' progress as one table for a rich ``Live`` (each trial reports from
    its own thread): trial, t, e_CT, d, F_x, progress along the path, state, ETA."""

    def __init__(self, trials: int, path_length_m: float, duration_s: float) -> None:
        import threading

        self.rows = {k: TrialProgress() for k in range(trials)}
        self.path_length_m, self.duration_s = path_length_m, duration_s
        self._lock = threading.Lock()

    def update(self, trial: int, t_s: float, st: Any) -> None:
        with self._lock:
            row = self.rows[trial]
            row.t_s, row.status = t_s, st
            if st is not None and row.first is None and not st.holding:
                row.first = (t_s, st.progress_m)  # the rate counts from when the push runs

    def finish(self, trial: int, ended: str) -> None:
        with self._lock:
            self.rows[trial].ended = ended or "ended"

    def __rich__(self) -> Any:
        with self._lock:
            rows = {k: dataclasses.replace(r) for k, r in self.rows.items()}
        return progress_table(rows, self.path_length_m, self.duration_s)


def _progress_printer(trial: int) -> Any:
    from rich.console import Console

    console = Console(stderr=True)
    last = [-10.0]

    def show(t_s: float, st: Any) -> None:
        if t_s - last[0] < 5.0:
            return
        last[0] = t_s
        if st is None:
            console.print(f"[dim]trial {trial + 1}  t={t_s:5.1f}s  no controller status for a "
                          "second (starting, or the controller is down)[/]")
            return
        state = f"HOLD ({st.hold_reason})" if st.holding else "run"
        console.print(f"trial {trial + 1}  t={t_s:5.1f}s  e_CT={st.e_ct_m:+.2f} m  d={st.c[3]:.2f} m"
                      f"  F_x={st.tau_m[0]:5.1f} N  s={st.progress_m:5.1f} m  {state}")

    return show


def fresh_out_dir(out: Path, force: bool) -> Path:
    """Where a run's logs go: ``out``, unless it holds an earlier run's (``trial*.mcap``,
    ``trial*-logs``): then the first of ``out-2``, ``out-3``, ... that does not; ``force``
    overwrites ``out`` instead. Nothing is overwritten silently."""
    def used(d: Path) -> bool:
        return d.is_dir() and (any(d.glob("trial*.mcap")) or any(d.glob("trial*-logs")))

    if force or not used(out):
        return out
    n = 2
    while used(out.with_name(f"{out.name}-{n}")):
        n += 1
    return out.with_name(f"{out.name}-{n}")


def endpoint_lines(trial: int, run_id: str, endpoint: str) -> str:
    """What `testbed run` prints once a Zenoh trial is up: its router and lines to paste."""
    return (f"trial {trial + 1}: run {run_id} on router {endpoint}; while it runs:\n"
            f"  testbed inject --run {run_id} --connect {endpoint} --link 'controller->robot_*' "
            "--delay 150ms --loss 10%\n"
            f"  testbed view --run {run_id} --connect {endpoint}")


def cmd_run(a: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.markup import escape

    from testbed.launch import run_sim_trial, run_zenoh_trial
    from testbed.scenario import build_path, for_trial, load_scenario

    base = load_scenario(a.scenario, a.set)
    trials = a.trials if a.trials is not None else base.run.trials
    out_dir = fresh_out_dir(Path(a.out), a.force)
    console = Console()
    if out_dir != Path(a.out):
        console.print(f"{escape(a.out)} holds an earlier run: this one goes to "
                      f"{escape(str(out_dir))} (--force overwrites {escape(a.out)} instead)")
    board = None
    if a.parallel > 1 and trials > 1:
        board = ProgressBoard(trials, float(build_path(base.path).length_m), base.run.duration_s)
    results = []

    def one(k: int) -> Any:
        out = out_dir / f"trial{k + 1}.mcap"
        logs = "" if a.runtime == "sim" else f", process logs in {out_dir / f'trial{k + 1}-logs'}"
        console.print(f"[bold]trial {k + 1}/{trials}[/] ({a.runtime} runtime) -> "
                      f"{escape(str(out))}{escape(logs)}")
        progress = _progress_printer(k) if board is None else (
            lambda t_s, st: board.update(k, t_s, st))
        if a.runtime == "sim":
            sc, pose = for_trial(base, k, a.seed)
            res = run_sim_trial(sc, pose, out, a.set, progress)
        else:  # deaths and recoveries are told as liveliness reports them
            told = [False]

            def hook(zs: Any, _elapsed: float) -> None:
                if not told[0]:  # once the nodes are up: the router inject and view need
                    told[0] = True
                    console.print(endpoint_lines(k, zs.run_id, zs.endpoint), markup=False,
                                  highlight=False, soft_wrap=True)

            res = run_zenoh_trial(a.scenario, a.set, k, a.seed, out, progress,
                                  say=lambda text: console.print(f"[yellow]{escape(text)}[/]"),
                                  hook=hook)
        res.trial = k
        if board is not None:
            board.finish(k, res.ended)
        return res

    if board is not None:
        from concurrent.futures import ThreadPoolExecutor

        from rich.live import Live

        # each trial has its own router and run id; one table for all of them
        with Live(board, console=console, refresh_per_second=2), \
                ThreadPoolExecutor(a.parallel) as pool:
            results = list(pool.map(one, range(trials)))
    else:
        results = [one(k) for k in range(trials)]
    for res in results:
        lost = sorted(set(res.deaths) - set(res.recovered))
        if res.recovered:
            console.print(f"trial {res.trial + 1}: died and came back: {', '.join(res.recovered)}")
        if lost:
            console.print(f"[red]trial {res.trial + 1}: died and stayed dead: {', '.join(lost)}[/]")
        console.print(f"trial {res.trial + 1} ended: {escape(res.ended)} after {res.sim_s:.1f} s "
                      f"(wall {res.wall_s:.1f} s)")
    _print_metrics(f"{a.scenario}: the paper's metrics (truth-based)",
                   [(f"trial {r.trial + 1}", _report(r, base)) for r in results])
    from testbed.analysis import d_setpoint

    console.print("d is the cluster size of Sec. III (half the spacing of the two robots "
                  f"farthest apart across the push); set point {d_setpoint(base):.3g} m. "
                  f"{_converged_note(base)}")
    console.print(f"logs: {escape(str(out_dir))}/trial<N>.mcap"
                  + ("" if a.runtime == "sim" else
                     f", each process's output in {escape(str(out_dir))}/trial<N>-logs/"))
    # 0: every trial converged and every process that died came back (README: exit codes)
    return 0 if all(r.ok for r in results) else 1


def cmd_node(a: argparse.Namespace, rest: list[str]) -> int:
    from testbed.nodeproc import main
    from testbed.nodes import role_of

    role_of(a.name)  # a known node name, or one line and exit 2
    # the implementation comes from the scenario's <role>.module (a plugin, or the built-in)
    return main(f"testbed node {a.name}", None, [*rest, "--node", a.name])


def cmd_nodes(a: argparse.Namespace) -> int:
    from testbed.api import API_VERSION
    from testbed.nodes import BUILTIN, installed

    builtin = set(BUILTIN.values())
    print(f"node implementations (entry points of testbed.nodes; node API {API_VERSION}):")
    for name, target in installed().items():
        print(f"  {name:<20} {target}{'  (built-in)' if name in builtin else ''}")
    return 0


def cmd_schemas(a: argparse.Namespace) -> int:
    from testbed.codec import schema_documents

    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    docs = schema_documents()
    for name, text in docs.items():
        (out / name).write_text(text)
    print(f"wrote {len(docs)} schemas to {out}")
    return 0


def cmd_router(a: argparse.Namespace) -> int:
    import signal
    import threading

    from testbed.transport.zenoh import Router

    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    with Router(tuple(a.listen), a.config, connect=tuple(a.connect), certs=a.certs,
                identity=a.identity, acl=a.acl):
        print(f"router listening on {', '.join(a.listen)}", flush=True)
        stop.wait()
    return 0


def cmd_info(a: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    from testbed.clocks import parse_detail
    from testbed.codec import DecodeError, decode

    stats: dict[str, list[int]] = {}
    schemas: dict[str, str] = {}
    clocks = []
    for rec in read_log(a.log)[1]:
        stats.setdefault(rec.topic, []).append(rec.log_time_ns)
        schemas[rec.topic] = rec.schema
        if rec.schema == "tb.RunEvent":
            try:
                ev = decode(rec.data)
            except DecodeError:
                continue
            if ev.kind == "clock":
                clocks.append((rec.topic.rsplit("/", 1)[-1], parse_detail(ev.detail)))
    table = Table(title=escape(str(a.log)))
    for h in ("channel", "schema", "count", "rate [Hz]", "duration [s]", "max gap [s]"):
        # escaped: rich reads "[s]" as markup (strike) and drops it
        table.add_column(escape(h), no_wrap=True,
                         overflow="fold" if h == "channel" else "ellipsis")
    t_all = [t for ts in stats.values() for t in ts]
    for topic in sorted(stats):
        ts = sorted(stats[topic])
        dur = (ts[-1] - ts[0]) * 1e-9
        gap = max((b - a_) * 1e-9 for a_, b in zip(ts, ts[1:])) if len(ts) > 1 else 0.0
        rate = (len(ts) - 1) / dur if dur > 0 else 0.0
        table.add_row(topic, schemas[topic], str(len(ts)), f"{rate:.1f}", f"{dur:.1f}", f"{gap:.3f}")
    # a key is the one thing a user copies from here: never cut it, however narrow the terminal
    Console(width=max(160, Console().width)).print(table)
    if t_all:
        print(f"{len(t_all)} messages, {(max(t_all) - min(t_all)) * 1e-9:.1f} s")
    if clocks:
        ct = Table(title="clock offsets measured at start (reference minus node)")
        for h in ("node", "reference", "offset [ms]", "± [ms]"):
            ct.add_column(escape(h))
        for node, c in sorted(clocks, key=lambda x: x[0]):
            ct.add_row(node, c.reference, f"{c.offset_ns * 1e-6:+.3f}", f"{c.rtt_ns * 0.5e-6:.3f}")
        Console().print(ct)
    return 0


def cmd_analyze(a: argparse.Namespace) -> int:
    import io

    from testbed.analysis import trial_report
    from testbed.mcaplog import read_metadata
    from testbed.scenario import scenario_from_metadata

    rows, loaded, scen = [], [], None
    for path in a.logs:
        data = read_log(path)[0]
        md = read_metadata(io.BytesIO(data))
        sc = scenario_from_metadata(md)
        scen = scen or sc
        name = Path(path).stem
        rows.append((name, trial_report(io.BytesIO(data), sc)))
        if a.plots:
            from testbed.plots import load_log

            loaded.append(load_log(name, data, sc))
    _print_metrics("the paper's metrics (truth-based)", rows)
    if scen is not None:
        print(_converged_note(scen))
    if a.plots and scen is not None:
        from testbed.plots import write_all

        for p in write_all(loaded, scen, Path(a.plots)):
            print(f"wrote {p}")
    return 0


def cmd_recover(a: argparse.Namespace) -> int:
    from testbed.recover import salvage

    if Path(a.fixed).exists() and Path(a.fixed).resolve() == Path(a.broken).resolve():
        raise CliError(f"recover: {a.fixed} is BROKEN itself (it would be emptied before it "
                       "is read): write the salvage to another file")
    with open(a.broken, "rb") as f:
        head = f.read(len(MCAP_MAGIC))
    if head != MCAP_MAGIC:
        raise LogError(f"{a.broken}: {'empty file' if not head else 'not an MCAP file'}: "
                       "nothing to recover (it does not start with MCAP's magic bytes)")
    got = salvage(a.broken, a.fixed)
    bad = f", {got.bad_chunks} damaged chunk(s) skipped" if got.bad_chunks else ""
    if got.messages == 0:  # a header and nothing after it, or no chunk that decompresses
        print(f"testbed recover: {a.broken}: no complete message to salvage{bad} ({a.fixed} "
              "holds only its metadata, if any)", file=sys.stderr)
        return 1
    print(f"recovered {got.messages} messages into {a.fixed}{bad}")
    return 0


def cmd_resim(a: argparse.Namespace) -> int:
    from testbed.resim import resim

    try:
        rep = resim(read_log(a.log)[0], a.node, a.set, a.module)
    except ValueError as exc:  # not a log resim can use (it says why)
        print(f"testbed resim: {exc}", file=sys.stderr)
        return 2
    print(f"resim {a.node}: {rep.inputs} inputs replayed, {rep.outputs} outputs"
          + (f", {rep.skipped_corrupted} corrupted copies skipped" if rep.skipped_corrupted else "")
          + (f", {rep.uncovered} outputs after the end of a partly recorded journal not compared"
             if rep.uncovered else ""))
    for key, kd in rep.keys.items():
        if kd.identical == kd.compared and not kd.missing:
            print(f"  {key}: {kd.compared} messages, identical")
            continue
        worst = sorted(kd.max_abs.items(), key=lambda kv: -kv[1])[:5]
        since = f" from t = {kd.first_diff_s:.3f} s" if kd.first_diff_s is not None else ""
        print(f"  {key}: {kd.compared - kd.identical}/{kd.compared} differ{since}; largest |diff|: "
              + ", ".join(f"{k} {v:.4g}" for k, v in worst)
              + (f"; {kd.missing} unmatched" if kd.missing else ""))
    print("identical" if rep.identical else "outputs differ")
    return 0


def cmd_replay(a: argparse.Namespace) -> int:
    import threading

    from testbed.replay import Player, ReplayOptions, select
    from testbed.transport.zenoh import open_session, wait_connected, zenoh_args_from

    o = ReplayOptions(a.rate, a.loop, a.start, a.end, a.topics, a.exclude, a.remap, a.replace,
                      a.decisions, restamp=a.restamp, clock_hz=a.clock or 0.0)
    recs = select(read_log(a.log)[1], o)
    if not recs:
        print("replay: nothing selected", file=sys.stderr)
        return 1
    za = zenoh_args_from(a)
    with open_session(za) as session:
        wait_connected(session, za)
        player = Player(session, recs, o)
        if sys.stdin.isatty():
            threading.Thread(target=player.keyboard, daemon=True).start()
            print(player.KEYS)
        import signal

        signal.signal(signal.SIGINT, lambda *_: player.stop.set())
        signal.signal(signal.SIGTERM, lambda *_: player.stop.set())
        n = player.play()
    print(f"replayed {n} messages")
    return 0


def cmd_sweep(a: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    from testbed.engine import make_engine
    from testbed.sweep import load_spec, run_sweep, summarize
    from testbed.sweep_plots import plot_summary

    spec = load_spec(a.spec)
    if a.workers is not None:
        spec.workers = a.workers
    out = Path(a.out or f"out/sweeps/{Path(a.spec).stem}")
    kind = a.engine or ("dask" if a.scheduler else "local")
    with make_engine(kind, 1 if spec.runtime == "zenoh" else spec.workers, a.scheduler) as engine:
        rows = run_sweep(spec, out, engine=engine)
    summary = summarize(spec, rows)
    table = Table(title=f"{a.spec}: {len(rows)} runs -> {out}/results.csv")
    cols = [*spec.keys, "runs", "converged_frac", "rms_ect_m_mean", "rms_ect_m_ci95", "d_rms_m_mean",
            *(["target_met"] if spec.auto else [])]
    for c in cols:
        table.add_column(c)
    for srow in summary:
        table.add_row(*[f"{srow[c]:.3f}" if isinstance(srow[c], float) else str(srow[c]) for c in cols])
    Console().print(table)
    for p in plot_summary(spec, summary, out):
        print(f"wrote {p}")
    return 0


def cmd_export(a: argparse.Namespace) -> int:
    from testbed.foxglove_view import export

    n = export(a.log, a.out)
    print(f"converted {n} messages into {a.out} (open it in Foxglove: File > Open local file)")
    return 0


def cmd_view(a: argparse.Namespace) -> int:
    import signal
    import threading

    from testbed.foxglove_view import load_view_scenario, serve
    from testbed.transport.zenoh import open_session, wait_connected, zenoh_args_from

    scenario = load_view_scenario(a.scenario, a.set) if a.scenario else None
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    za = zenoh_args_from(a)
    with open_session(za) as session:
        wait_connected(session, za)  # a dead --connect fails here instead of waiting silently
        if not alive_nodes(session, a.run):
            print(f"view: no node of run {a.run!r} is alive "
                  f"{'at ' + ' '.join(za.connect) if za.connect else 'here'} yet (the run id is "
                  "on `testbed run`'s output); serving anyway, Ctrl-C stops", file=sys.stderr)
        print(f"Foxglove: open ws://{a.host}:{a.port} (Open connection > Foxglove WebSocket)")
        serve(session, a.run, a.port, stop, a.host, scenario)
    return 0


def cmd_up(a: argparse.Namespace) -> int:
    from testbed.manifest import load_manifest, up_all, up_host

    m = load_manifest(a.manifest)
    if a.host:
        return up_host(m, a.host, a.epoch_ns)
    return up_all(m, a.manifest)


def cmd_certs(a: argparse.Namespace) -> int:
    from testbed.certs import make_certs
    from testbed.manifest import load_manifest, make_manifest_certs

    if a.manifest:
        m = load_manifest(a.manifest)
        if a.out:
            m = dataclasses.replace(m, certs=a.out)
        written = make_manifest_certs(m)
        where = m.certs
    else:
        if not (a.out and a.identity):
            raise ConfigError("testbed certs: expected MANIFEST, or --out DIR and --identity NAME")
        ids = {}
        for spec in a.identity:  # NAME or NAME=ADDR,ADDR
            name, _, addrs = spec.partition("=")
            ids[name] = [x for x in addrs.split(",") if x]
        written = make_certs(a.out, ids)
        where = a.out
    print(f"CA {where}/ca.pem; " + ", ".join(p.stem for p in written)
          + (f"; access control {where}/acl.json" if a.manifest else ""))
    return 0


def cmd_tune(a: argparse.Namespace) -> int:
    from testbed.tune import tune

    kind = a.engine or ("dask" if a.scheduler else "local")
    tune(a.spec, Path(a.out) if a.out else None, kind, a.workers, a.scheduler, a.storage,
         a.trials, log=lambda line: print(line, flush=True))
    return 0


_UNITS = {"ms": 1e-3, "us": 1e-6, "µs": 1e-6, "s": 1.0}


def parse_duration(text: str) -> float:
    """``150ms`` -> 0.15 (seconds). The unit is required (``s``, ``ms``, ``us``) except for
    0: a bare ``150`` would be 150 s here and 150 µs to ``tc netem``."""
    m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+)\s*(ms|us|µs|s)?\s*", text)
    if not m:
        raise ConfigError(f"duration {text!r}: expected a number and a unit, e.g. 150ms, "
                          "0.2s or 500us")
    if m.group(2) is None and float(m.group(1)) != 0.0:
        raise ConfigError(f"duration {text!r}: give a unit, e.g. {m.group(1)}ms or "
                          f"{m.group(1)}s (tc netem reads a bare number as microseconds)")
    return float(m.group(1)) * _UNITS[m.group(2) or "s"]


def parse_percent(text: str) -> float:
    m = re.fullmatch(r"\s*([0-9.]+)\s*(%)?\s*", text)
    if not m:
        raise ConfigError(f"probability {text!r}: expected e.g. 10% or 0.1")
    v = float(m.group(1)) / (100.0 if m.group(2) else 1.0)
    if not 0.0 <= v <= 1.0:
        raise ConfigError(f"probability {text!r}: expected 0..100%")
    return v


def alive_nodes(session: Any, run_id: str, timeout_s: float = 1.0) -> list[str]:
    """The names holding a liveliness token of ``run_id`` (nodes, the recorder)."""
    from testbed import keys

    names = set()
    for reply in session.liveliness().get(f"{keys.run_prefix(run_id)}/alive/*",
                                          timeout=timeout_s):
        ok = getattr(reply, "ok", None)
        if ok is not None:
            names.add(str(ok.key_expr).rsplit("/", 1)[-1])
    return sorted(names)


class Acks:
    """The acknowledgements of one publisher session's admin updates: ``set``/``impair`` run
    events on ``events/<node>.driver`` naming that session and the update's seq (see
    :meth:`testbed.core.DriverCore.applied`), and the rejections of admin updates seen
    meanwhile. :meth:`feed` is ``publish_once``'s ``done``: true once every update has an
    acknowledgement and no new one came for :attr:`GRACE_S` (the other nodes' answers)."""

    GRACE_S = 0.5

    def __init__(self, session: str, wanted: list[tuple[str, int]]) -> None:
        self.session = session
        self.by: dict[tuple[str, int], set[str]] = {w: set() for w in wanted}
        self.rejected: list[str] = []
        self._seen = 0
        self._last = 0.0

    def feed(self, got: list[tuple[int, str, bytes, str]]) -> bool:
        import time

        from testbed.codec import DecodeError, decode
        from testbed.core import parse_ack
        from testbed.messages import RunEvent

        for _, key, payload, _ in got[self._seen:]:
            source = key.rsplit("/", 1)[-1]
            if not source.endswith(".driver"):
                continue
            try:
                ev = decode(payload)
            except DecodeError:
                continue
            if not isinstance(ev, RunEvent):
                continue
            node = source[:-len(".driver")]
            ack = parse_ack(ev.detail)
            if ack is not None and ack[0] == self.session and (ev.kind, ack[1]) in self.by:
                self.by[(ev.kind, ack[1])].add(node)
                self._last = time.monotonic()
            elif ev.kind == "rejected" and ("/admin/" in ev.detail
                                            or "impairment update" in ev.detail):
                self.rejected.append(f"{node}: {ev.detail}")
        self._seen = len(got)
        return all(self.by.values()) and time.monotonic() - self._last >= self.GRACE_S


def cmd_inject(a: argparse.Namespace) -> int:
    import json
    import time

    from testbed import keys
    from testbed.config import parse_value
    from testbed.impair import profile_from_dict
    from testbed.messages import ImpairmentUpdate, ParamUpdate
    from testbed.transport.zenoh import (
        open_session,
        publish_once,
        wait_connected,
        zenoh_args_from,
    )

    # (key, update, the kind of run event that acknowledges it, what it says)
    updates: list[tuple[str, Any, str, str]] = []
    for i, item in enumerate(a.param):
        k, eq, v = item.partition("=")
        if not eq or not k.strip():
            raise ConfigError(f"--set {item!r}: expected KEY=VALUE, e.g. tracker.sigma_m=0.3")
        parse_value(v)
        updates.append((keys.admin_set(a.run), ParamUpdate(time.time_ns(), i, k.strip(),
                                                            v.strip()), "set",
                        f"{k.strip()} = {v.strip()}"))
    if a.link is not None or not a.param:
        sender, sep, receiver = (a.link or "").partition("->")
        if not sep:
            raise ConfigError(f"--link {a.link!r}: expected SENDER->RECEIVER, e.g. "
                              "controller->robot_*")
        fields: dict[str, Any] = {}
        if a.delay is not None:
            fields["delay_s"] = parse_duration(a.delay)
        if a.jitter is not None:
            fields["jitter_s"] = parse_duration(a.jitter)
            fields["distribution"] = a.distribution
        if a.loss is not None:
            fields["loss"] = parse_percent(a.loss)
        if a.duplicate is not None:
            fields["duplicate"] = parse_percent(a.duplicate)
        if a.down:
            fields["down"] = True
        if not fields and not a.profile:
            raise ConfigError("inject: give --profile NAME or at least one of --delay --jitter "
                              "--loss --duplicate --down")
        profile_from_dict(fields, "inject")  # validate here, before it goes out
        toml_text = "\n".join(f"{k} = {json.dumps(v)}" for k, v in fields.items())  # TOML too
        link = f"{sender.strip()}->{receiver.strip()} {a.keys}"
        updates.append((keys.impair(a.run), ImpairmentUpdate(
            time.time_ns(), 0, sender.strip(), receiver.strip(), a.keys, a.profile or "",
            toml_text), "impair", f"{link} = {a.profile or toml_text.replace(chr(10), ', ')}"))
    za = zenoh_args_from(a)
    epoch = time.time_ns()  # this inject's publisher session: inject@epoch
    acks = Acks(f"inject@{epoch}", [(kind, msg.seq) for _, msg, kind, _ in updates])
    got = publish_once(za, [(key, msg) for key, msg, _, _ in updates], sender="inject",
                       replies=f"{keys.run_prefix(a.run)}/events/*", done=acks.feed,
                       timeout_s=a.timeout,
                       epoch=epoch)
    acks.feed(got)
    missed = []
    for _, msg, kind, what in updates:
        nodes = acks.by[(kind, msg.seq)]
        if nodes:
            print(f"applied {what}: by {', '.join(sorted(nodes))}")
        else:
            missed.append((kind, what))
    if not missed:
        return 0
    for _, what in missed:
        print(f"testbed inject: no node of run {a.run!r} acknowledged {what} within "
              f"{a.timeout:g} s", file=sys.stderr)
    for r in acks.rejected:
        print(f"  rejected by {r}", file=sys.stderr)
    if not acks.rejected:
        with open_session(za) as session:
            wait_connected(session, za)
            alive = alive_nodes(session, a.run)
        if not alive:
            hint = (f"no node of run {a.run!r} is alive there: check --run and --connect "
                    "(`testbed run` prints both)")
        elif any(kind == "set" for kind, _ in missed):
            hint = (f"alive in run {a.run!r}: {', '.join(alive)}; a parameter is applied only "
                    "by a node that owns it (see the README: live parameters)")
        else:
            hint = (f"alive in run {a.run!r}: {', '.join(alive)}, yet none acknowledged (their "
                    f"drops are on {keys.run_prefix(a.run)}/events/<node>.driver)")
        print(f"  {hint}", file=sys.stderr)
    return 1


def ranged(kind: type[N], **b: float) -> Callable[[str], N]:
    """An argparse ``type=`` for a number in a range (testbed.bounds keys): ``ranged(int, ge=1)``.

    A bad value exits 2 with one line naming the flag, before anything starts.
    """
    from testbed.bounds import describe, violation

    what = "an integer" if kind is int else "a number"

    def parse(text: str) -> N:
        try:
            v: N | None = kind(text)
        except ValueError:
            v = None
        if v is None or not math.isfinite(v) or violation(v, b) is not None:
            raise argparse.ArgumentTypeError(f"expected {what} {describe(b)}, got {text!r}")
        return v

    return parse


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Descriptions and epilogs as written; each option's default where it has one worth
    showing (not None, False or an empty list)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        d = action.default
        if ("%(default)" in text or d is argparse.SUPPRESS or d is None or d is False
                or d == [] or d == "" or (not action.option_strings and action.nargs != "?")):
            return text
        return f"{text} (default: %(default)s)"


def version_text() -> str:
    import platform
    from importlib import metadata

    def v(pkg: str) -> str:
        try:
            return metadata.version(pkg)
        except metadata.PackageNotFoundError:
            return "unknown"

    return (f"testbed {v('coop-transport-testbed')} (eclipse-zenoh {v('eclipse-zenoh')}, "
            f"mcap {v('mcap')}, Python {platform.python_version()})")


def run_id(text: str) -> str:
    """An argparse ``type=`` for a run id (one key chunk, e.g. ``paper-t0``)."""
    from testbed import keys

    try:
        keys.run_prefix(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


RUN_EPILOG = """\
output: OUT/trial<N>.mcap, one log per trial; under Zenoh also OUT/trial<N>-logs/<process>.log
(each process's stdout and stderr: plant, tracker, controller, robot_<id>, recorder) and,
if the recorder did not close its log, OUT/trial<N>.damaged.mcap beside the recovered one.
An OUT that holds an earlier run is kept: the run goes to OUT-2, OUT-3, ... (--force
overwrites OUT). Each Zenoh trial prints its run id and router endpoint once it is up, with
`testbed inject` and `testbed view` lines to paste. A Zenoh trial runs in real time (the
paper's path takes ~100 s): --parallel runs trials at once, in one live table.

exit codes: 0 every trial converged and every process that died came back; 1 a trial did
not converge, or a process died and stayed dead; 2 a configuration or usage error."""

INJECT_EPILOG = """\
Every node of the run that applies an update acknowledges it (a `set` or `impair` run event
on tb/<run>/events/<node>.driver naming this inject's publisher session): inject waits for
them up to --timeout and prints which nodes applied each update.

exit codes: 0 every update was applied by at least one node; 1 one was applied by none
(wrong --run, a parameter no node owns, a profile the nodes reject, or nobody listening);
2 a usage error, or nothing answers at --connect."""

REPLAY_EPILOG = """\
Short flags follow rosbag2's `ros2 bag play` (-r rate, -l loop) and zenoh-python's examples
(-m mode, -e connect, -c config): here -l is --loop, so --listen has no short form. Put LOG
first: --topics, --exclude and --replace take one or more values each.
While playing, on a terminal (each command then Enter): p pause/resume, s SECONDS seek,
r RATE rate, q quit; or query tb/replay/control?cmd=pause|resume|status, ?cmd=seek;t=12.5,
?cmd=rate;x=2."""


def build_parser() -> argparse.ArgumentParser:
    from testbed.transport.zenoh import add_zenoh_args

    p = argparse.ArgumentParser(prog="testbed", formatter_class=HelpFormatter,
                                description="The cooperative-transport testbed emulator: run "
                                            "trials, run one node, record, inspect, inject.",
                                epilog="`testbed COMMAND --help` tells each command's flags.")
    p.add_argument("--version", action="version", version=version_text())
    sub = p.add_subparsers(dest="cmd", required=True, metavar="COMMAND")
    r = sub.add_parser("run", help="run trials of a scenario and print the paper's metrics",
                       epilog=RUN_EPILOG)
    r.add_argument("scenario", nargs="?", default="deploy/scenarios/paper.toml",
                   help="scenario TOML file")
    r.add_argument("--runtime", choices=["zenoh", "sim"], default="zenoh",
                   help="zenoh: one OS process per node, real time; sim: all nodes in this "
                        "process on a virtual clock, deterministic, ~35x faster")
    r.add_argument("--trials", type=ranged(int, ge=1), default=None,
                   help="how many trials (default: the scenario's run.trials)")
    r.add_argument("--seed", type=ranged(int, ge=0), default=None,
                   help="base seed (default: the scenario's run.seed)")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario value (TOML), e.g. tracker.sigma_m=0.3 (repeatable)")
    r.add_argument("--out", default="out/run", metavar="DIR", help="folder for the logs")
    r.add_argument("--force", action="store_true",
                   help="overwrite an earlier run's logs in --out (default: a new OUT-<N>)")
    r.add_argument("--parallel", type=ranged(int, ge=1), default=1,
                   help="trials run at once, shown in one live table")
    n = sub.add_parser("node", help="run one node (plant, tracker, controller, robot_<id>)",
                       description="run one node over Zenoh; `testbed node NAME --help` shows "
                                   "that node's flags (--scenario is required)")
    n.add_argument("name", help="plant, tracker, controller or robot_<id>")
    sub.add_parser("nodes", help="list the installed node implementations (testbed.nodes "
                   "entry points) a scenario's <role>.module may name")
    sc_ = sub.add_parser("schemas", help="write the JSON Schema of every message type and "
                         "version (the wire protocol, docs/wire-protocol.md)")
    sc_.add_argument("out", help="folder to write tb.<Type>.v<N>.json files into")
    ro = sub.add_parser("router", help="run a Zenoh router (a Python session in router mode)")
    ro.add_argument("--listen", "-l", action="append", default=[], required=True,
                    metavar="ENDPOINT", help="endpoint to listen on, e.g. tcp/0.0.0.0:7447 "
                                             "(repeatable)")
    ro.add_argument("--connect", "-e", action="append", default=[], metavar="ENDPOINT",
                    help="other routers to connect to (repeatable)")
    ro.add_argument("--config", "-c", default=None, metavar="FILE",
                    help="Zenoh JSON5 config file")
    ro.add_argument("--certs", default=None, metavar="DIR", help="mutual TLS certificates")
    ro.add_argument("--identity", default=None, help="the router's certificate name")
    ro.add_argument("--acl", default=None, metavar="FILE",
                    help="JSON access_control to enforce (written by `testbed certs`)")
    sub.add_parser("record", help="record a run to MCAP (see testbed record --help)",
                   add_help=False)
    i = sub.add_parser("info", help="channels, counts, rates, gaps of a log")
    i.add_argument("log", help="an MCAP log (testbed run, testbed record)")
    an = sub.add_parser("analyze", help="the paper's metrics of one or more logs")
    an.add_argument("logs", nargs="+", metavar="LOG", help="MCAP logs of trials")
    an.add_argument("--plots", default=None, metavar="DIR", help="write the figures (PNG) here")
    rc = sub.add_parser("recover", help="salvage a truncated MCAP into a valid indexed file",
                        epilog="exit codes: 0 messages recovered; 1 none could be; 2 BROKEN is "
                               "no MCAP file at all, or missing")
    rc.add_argument("broken", help="the damaged log (e.g. a killed recorder's)")
    rc.add_argument("fixed", help="where to write the salvaged log (another file)")
    rp = sub.add_parser("replay", help="republish a log onto Zenoh with its recorded timing",
                        epilog=REPLAY_EPILOG)
    rp.add_argument("log", help="the MCAP log to play")
    rp.add_argument("--rate", "-r", type=ranged(float, gt=0), default=1.0,
                    help="playback speed, a multiple of the recorded rate")
    rp.add_argument("--loop", "-l", action="store_true", help="start again at the end")
    rp.add_argument("--clock", type=ranged(float, gt=0), nargs="?", const=40.0, default=None,
                    metavar="HZ", help="publish the log time on tb/replay/clock (Heartbeat) at "
                                       "HZ (40 without a value); off by default, as rosbag2's")
    rp.add_argument("--start", type=ranged(float, ge=0), default=0.0, metavar="S",
                    help="offset into the log [s]")
    rp.add_argument("--end", type=ranged(float, ge=0), default=None, metavar="S",
                    help="stop at this offset [s]")
    rp.add_argument("--topics", action="extend", nargs="+", default=[], metavar="KEYEXPR",
                    help="key expressions to play (default: all)")
    rp.add_argument("--exclude", action="extend", nargs="+", default=[], metavar="KEYEXPR",
                    help="key expressions to leave out")
    rp.add_argument("--remap", action="append", default=[], metavar="OLD=NEW",
                    help="key prefix OLD played as NEW (repeatable)")
    rp.add_argument("--replace", action="extend", nargs="+", default=[], metavar="NODE",
                    help="nodes replaced by live processes: their recorded outputs are left "
                         "out, the rest is replayed (e.g. --replace controller); implies "
                         "--restamp")
    rp.add_argument("--decisions", action="store_true",
                    help="also republish the link-decision channels (skipped by default)")
    rp.add_argument("--restamp", action="store_true",
                    help="stamps moved to now and a new publisher session per pass, so live "
                         "nodes accept them (implied by --replace)")
    add_zenoh_args(rp, listen_short=False)  # -l is --loop here, as in rosbag2
    sw = sub.add_parser("sweep", help="run a parameter grid or random sample (CSV, summary, plots)")
    sw.add_argument("spec", help="sweep spec TOML (e.g. deploy/sweeps/latency_loss.toml)")
    sw.add_argument("--out", default=None, metavar="DIR",
                    help="output folder (default: out/sweeps/<spec name>)")
    sw.add_argument("--workers", type=ranged(int, ge=0), default=None,
                    help="worker processes, 0 = all cores (default: the spec's); with "
                         "--scheduler the cluster's own workers are used")
    sw.add_argument("--engine", choices=["local", "dask"], default=None,
                    help="local: a process pool here (default); dask: a Dask LocalCluster here, "
                         "or the cluster at --scheduler")
    sw.add_argument("--scheduler", default=None, metavar="tcp://HOST:8786",
                    help="a running Dask scheduler (`dask scheduler`), or its --scheduler-file JSON; "
                         "implies --engine dask")
    ex = sub.add_parser("export", help="convert a log for Foxglove (SceneUpdate, tf, JSON status)")
    ex.add_argument("format", choices=["foxglove"], help="the target format")
    ex.add_argument("log", help="the MCAP log to convert")
    ex.add_argument("out", help="the converted MCAP to write")
    vw = sub.add_parser("view", help="serve a live run (or a replay) to Foxglove over WebSocket")
    vw.add_argument("--run", required=True, type=run_id,
                    help="run id, e.g. paper-t0 (`testbed run` prints it)")
    vw.add_argument("--port", type=ranged(int, ge=1, le=65535), default=8765,
                    help="WebSocket port")
    vw.add_argument("--host", default="127.0.0.1", help="WebSocket address to serve on")
    vw.add_argument("--scenario", default=None, metavar="TOML|LOG.mcap",
                    help="draw this geometry (default: the run's own, from a node's journal start)")
    vw.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    add_zenoh_args(vw)
    up = sub.add_parser("up", help="start a host (--host) or every host of a manifest")
    up.add_argument("manifest", help="host manifest TOML (e.g. deploy/hosts/three_hosts.toml)")
    up.add_argument("--host", default=None, help="start only this host's router and nodes")
    up.add_argument("--epoch-ns", type=ranged(int, ge=0), default=None,
                    help="the run's start on the wall clock (given to every host)")
    ce = sub.add_parser("certs", help="a CA and one certificate per identity (mutual TLS)")
    ce.add_argument("manifest", nargs="?", help="make every identity of this host manifest")
    ce.add_argument("--out", default=None, help="directory (default: the manifest's certs)")
    ce.add_argument("--identity", action="append", default=[], metavar="NAME[=ADDR,...]",
                    help="without a manifest: an identity and the addresses it serves on")
    tu = sub.add_parser("tune", help="tune gains with Optuna on training seeds; check them on "
                                     "held-out seeds (docs/tuning.md)")
    tu.add_argument("spec", help="tune spec TOML (e.g. deploy/tune/paper_gains.toml)")
    tu.add_argument("--trials", type=ranged(int, ge=1), default=None, metavar="N",
                    help="candidates in the study in total (default: the spec's n_trials); "
                         "a rerun continues the study up to N")
    tu.add_argument("--engine", choices=["local", "dask"], default=None,
                    help="local: a process pool here (default); dask: a Dask LocalCluster here, "
                         "or the cluster at --scheduler")
    tu.add_argument("--scheduler", default=None, metavar="tcp://HOST:8786",
                    help="a running Dask scheduler (`dask scheduler`); implies --engine dask")
    tu.add_argument("--workers", type=ranged(int, ge=0), default=0,
                    help="worker processes, 0 = all cores (local, or a LocalCluster's)")
    tu.add_argument("--storage", default=None, metavar="URL",
                    help="Optuna RDB storage (default: sqlite:///OUT/study.db)")
    tu.add_argument("--out", default=None, metavar="DIR",
                    help="output folder (default: out/tune/<spec name>)")
    rs = sub.add_parser("resim", help="re-run one node on a log's inputs; compare its outputs")
    rs.add_argument("log", help="an MCAP log of either runtime")
    rs.add_argument("--node", required=True, help="controller, tracker, plant or robot_<id>")
    rs.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="change a parameter for the re-run (repeatable)")
    rs.add_argument("--module", default=None, metavar="NAME",
                    help="another implementation of the node's role (an installed plugin or a "
                         "module path): how it would have answered the recorded inputs")
    ij = sub.add_parser("inject", help="change a link's impairment or a parameter on a live run",
                        epilog=INJECT_EPILOG)
    ij.add_argument("--run", required=True, type=run_id,
                    help="run id, e.g. paper-t0 (`testbed run` prints it)")
    ij.add_argument("--link", default=None, metavar="SENDER->RECEIVER",
                    help="the directed link, globs allowed, e.g. 'controller->robot_*'")
    ij.add_argument("--set", dest="param", action="append", default=[], metavar="KEY=VALUE",
                    help="live sensor parameter, e.g. tracker.sigma_m=0.3, robot_agent.sensor.bias_n=5")
    ij.add_argument("--keys", default="**", metavar="KEYEXPR",
                    help="key expression narrowing the link")
    ij.add_argument("--profile", default=None, help="a profile named in the scenario")
    ij.add_argument("--delay", metavar="TIME", help="added delay, with a unit: 150ms, 0.2s")
    ij.add_argument("--jitter", metavar="TIME", help="delay variation, with a unit: 30ms")
    ij.add_argument("--distribution", default="uniform", choices=["uniform", "normal", "pareto"],
                    help="of the jitter; uniform (±jitter) is what netem does without one")
    ij.add_argument("--loss", metavar="P", help="loss probability: 10%% or 0.1")
    ij.add_argument("--duplicate", metavar="P", help="duplication probability: 1%% or 0.01")
    ij.add_argument("--down", action="store_true", help="the link drops everything")
    ij.add_argument("--timeout", type=ranged(float, gt=0), default=3.0, metavar="S",
                    help="how long to wait for the nodes' acknowledgements [s]")
    add_zenoh_args(ij)
    for choice in sub._choices_actions:  # each command's help is its description too
        sp = sub.choices[choice.dest]
        sp.formatter_class = HelpFormatter
        if sp.description is None:
            sp.description = choice.help
    return p


def _unknown(p: argparse.ArgumentParser, cmd: str, extra: list[str]) -> None:
    """Unknown arguments: the command's usage and a close match (exits 2)."""
    import difflib

    sp = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction)).choices[cmd]
    flags = [o for act in sp._actions for o in act.option_strings]
    hints = [f"did you mean {m[0]}?" for x in extra if x.startswith("-")
             for m in [difflib.get_close_matches(x.split("=", 1)[0], flags, n=1)] if m]
    sp.error(f"unrecognized arguments: {' '.join(extra)}"
             + (f" ({'; '.join(hints)})" if hints else ""))


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["record"]:
        from testbed.recorder import main as record_main

        return _guard(lambda: record_main(argv[1:]))
    if argv[:1] == ["node"] and len(argv) > 1 and not argv[1].startswith("-"):
        # everything after the name is the node's own (its --help included)
        return _guard(lambda: cmd_node(argparse.Namespace(name=argv[1]), argv[2:]))
    p = build_parser()
    a, extra = p.parse_known_args(argv)
    if extra:
        _unknown(p, a.cmd, extra)
    handler = {"run": cmd_run, "router": cmd_router, "info": cmd_info, "analyze": cmd_analyze,
               "recover": cmd_recover, "inject": cmd_inject, "resim": cmd_resim, "replay": cmd_replay, "sweep": cmd_sweep, "export": cmd_export,
               "view": cmd_view, "up": cmd_up, "certs": cmd_certs, "nodes": cmd_nodes,
               "schemas": cmd_schemas, "tune": cmd_tune}[a.cmd]
    return _guard(lambda: handler(a))


def _guard(fn: Any) -> int:
    """The one place errors become exit codes: the project's own (a configuration, a Zenoh
    session that cannot open, a log that does not read, a file that is not there) are one
    line on stderr and exit 2 (a run that could not start or go on: exit 1); anything else
    is a bug and keeps its traceback."""
    from testbed.launch import LaunchError

    try:
        return int(fn())
    except CliError as exc:
        print(f"testbed: {exc}", file=sys.stderr)
        return 2
    except LaunchError as exc:
        print(f"testbed: {exc}", file=sys.stderr)
        return 1
    except ConfigError as exc:
        print(f"testbed: configuration error: {exc}", file=sys.stderr)
        return 2
    except (FileNotFoundError, IsADirectoryError, NotADirectoryError, PermissionError,
            FileExistsError) as exc:
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"testbed: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("testbed: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
