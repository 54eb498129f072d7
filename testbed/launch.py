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
from testbed.analysis import TrialMetrics, metrics, series_from_truth, truths_from_log
from testbed.codec import DecodeError, decode
from testbed.impair import LinkTable, profile_from_dict
from testbed.mcaplog import McapLog, McapSink
from testbed.messages import ControllerStatus, RunEvent
from testbed.node import Node, Out
from testbed.nodes import build_node, module_for
from testbed.recorder import run_metadata
from testbed.scenario import Scenario, for_trial, load_scenario, node_names
from testbed.sim import SimDriver

Progress = Callable[[float, ControllerStatus | None], None]


@dataclass
class TrialOutcome:
    trial: int
    mcap: Path | None
    metrics: TrialMetrics
    wall_s: float
    sim_s: float
    ended: str
    deaths: list[str] = field(default_factory=list)
    last_status: ControllerStatus | None = None


class Monitor:
    """Follows the controller status to decide when a trial is over."""

    def __init__(self) -> None:
        self.last: ControllerStatus | None = None
        self.done = False

    def on_status(self, st: ControllerStatus) -> None:
        self.last = st
        self.done = self.done or st.path_done


# -- simulation runtime -------------------------------------------------------

class _MonitoredSink(McapSink):
    def __init__(self, log: McapLog, prefix: str, monitor: Monitor) -> None:
        super().__init__(log, prefix)
        self.monitor = monitor

    def on_publish(self, key: str, payload: bytes, msg: Any, sender: str, now_ns: int) -> None:
        super().on_publish(key, payload, msg, sender, now_ns)
        if isinstance(msg, ControllerStatus):
            self.monitor.on_status(msg)


def _schedule_events(drv: SimDriver, sc: Scenario, mlog: McapLog, prefix: str) -> None:
    for ev in sc.events:
        t_ns = round(ev.at_s * 1e9)
        if ev.action == "set":
            def set_param(now: int, e: Any = ev) -> list[Out]:
                from testbed.config import parse_value

                took = [n.name for n in drv.nodes.values() if n.on_param(e.key, parse_value(e.value))]
                mlog.event(prefix, "set", f"{e.key} = {e.value} ({', '.join(took) or 'no node'})", now)
                return []
            drv.call_at(t_ns, set_param)
        elif ev.action == "kill":
            def kill(now: int, name: str = ev.node) -> list[Out]:
                drv.kill(name)
                mlog.event(prefix, "process", f"{name} killed (scenario event)", now)
                return []
            drv.call_at(t_ns, kill)
        else:
            profile = drv.links.profiles[ev.profile] if ev.profile else profile_from_dict({})

            def impair(now: int, e: Any = ev, prof: Any = profile) -> list[Out]:
                drv.links.update(e.sender, e.receiver, e.keys, prof, e.profile)
                mlog.event(prefix, "inject", f"{e.sender}->{e.receiver} {e.keys} = {e.profile}", now)
                return []
            drv.call_at(t_ns, impair)


