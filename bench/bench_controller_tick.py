"""Microseconds per full controller tick: path + hybrid + robot-level for every robot
(issues 3 and 13).

Best of 5 repeats of a run of ticks (the minimum is the least noisy estimate on a
shared machine):

* the two-robot tick (``TwoRobotCluster``), for the paper scenario's gains and for the
  library defaults (which also compute the ride-along term);
* the N-robot law alone, N = 2, 4, 8, 16: one ``architecture_tick`` with
  ``NRobotCluster(N)``, a :class:`control.formation.Formation` of N robots side by side
  0.55 m apart behind one face (``formation_from_poses``) and paper.toml's hybrid gains
  spread over 3 N dimensions (``spread_gains``);
* the whole controller node's ``on_timer`` (estimator prediction, contact-heading
  fusion, contact supervision, the tick, stall detection, N commands and the status),
  ``ControllerNode`` built from three_long_box.toml with ``robots=N`` and a face of
  0.55 m per robot + 0.5 m; before each tick it is fed one ``TrackedPose`` per body
  (exact tags; the box square to the path's start, pushed along it at 0.1 m/s with the
  robots on their planned contacts, so the estimators' gates and the stall detector
  pass) and one 40 N ``ForceReading`` per robot through
  ``on_message`` (not timed). Every timed tick's status is checked not to be holding.

Growth: each time's ratio to N = 2 in the same run, and the fitted exponent
log(t16 / t2) / log 8 (1 = linear in N).

    .venv/bin/python bench/bench_controller_tick.py
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from control.architecture import ArchitectureParams, architecture_tick
from control.cluster import TwoRobotCluster
from control.cluster_n import NRobotCluster
from control.formation import Formation, formation_from_poses, spread_gains
from control.hybrid import HybridState
from control.path import Path
from offboard_controller.node import ControllerNode
from testbed import keys
from testbed.messages import ControllerStatus, ForceReading, TrackedPose
from testbed.placement import start_poses
from testbed.scenario import Scenario, for_trial, load_scenario
from testbed.shapes import compose_pose
from tracker_service.node import TrackerNode

NS = (2, 4, 8, 16)
REPEATS = 5
SPACING_M = 0.55  # robot centre to centre along the face: a 0.5 m robot and 5 cm
_C = load_scenario("deploy/scenarios/paper.toml").controller
PAPER = ArchitectureParams(_C.path, _C.hybrid, _C.robot, _C.c_d)


def per_tick_us(p: ArchitectureParams, n: int = 5000) -> float:
    k = TwoRobotCluster()
    path = Path.polyline([(0.0, 0.0), (12.0, 0.0)])
    robots = [(0.2, 0.5, 0.05), (0.2, -0.5, -0.05)]
    noise = np.random.default_rng(1).normal(0, 0.01, (n, 3))
    best = float("inf")
    for _ in range(REPEATS):
        st = HybridState()
        t0 = time.perf_counter()
        for i in range(n):
            box = (1.0 + noise[i, 0], 0.3 + noise[i, 1], 0.1 + noise[i, 2])
            st, _ = architecture_tick(k, path, p, st, box, (0.1, 0.0, 0.0), robots,
                                      np.array([40.0, 38.0]), 0.1)
        best = min(best, (time.perf_counter() - t0) / n * 1e6)
    return best


def side_by_side(n_robots: int) -> Formation:
    """N robots square behind one face, 0.6 m behind the centre, centred across it."""
    ys = [SPACING_M * (k - (n_robots - 1) / 2) for k in range(n_robots)]
    poses = np.array([v for y in ys for v in (-0.6, y, 0.0)])
    return formation_from_poses(poses, (0.0,) * n_robots, 0.0)


def law_round(n_robots: int, n: int = 2000) -> Callable[[], float]:
    """One round of ``architecture_tick`` of the N-robot formation: its mean [us]."""
    fm = side_by_side(n_robots)
    p = replace(PAPER, hybrid=spread_gains(PAPER.hybrid, n_robots))
    cluster = NRobotCluster(n_robots, fm.pair)
    path = Path.polyline([(0.0, 0.0), (12.0, 0.0)])
    local = [(-0.6, SPACING_M * (k - (n_robots - 1) / 2), 0.0) for k in range(n_robots)]
    rng = np.random.default_rng(1)
    noise = rng.normal(0, 0.01, (n, 3))
    forces = 40.0 + rng.normal(0, 2.0, (n, n_robots))

    def one() -> float:
        st = HybridState()
        t0 = time.perf_counter_ns()
        for i in range(n):
            box = (1.0 + noise[i, 0], 0.3 + noise[i, 1], 0.1 + noise[i, 2])
            robots = [compose_pose(box, q) for q in local]
            st, _ = architecture_tick(cluster, path, p, st, box, (0.1, 0.0, 0.0), robots,
                                      forces[i], 0.1, fm)
        return (time.perf_counter_ns() - t0) / n * 1e-3

    return one


def _scenario(n_robots: int) -> tuple[Scenario, tuple[float, float, float]]:
    sc = load_scenario("deploy/scenarios/three_long_box.toml",
                       [f"robots={n_robots}", f"box.width_m={SPACING_M * n_robots + 0.5}"])
    return for_trial(sc, 0)


def _tagged(name: str, pose: tuple[float, float, float], offsets: tuple[tuple[float, float], ...],
            stamp_ns: int, seq: int) -> TrackedPose:
    tags = tuple((x, y) for x, y, _ in (compose_pose(pose, (ox, oy, 0.0)) for ox, oy in offsets))
    return TrackedPose(stamp_ns, seq, name, pose[0], pose[1], pose[2], tags, offsets)


def node_round(n_robots: int, n: int = 300) -> Callable[[], float]:
    """One round of the controller node's ``on_timer`` (a fresh node): its mean [us]."""
    sc, box0 = _scenario(n_robots)
    run = sc.run.run_id
    offsets = TrackerNode(sc).tags
    local = start_poses(sc, (0.0, 0.0, 0.0))  # the robots on their contacts, in {O}
    dt_ns = round(1e9 / sc.controller.rate_hz)
    # the box square to the path's straight start and pushed along it at 0.1 m/s, the robots
    # with it (forward, as unicycles can), so the estimators' gates and the stall detector pass
    h = sc.path.start_heading_rad
    speed = 0.1

    def one() -> float:
        node = ControllerNode(sc)
        total_ns = 0
        for i in range(1, n + 1):
            now = i * dt_ns
            s = speed * now * 1e-9
            box = (box0[0] + s * math.cos(h), box0[1] + s * math.sin(h), h)
            node.on_message(keys.tracked(run, "box"), _tagged("box", box, offsets["box"], now, i), now)
            for k, rid in enumerate(sc.robot_ids):
                name = f"robot_{rid}"
                pose = compose_pose(box, local[k])
                node.on_message(keys.tracked(run, name), _tagged(name, pose, offsets[name], now, i), now)
                node.on_message(keys.force(run, rid), ForceReading(now, i, rid, 40.0), now)
            t0 = time.perf_counter_ns()
            out = node.on_timer("control", now)
            total_ns += time.perf_counter_ns() - t0
            status = [m for _, m in out if isinstance(m, ControllerStatus)]
            if len(status) != 1 or status[0].holding:
                raise RuntimeError(f"N = {n_robots}, tick {i}: the controller held "
                                   f"({status[0].hold_reason if status else 'no status'})")
        return total_ns / n * 1e-3

    return one


