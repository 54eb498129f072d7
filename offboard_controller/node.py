"""The off-board controller: estimators + the paper's Fig. 2 at the control rate.

Holds (zero commands, ``holding = true`` in the status) when any input is
older than ``stale_after_s`` or a watched peer's liveliness is lost, and
resumes by itself when fresh data returns.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from control.architecture import ArchitectureParams, architecture_tick
from control.cluster import SingularConfigurationError, TwoRobotCluster
from control.hybrid import HybridState
from offboard_controller.estimation import BodyEstimator
from testbed import keys
from testbed.messages import (
    ControllerStatus,
    ForceReading,
    HolonomicCommand,
    Odometry,
    RunEvent,
    TrackedPose,
    VelocityCommand,
)
from testbed.node import Node, Out, Timer, period_ns
from testbed.scenario import Scenario, build_path

_NAN6 = (0.0,) * 6


class ControllerNode(Node):
    name = "controller"

    def __init__(self, sc: Scenario) -> None:
        super().__init__()
        self.sc, self.run, self.cfg = sc, sc.run.run_id, sc.controller
        self.path = build_path(sc.path)
        self.cluster = TwoRobotCluster()
        self.params = ArchitectureParams(self.cfg.path, self.cfg.hybrid, self.cfg.robot, self.cfg.c_d)
        self.state = HybridState()
        self.bodies = ["box", *[f"robot_{i}" for i in sc.robot_ids]]
        self.est = {b: BodyEstimator(self.cfg.estimator, sc.tracker.sigma_m, b == "box")
                    for b in self.bodies}
        self.forces: dict[int, ForceReading] = {}
        self.dead_peers: set[str] = set()
        self.path_done = False
        self.ticks = 0
        self.last: Any = None
        self.held: str | None = "starting"  # current hold reason, None while running

    def subscriptions(self) -> list[str]:
        subs = [keys.tracked(self.run, b) for b in self.bodies]
        for i in self.sc.robot_ids:
            subs += [keys.force(self.run, i), keys.odom(self.run, i)]
        return subs

    def timers(self) -> list[Timer]:
        return [Timer("control", period_ns(self.cfg.rate_hz))]

    def watched_peers(self) -> list[str]:
        return ["tracker", *[f"robot_{i}" for i in self.sc.robot_ids]]

    def on_peer(self, peer: str, alive: bool, now_ns: int) -> list[Out]:
        (self.dead_peers.discard if alive else self.dead_peers.add)(peer)
        return []

    def on_message(self, key: str, msg: Any, now_ns: int) -> list[Out]:
        if isinstance(msg, TrackedPose) and msg.body in self.est:
            self.est[msg.body].on_pose(msg)
        elif isinstance(msg, ForceReading):
            self.forces[msg.robot_id] = msg
        elif isinstance(msg, Odometry) and f"robot_{msg.robot_id}" in self.est:
            self.est[f"robot_{msg.robot_id}"].on_odometry(msg)
        return []

    def _ages(self, now_ns: int) -> list[float]:
        ages = []
        for b in self.bodies:
            t = self.est[b].last_meas_ns
            ages.append(math.inf if t is None else (now_ns - t) * 1e-9)
        for i in self.sc.robot_ids:
            f = self.forces.get(i)
            ages.append(math.inf if f is None else (now_ns - f.stamp_ns) * 1e-9)
        return ages

    def _commands(self, now_ns: int, cmds: list[tuple[float, float]], rdot: Any) -> list[Out]:
        out: list[Out] = []
        for idx, i in enumerate(self.sc.robot_ids):
            k = keys.cmd(self.run, i)
            if self.cfg.command == "holonomic":
                out.append((k, HolonomicCommand(now_ns, self.next_seq(k), i,
                                                float(rdot[3 * idx]), float(rdot[3 * idx + 1]))))
            else:
                v, w = cmds[idx]
                out.append((k, VelocityCommand(now_ns, self.next_seq(k), i, v, w)))
        return out

    def _transition(self, now_ns: int, reason: str | None) -> list[Out]:
        """A run event when holding starts or ends (its reason's kind changes)."""
        def kind(r: str | None) -> str | None:
            return r.split(":")[0] if r else None

        if kind(reason) == kind(self.held):
            self.held = reason
            return []
        self.held = reason
        k = keys.events(self.run, self.name)
        ev = RunEvent(now_ns, self.next_seq(k), "hold" if reason else "resume", reason or "")
        return [(k, ev)]

    def _hold(self, now_ns: int, reason: str, ages: list[float]) -> list[Out]:
        n = len(self.sc.robot_ids)
        out = self._transition(now_ns, reason)
        out += self._commands(now_ns, [(0.0, 0.0)] * n, np.zeros(3 * n))
        k = keys.status(self.run)
        finite = tuple(min(a, 1e9) for a in ages)
        out.append((k, ControllerStatus(now_ns, self.next_seq(k), 0.0, 0.0, 0.0, 0.0,
                                        self.path_done, _NAN6, _NAN6, _NAN6, _NAN6, _NAN6, _NAN6,
                                        tuple(self.cfg.hybrid.selection), (0.0, 0.0, 0.0), True,
                                        reason, finite)))
        return out

    def on_timer(self, name: str, now_ns: int) -> list[Out]:
        self.ticks += 1
        ages = self._ages(now_ns)
        if self.dead_peers:
            return self._hold(now_ns, "peer lost: " + ",".join(sorted(self.dead_peers)), ages)
        stale = [n for n, a in zip([*self.bodies, *[f"force_{i}" for i in self.sc.robot_ids]], ages)
                 if a > self.cfg.stale_after_s]
        if stale:
            return self._hold(now_ns, "stale: " + ",".join(stale), ages)
        if not all(e.ready() for e in self.est.values()):
            return self._hold(now_ns, "estimators not ready", ages)
        box = self.est["box"].pose(now_ns)
        robots = [self.est[f"robot_{i}"].pose(now_ns) for i in self.sc.robot_ids]
        forces = np.array([self.forces[i].force_n for i in self.sc.robot_ids])
        try:
            self.state, out = architecture_tick(self.cluster, self.path, self.params, self.state,
                                                box, self.est["box"].velocity(now_ns), robots,
                                                forces, 1.0 / self.cfg.rate_hz)
        except SingularConfigurationError as exc:
            return self._hold(now_ns, f"singular: {exc}", ages)
        self.last = out
        self.path_done = out.path.done
        result = self._transition(now_ns, None)
        result += self._commands(now_ns, out.commands, out.r_dot_world)
        k = keys.status(self.run)

        def t6(a: Any) -> tuple[float, float, float, float, float, float]:
            return tuple(float(x) for x in a)  # type: ignore[return-value]

        result.append((k, ControllerStatus(
            now_ns, self.next_seq(k), out.path.e_ct_m, out.path.theta_p_rad, out.path.theta_d_rad,
            out.path.progress_m, out.path.done, t6(out.tau_d), t6(out.tau_m), t6(out.c),
            t6(out.c_d), t6(out.hybrid.cdot_f), t6(out.hybrid.cdot_p),
            tuple(self.cfg.hybrid.selection), box, False, "", tuple(ages))))
        return result


def build(sc: Scenario, box_pose: tuple[float, float, float], robot_id: int | None) -> Node:
    return ControllerNode(sc)