def run_sim_trial(sc: Scenario, box_pose: tuple[float, float, float], out: Path | None,
                  overrides: list[str] | None = None, progress: Progress | None = None,
                  record_decisions: bool = True) -> TrialOutcome:
    """One trial in one process on the virtual clock (deterministic)."""
    t_wall = time.perf_counter()
    prefix = keys.run_prefix(sc.run.run_id)
    buf = io.BytesIO()
    md = run_metadata(sc.text, sc.run.seed, overrides or [], "sim")
    md.update(run_id=sc.run.run_id, box_pose=json.dumps(list(box_pose)))  # what resim rebuilds from
    mlog = McapLog(buf, md)
    monitor = Monitor()
    sink = _MonitoredSink(mlog, prefix, monitor)
    sink.record_decisions = record_decisions
    nodes: list[Node] = [build_node(n, sc, box_pose) for n in node_names(sc)]
    drv = SimDriver(nodes, LinkTable(sc.links, sc.run.seed), sink)
    _schedule_events(drv, sc, mlog, prefix)
    mlog.event(prefix, "trial", "start", 0)
    end_ns = round(sc.run.duration_s * 1e9)
    ended = "timeout"
    for k in range(1, int(sc.run.duration_s) + 2):
        drv.run_until(min(k * 1_000_000_000, end_ns), lambda: monitor.done)
        if progress:
            progress(drv.now_ns * 1e-9, monitor.last)
        if monitor.done:
            ended = "end of path"
            break
        if drv.now_ns >= end_ns:
            break
    drv.stop()
    mlog.event(prefix, "trial", f"end: {ended}", drv.now_ns)
    mlog.close()
    data = buf.getvalue()
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_bytes(data)
    m = metrics(series_from_truth(truths_from_log(io.BytesIO(data)), sc), sc)
    return TrialOutcome(0, out, m, time.perf_counter() - t_wall, drv.now_ns * 1e-9, ended,
                        sorted(drv.dead), monitor.last)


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
    module, robot_id = module_for(name)
    argv = [sys.executable, "-m", module, "--scenario", scenario_path, "--trial", str(trial),
            "--epoch-ns", str(epoch_ns), "--mode", "client", "--connect", endpoint]
    if robot_id is not None:
        argv += ["--robot-id", str(robot_id)]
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
                 log_dir: Path) -> None:
        from testbed.transport.zenoh import Router

        self.scenario_path, self.overrides, self.trial, self.seed = scenario_path, overrides, trial, seed
        self.sc, _ = for_trial(load_scenario(scenario_path, overrides), trial, seed)
        self.run_id = self.sc.run.run_id
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.log_dir = log_dir
        self.procs: list[Proc] = []
        self.epoch_ns = time.time_ns()
        self._router = Router((self.endpoint,))
        self.session: Any = None

    def __enter__(self) -> ZenohSystem:
        self.session = self._router.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        try:
            stop_all([p for p in self.procs if p.name != "recorder"])
            stop_all([p for p in self.procs if p.name == "recorder"])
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
            raise RuntimeError(f"recorder did not come up; see {self.log_dir}/recorder.log")

    def start(self, names: list[str], timeout_s: float = 30.0) -> None:
        for n in names:
            self.procs.append(spawn(n, node_argv(n, self.scenario_path, self.overrides, self.trial,
                                                 self.seed, self.endpoint, self.epoch_ns),
                                    self.log_dir))
        missing = sorted(set(names) - self.wait_alive(names, timeout_s))
        if missing:
            raise RuntimeError(f"nodes did not come up: {missing}; see {self.log_dir}")

    def wait_alive(self, names: list[str], timeout_s: float) -> set[str]:
        return _wait_alive(self.session, self.run_id, names, timeout_s)

    def kill(self, name: str, sig: int = signal.SIGKILL) -> None:
        for p in self.procs:
            if p.name == name and p.popen.poll() is None:
                os.kill(p.popen.pid, sig)
                p.popen.wait(5)

    def dead(self) -> list[str]:
        return [p.name for p in self.procs if p.popen.poll() is not None]

    def event(self, kind: str, detail: str, seq: int) -> None:
        from testbed.codec import encode

        self.session.put(keys.events(self.run_id, "launcher"),
                         encode(RunEvent(time.time_ns(), seq, kind, detail)), attachment=b"launcher")


def run_zenoh_trial(scenario_path: str, overrides: list[str], trial: int, seed: int | None,
                    out: Path, progress: Progress | None = None,
                    kill_after: dict[str, float] | None = None) -> TrialOutcome:
    """One trial as separate OS processes over Zenoh on loopback.

    The launcher's own session is the router (``tcp/127.0.0.1:<free port>``);
    every node connects to it in client mode with scouting off.
    ``kill_after`` maps node names to seconds after start to SIGKILL them
    (fault injection for tests).
    """
    from testbed.transport.zenoh import Subscriber

    t_wall = time.perf_counter()
    monitor = Monitor()
    ended = "timeout"
    deaths: list[str] = []
    with ZenohSystem(scenario_path, overrides, trial, seed, out.parent / f"{out.stem}-logs") as zs:
        sc = zs.sc
        status_sub = Subscriber(zs.session, keys.status(zs.run_id))
        try:
            zs.start_recorder(out)
            zs.start(node_names(sc))
            start = time.monotonic()
            elapsed = 0.0
            zs.event("trial", "start", 0)
            pending_kills = dict(kill_after or {})
            next_report = start
            while True:
                now = time.monotonic()
                elapsed = now - start
                for _, _, payload, _ in status_sub.drain():
                    try:
                        msg = decode(payload)
                    except DecodeError:
                        continue
                    if isinstance(msg, ControllerStatus):
                        monitor.on_status(msg)
                for name, at in list(pending_kills.items()):
                    if elapsed >= at:
                        zs.kill(name)
                        del pending_kills[name]
                deaths = zs.dead()
                if progress and now >= next_report:
                    progress(elapsed, monitor.last)
                    next_report += 1.0
                if monitor.done:
                    ended = "end of path"
                    break
                if elapsed >= sc.run.duration_s:
                    break
                if "recorder" in deaths:
                    ended = "recorder died"
                    break
                time.sleep(0.02)
            zs.event("trial", f"end: {ended}", 1)
            time.sleep(0.3)  # let the recorder take the last messages
        finally:
            status_sub.close()
    with open(out, "rb") as f:
        m = metrics(series_from_truth(truths_from_log(f), sc), sc)
    wall = time.perf_counter() - t_wall
    return TrialOutcome(trial, out, m, wall, elapsed, ended, deaths, monitor.last)
