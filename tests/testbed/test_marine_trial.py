"""The boats' closed loop in simulation (offboard_controller.marine on the marine plant):
three boats push the barge along a short line through current, wind and waves."""

from __future__ import annotations

from testbed.launch import run_sim_trial
from testbed.scenario import for_trial, load_scenario

# a 5 m line, the barge on it: the push along it through the cross current in ~60 simulated s
SHORT = ['path.segments=[{ kind = "line", length_m = 5.0 }]', "trial.first_offset_m=0.0",
         "trial.first_heading_rad=0.0", "trial.x_m=0.3", "controller.path.slow_m=0.5",
         "run.duration_s=80.0"]


def test_three_boats_push_the_barge_to_the_end_of_a_line() -> None:
    sc, pose = for_trial(load_scenario("deploy/scenarios/marine.toml", SHORT), 0)
    o = run_sim_trial(sc, pose, None, log=False)
    m = o.metrics
    # pushed to the end in formation (the cross current's offset is not yet corrected
    # within the band on so short a line: see the integrator's report of task D)
    assert (o.ended, m.travelled) == ("end of path", True), m
    assert m.final_s_m - m.start_s_m > 4.0
    st = o.last_status
    assert st is not None and len(st.c) == 9 and not o.deaths
    assert abs(m.d_offset_m) < 0.05, m  # the outer boats kept their 0.4 m from the middle
    assert abs(m.mean_ect_m) < 0.5, m


def test_the_boats_bring_the_barge_from_1_m_downwind_round_the_arc_into_the_band() -> None:
    """marine.toml's hardest start (trial 0: 1 m to the right, downwind of the current and
    the wind): the barge reaches the path, follows the 60 deg arc and ends on the last leg
    within the band. It needs a heading loop sized to the pushers' small torque and the
    torque in the shares: with the former heading gains (k_h 3, k_omega 45) it ends 1.2 m
    inside the turn, with torque_priority 0 about 4 m off (the README's marine section)."""
    sc, pose = for_trial(load_scenario("deploy/scenarios/marine.toml"), 0)
    o = run_sim_trial(sc, pose, None, log=False)
    m = o.metrics
    assert o.ended == "end of path" and m.travelled and m.settled, m
    assert m.converged and abs(m.final_ect_m) < sc.trial.converge_band_m, m
    assert m.rms_ect_m < 0.3, m
