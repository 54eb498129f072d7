"""Sweep throughput (issue 7): simulated seconds per wall second and runs per
minute with all cores, next to a single trial's real-time factor (speed-up)."""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

from testbed.launch import run_sim_trial
from testbed.scenario import for_trial, load_scenario
from testbed.sweep import Spec, run_sweep

SET = ["run.duration_s=40.0", "path.segments=[{kind = \"line\", length_m = 30.0}]"]


def main() -> None:
    sc, pose = for_trial(load_scenario("deploy/scenarios/paper.toml", SET), 1)
    t0 = time.perf_counter()
    res = run_sim_trial(sc, pose, None, record_decisions=False)
    single = res.sim_s / (time.perf_counter() - t0)
    print(f"single trial: real-time factor {single:.1f} (simulated s per wall s)")
    spec = Spec("deploy/scenarios/paper.toml", trials=2, seeds=[1, 2], fixed=SET,
                grid={"tracker.sigma_m": [0.1, 0.2]}, workers=0)
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        rows = run_sweep(spec, Path(d), progress=False)
        wall = time.perf_counter() - t0
    sim_s = sum(float(r["duration_s"]) for r in rows)
    rate = sim_s / wall
    print(f"sweep of {len(rows)} runs on {os.cpu_count()} cores: {sim_s / wall:.1f} simulated s per "
          f"wall s, {len(rows) / wall * 60:.1f} runs/min (incl. worker start-up)")
    print(f"parallel speed-up over one trial: {rate / single:.2f}x")


if __name__ == "__main__":
    main()
