"""A whole simulated trial's real-time factor for N robots (issue 13, must show).

One trial (trial 0, no MCAP: ``run_sim_trial(..., log=False)``) on the simulation
driver: the plant, the tracker, N robot agents and the off-board controller in one
process on the virtual clock. Real-time factor = simulated seconds / wall seconds and
/ CPU seconds (``time.process_time``) of the same run. Baseline, same run: paper.toml
itself (two robots, its own 120 s limit; the trial ends when the path does). Then
three_long_box.toml with ``robots=N`` for N = 4, 8, 16: a face of 0.55 m per robot +
0.5 m, 10 kg of box per robot, the controller's object model scaled with it
(``f_obj_n`` = 0.5 m g, ``friction_n`` = 0.4 m g, ``lever_arm_m`` of the new footprint,
as the scenario derives its own) and ``run.duration_s = 60`` so each trial is bounded.
Prints each factor, its ratio to the baseline (CPU) and the trial's ground-truth
metrics: whether it converged (settled on the line and 90 % of the path travelled),
how far and how straight it went. Trial 0 starts 1.5 m off the path, square to it (a
90 degree turn): a single trial, not a convergence rate.

    .venv/bin/python bench/bench_trial_n.py
"""

from __future__ import annotations

import time

from control.setpoints import ConvexObject
from testbed.launch import TrialOutcome, run_sim_trial
from testbed.scenario import Scenario, for_trial, load_scenario

G_MPS2 = 9.81
SPACING_M = 0.55  # face length per robot: a 0.5 m robot and 5 cm


def scenario(n_robots: int) -> Scenario:
    if n_robots == 2:
        return load_scenario("deploy/scenarios/paper.toml")
    width, mass = SPACING_M * n_robots + 0.5, 10.0 * n_robots
    base = load_scenario("deploy/scenarios/three_long_box.toml")
    arm = ConvexObject.rectangle(base.box.length_m, width).mean_lever_arm_m()
    return load_scenario("deploy/scenarios/three_long_box.toml", [
        f"robots={n_robots}", f"box.width_m={width}", f"box.mass_kg={mass}",
        f"controller.path.f_obj_n={0.5 * mass * G_MPS2}",
        f"controller.path.friction_n={0.4 * mass * G_MPS2}",
        f"controller.path.lever_arm_m={arm}", "run.duration_s=60"])


def timed_trial(sc: Scenario) -> tuple[TrialOutcome, float, float]:
    """The trial, its wall and CPU seconds."""
    trial_sc, pose = for_trial(sc, 0)
    w0, c0 = time.perf_counter(), time.process_time()
    out = run_sim_trial(trial_sc, pose, None, log=False)
    return out, time.perf_counter() - w0, time.process_time() - c0


def main() -> None:
    print("one simulated trial (trial 0, no log), plant + tracker + N agents + controller")
    base_cpu = 0.0
    for n in (2, 4, 8, 16):
        out, wall_s, cpu_s = timed_trial(scenario(n))
        rtf_wall, rtf_cpu = out.sim_s / wall_s, out.sim_s / cpu_s
        base_cpu = base_cpu or rtf_cpu
        m = out.metrics
        name = "paper.toml    " if n == 2 else "three_long_box"
        print(f"N = {n:2d} {name}: {out.sim_s:5.1f} sim s in {wall_s:6.1f} wall s, "
              f"{cpu_s:6.1f} CPU s: RTF {rtf_wall:5.2f}x wall, {rtf_cpu:5.2f}x CPU "
              f"(ratio {rtf_cpu / base_cpu:4.2f})")
        print(f"        ended {out.ended}; converged {m.converged} (settled {m.settled}, "
              f"travelled {m.travelled}), progress {m.progress_m:.2f} m "
              f"({m.progress_frac:.0%} of the path ahead), mean e_CT {m.mean_ect_m:+.3f} m, "
              f"RMS e_CT {m.rms_ect_m:.3f} m, final e_CT {m.final_ect_m:+.3f} m, "
              f"d offset {m.d_offset_m:+.3f} m")


if __name__ == "__main__":
    main()
