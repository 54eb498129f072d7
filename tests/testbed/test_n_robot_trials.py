"""The built-in controller pushes with N robots (issue 13): simulated trials of the new
scenarios reach the end of the path within the converge band, ground truth."""

from __future__ import annotations

import pytest

from testbed.launch import run_sim_trial
from testbed.scenario import for_trial, load_scenario


@pytest.mark.parametrize("name, n", [("three_long_box", 3), ("four_two_faces", 4),
                                     ("lshape_three", 3)])
def test_n_robots_push_the_object_along_the_path(name: str, n: int) -> None:
    sc, pose = for_trial(load_scenario(f"deploy/scenarios/{name}.toml"), 1)
    o = run_sim_trial(sc, pose, None, log=False)
    m = o.metrics
    assert (m.converged, m.travelled, o.ended) == (True, True, "end of path"), m
    assert m.rms_ect_m < sc.trial.converge_band_m
    st = o.last_status
    assert st is not None and len(st.c) == len(st.tau_m) == len(st.selection) == 3 * n
    assert len(st.input_ages_s) == 1 + 2 * n  # the object, every robot's pose and force
    assert o.events.holds == 0 and not o.deaths


def test_one_of_four_robots_killed_mid_transport_the_three_re_plan_and_push_on() -> None:
    sc, pose = for_trial(load_scenario("deploy/scenarios/four_lose_one.toml"), 1)
    o = run_sim_trial(sc, pose, None, log=False)
    assert list(o.deaths) == ["robot_2"]
    assert (o.metrics.converged, o.ended) == (True, "end of path"), o.metrics
    st = o.last_status
    assert st is not None and len(st.c) == 9  # the formation of three
    assert o.events.holds == 1 and o.events.hold_kinds == ("peer lost",)
    # held for replan_after_s only, then pushed on without it
    assert o.events.held_s == pytest.approx(sc.controller.replan_after_s, abs=0.25)


def test_a_lost_robot_holds_the_push_for_good_when_re_planning_is_off() -> None:
    sc, pose = for_trial(load_scenario("deploy/scenarios/four_lose_one.toml",
                                       ["controller.replan_after_s=1e6", "run.duration_s=45.0"]), 1)
    o = run_sim_trial(sc, pose, None, log=False)
    assert not o.metrics.converged and o.events.held_at_end.startswith("peer lost: robot_2")


def test_scattered_robots_approach_engage_push_and_park(tmp_path) -> None:
    """The task state machine in the controller: from 2-5 m away the robots reach their
    contacts, the push ramps up, and the trial ends once they are parked clear of the box."""
    from testbed.mcaplog import read_messages
    from testbed.messages import RunEvent

    sc, pose = for_trial(load_scenario("deploy/scenarios/scattered_approach.toml"), 4)
    o = run_sim_trial(sc, pose, tmp_path / "t.mcap")
    assert (o.metrics.converged, o.ended) == (True, "end of path"), o.metrics
    with open(o.mcap, "rb") as f:
        phases = [m.detail.split(":")[0] for _, m in read_messages(f)
                  if isinstance(m, RunEvent) and m.kind == "task" and "->" in m.detail]
    assert phases == ["START -> APPROACH", "APPROACH -> ENGAGE", "ENGAGE -> TRANSPORT",
                      "TRANSPORT -> DISENGAGE", "DISENGAGE -> PARKED"]
    assert o.events.holds == 0  # the task's phases are no holds
    # the report and the figures show them
    names = ["APPROACH", "ENGAGE", "TRANSPORT", "DISENGAGE", "PARKED"]
    assert [p for p, _ in o.events.phases] == names
    assert [t for _, t in o.events.phases] == sorted(t for _, t in o.events.phases)
    from testbed.plots import fig_time, load_log

    lg = load_log("t", (tmp_path / "t.mcap").read_bytes(), sc)
    assert [p for p, _ in lg.phases] == names
    fig = fig_time([lg], sc)
    assert len(fig.axes[0].patches) == 4  # every phase but the push itself is shaded


def test_with_the_task_a_lost_robot_s_survivors_start_over_round_its_body(tmp_path) -> None:
    """The re-plan keeps the survivors' new contacts clear of the lost robot's body
    (control.setpoints blocked stretches) and the task starts over for them: it does not
    fail on the body ("contact pose is ... from an obstacle")."""
    from testbed.mcaplog import read_messages
    from testbed.messages import RunEvent

    sc, pose = for_trial(load_scenario("deploy/scenarios/four_lose_one.toml",
                                       ["controller.task.enabled=true", "run.duration_s=40.0"]), 1)
    o = run_sim_trial(sc, pose, tmp_path / "t.mcap")
    with open(o.mcap, "rb") as f:
        ev = [(m.kind, m.detail) for _, m in read_messages(f) if isinstance(m, RunEvent)]
    starts = [d for k, d in ev if k == "task" and d.startswith("START ->")]
    assert ("formation", "re-planned for robot_1, robot_3, robot_4 without robot_2") in ev
    assert starts == ["START -> APPROACH: mission start: 4 robots, order robot_3, robot_4, "
                      "robot_2, robot_1", starts[1]] and starts[1].startswith(
                          "START -> APPROACH: mission start: 3 robots")
    assert not any("FAILED" in d for _, d in ev) and o.ended == "timeout"


def test_a_re_plan_that_cannot_push_holds_for_good_once(tmp_path) -> None:
    """Two of four robots lost under a box the other two cannot move (mu_k m g above their
    traction): one formation event says so, the push stays held, nothing is retried."""
    from testbed.mcaplog import read_messages
    from testbed.messages import RunEvent

    kills = ('events=[{at_s = 30.0, action = "kill", node = "robot_2"}, '
             '{at_s = 30.0, action = "kill", node = "robot_3"}]')
    sc, pose = for_trial(load_scenario("deploy/scenarios/four_lose_one.toml",
                                       ["box.mass_kg=60.0", kills, "run.duration_s=40.0"]), 1)
    o = run_sim_trial(sc, pose, tmp_path / "t.mcap")
    with open(o.mcap, "rb") as f:
        ev = [m.detail for _, m in read_messages(f) if isinstance(m, RunEvent) and m.kind == "formation"]
    assert len(ev) == 1 and ev[0].startswith("no formation without them:"), ev
    assert o.events.held_at_end.startswith("no formation without them")
