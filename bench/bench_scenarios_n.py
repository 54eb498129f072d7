"""The N-robot scenarios' table (README, "Objects, N robots and the task"): simulated
trials 0..K-1 of each, ground truth, converged count and RMS e_CT median (range).

Every figure comes from `testbed.launch.run_sim_trial(..., log=False)` on
`testbed.scenario.for_trial(scenario, k)`: the same runs `testbed run --runtime sim`
makes. ``--trials`` (default 10) per scenario; ``--only`` a comma list of names.
"""

from __future__ import annotations

import argparse
import logging
import statistics
import time

from testbed.launch import run_sim_trial
from testbed.scenario import for_trial, load_scenario

SCENARIOS = ("three_long_box", "four_two_faces", "lshape_three", "hinged",
             "scattered_approach", "four_lose_one")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--only", default=",".join(SCENARIOS))
    a = ap.parse_args()
    logging.disable(logging.WARNING)  # the re-plan's warning, once per trial, is in the table
    print(f"{'scenario':20s} {'robots':>6s} {'converged':>10s}  RMS e_CT [m] median (range)  "
          "ends                         wall [s]")
    for name in a.only.split(","):
        sc0 = load_scenario(f"deploy/scenarios/{name}.toml")
        t0 = time.perf_counter()
        rms, ok, ends = [], 0, {}
        for k in range(a.trials):
            sc, pose = for_trial(sc0, k)
            o = run_sim_trial(sc, pose, None, log=False)
            ok += o.metrics.converged
            if o.metrics.rms_ect_m == o.metrics.rms_ect_m:  # not nan: it reached the path
                rms.append(o.metrics.rms_ect_m)
            end = o.ended + (f" ({o.events.phases[-1][0]})" if o.events and o.events.phases else "")
            ends[end] = ends.get(end, 0) + 1
        spread = (f"{statistics.median(rms):.3f} ({min(rms):.3f}-{max(rms):.3f})" if rms else "-")
        print(f"{name:20s} {sc0.robots:6d} {ok:4d}/{a.trials:<5d}  {spread:28s} "
              f"{', '.join(f'{n} x {e}' for e, n in ends.items())[:28]:28s} "
              f"{time.perf_counter() - t0:7.1f}")


if __name__ == "__main__":
    main()
