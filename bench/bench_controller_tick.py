"""Microseconds per full controller tick: path + hybrid + robot-level for both robots (issue 3).

Best of 5 repeats of 5000 ticks (the minimum is the least noisy estimate on a
shared machine), for the paper scenario's gains and for the library defaults
(which also compute the ride-along term).
"""

from __future__ import annotations

import time

import numpy as np

from control.architecture import ArchitectureParams, architecture_tick
from control.cluster import TwoRobotCluster
from control.hybrid import HybridState
from control.path import Path
from testbed.scenario import load_scenario


def per_tick_us(p: ArchitectureParams, n: int = 5000) -> float:
    k = TwoRobotCluster()
    path = Path.polyline([(0.0, 0.0), (12.0, 0.0)])
    robots = [(0.2, 0.5, 0.05), (0.2, -0.5, -0.05)]
    noise = np.random.default_rng(1).normal(0, 0.01, (n, 3))
    best = float("inf")
    for _ in range(5):
        st = HybridState()
        t0 = time.perf_counter()
        for i in range(n):
            box = (1.0 + noise[i, 0], 0.3 + noise[i, 1], 0.1 + noise[i, 2])
            st, _ = architecture_tick(k, path, p, st, box, (0.1, 0.0, 0.0), robots,
                                      np.array([40.0, 38.0]), 0.1)
        best = min(best, (time.perf_counter() - t0) / n * 1e6)
    return best


def main() -> None:
    c = load_scenario("deploy/scenarios/paper.toml").controller
    paper = ArchitectureParams(c.path, c.hybrid, c.robot, c.c_d)
    print(f"controller tick, paper.toml gains   : {per_tick_us(paper):6.1f} us (goal < 100 us)")
    print(f"controller tick, defaults + ride-along: {per_tick_us(ArchitectureParams()):6.1f} us")


if __name__ == "__main__":
    main()
