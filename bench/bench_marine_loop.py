"""The boats' closed loop (issue 16): how many simulated trials of deploy/scenarios/marine.toml
converge, on the scenario's seed and on seeds its gains were not chosen on, in its weather
and in calm water, with the former gains as the same-run baseline.

Each row: `--trials` (default 10) trials 0..K-1 of one seed, ground truth, through
`testbed.launch.run_sim_trial(..., log=False)` on `testbed.scenario.for_trial` (the runs
`testbed run --runtime sim` makes). Printed: converged k/n with its Wilson 95 % interval,
RMS e_CT median (range) and the worst final |e_CT|. The gains were chosen on seeds 1 and
7 (trials 0-9; six configurations compared); seeds 13 and 21 are held out.
"""

from __future__ import annotations

import argparse
import logging
import math
import statistics
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context

from testbed.launch import run_sim_trial
from testbed.scenario import for_trial, load_scenario

SCENARIO = "deploy/scenarios/marine.toml"
CALM = ["marine.env.current_mps.mean=0.0", "marine.env.current_mps.sigma=0.0",
        "marine.env.wind_mps.mean=0.0", "marine.env.wind_mps.sigma=0.0",
        "marine.env.wave_amplitude_m.mean=0.0", "marine.env.wave_amplitude_m.sigma=0.0"]
# the loop's gains before this tune (7/10 with the former cut-off shares, seed 1)
FORMER = ["controller.vessel.k_surge=0.75", "controller.path.k_h=3.0",
          "controller.path.k_omega=45.0"]
ROWS = [("marine.toml", 1, []), ("marine.toml", 7, []), ("held out", 13, []),
        ("held out", 21, []), ("calm water", 1, CALM), ("former gains", 1, FORMER)]


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval of a proportion k/n.

    >>> [round(x, 3) for x in wilson(10, 10)]
    [0.722, 1.0]
    """
    p = k / n
    c = (p + z * z / (2 * n)) / (1 + z * z / n)
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, c - h), min(1.0, c + h)


def one(args: tuple[int, int, list[str]]) -> tuple[bool, float, float]:
    seed, k, sets = args
    logging.disable(logging.WARNING)
    sc0 = load_scenario(SCENARIO, [f"run.seed={seed}", *sets])
    sc, pose = for_trial(sc0, k)
    m = run_sim_trial(sc, pose, None, log=False).metrics
    return bool(m.converged), float(m.rms_ect_m), abs(float(m.final_ect_m))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="an override for every row (to compare a change of gains)")
    ap.add_argument("--rows", default="", help="a comma list of row numbers (default: all)")
    a = ap.parse_args()
    rows = [ROWS[int(i)] for i in a.rows.split(",")] if a.rows else ROWS
    print(f"{'row':14s} {'seed':>4s} {'converged':>9s}  Wilson 95 %   RMS e_CT [m] median (range)"
          "  final |e_CT|, worst [m]  wall [s]")
    with ProcessPoolExecutor(a.workers, mp_context=get_context("spawn")) as pool:
        for name, seed, sets in rows:
            t0 = time.perf_counter()
            res = list(pool.map(one, [(seed, k, [*a.set, *sets]) for k in range(a.trials)]))
            ok = sum(r[0] for r in res)
            rms = [r[1] for r in res if r[1] == r[1]]
            lo, hi = wilson(ok, a.trials)
            spread = (f"{statistics.median(rms):.2f} ({min(rms):.2f}-{max(rms):.2f})"
                      if rms else "-")
            print(f"{name:14s} {seed:4d} {ok:4d}/{a.trials:<4d}  {lo:.2f}-{hi:.2f}    "
                  f"{spread:27s}  {max(r[2] for r in res):23.2f}  {time.perf_counter() - t0:8.1f}")


if __name__ == "__main__":
    main()