def best_of(rounds: dict[int, Callable[[], float]]) -> dict[int, float]:
    """Best of REPEATS per N, the Ns interleaved so a burst of load on the shared
    machine hits every N alike rather than one."""
    best = {n: float("inf") for n in rounds}
    for _ in range(REPEATS):
        for n, one in rounds.items():
            best[n] = min(best[n], one())
    return best


def main() -> None:
    print(f"controller tick, paper.toml gains   : {per_tick_us(PAPER):6.1f} us (goal < 100 us)")
    print(f"controller tick, defaults + ride-along: {per_tick_us(ArchitectureParams()):6.1f} us")
    print(f"N robots side by side, best of {REPEATS}: architecture_tick (law) and the "
          "controller node's on_timer (three_long_box, robots=N)")
    law = best_of({n: law_round(n) for n in NS})
    node = best_of({n: node_round(n) for n in NS})
    for n in NS:
        print(f"N = {n:2d}: law {law[n]:7.1f} us  ratio {law[n] / law[2]:5.2f}   "
              f"node on_timer {node[n]:7.1f} us  ratio {node[n] / node[2]:5.2f}")
    exp_law = math.log(law[16] / law[2]) / math.log(8)
    exp_node = math.log(node[16] / node[2]) / math.log(8)
    print(f"growth exponent log(t16/t2)/log(8): law {exp_law:.2f}, node {exp_node:.2f} (1 = linear in N)")


if __name__ == "__main__":
    main()
