"""Microseconds per full controller tick: path + hybrid + robot-level for both robots (issue 3)."""

from __future__ import annotations

import time

import numpy as np

from control.architecture import ArchitectureParams, architecture_tick
from control.cluster import TwoRobotCluster
from control.hybrid import HybridState
from control.path import Path


def main() -> None:
    k = TwoRobotCluster()
    path = Path.polyline([(0.0, 0.0), (12.0, 0.0)])
    p = ArchitectureParams()
    st = HybridState()
    robots = [(0.2, 0.5, 0.05), (0.2, -0.5, -0.05)]
    n = 20000
    rng = np.random.default_rng(1)
    noise = rng.normal(0, 0.01, (n, 3))
    t0 = time.perf_counter()
    for i in range(n):
        box = (1.0 + noise[i, 0], 0.3 + noise[i, 1], 0.1 + noise[i, 2])
        st, _ = architecture_tick(k, path, p, st, box, (0.1, 0.0, 0.0), robots,
                                  np.array([40.0, 38.0]), 0.1)
    dt = time.perf_counter() - t0
    print(f"controller tick (path + hybrid + 2x robot-level): {dt / n * 1e6:.1f} us per tick "
          f"(goal < 100 us)")


if __name__ == "__main__":
    main()
