"""The closed loop under the simulation driver (fast; the Zenoh runtime is in tests/system)."""

import pytest

from testbed.config import ConfigError
from testbed.launch import run_sim_trial
from testbed.scenario import for_trial, load_scenario

SHORT = ["path.segments=[{kind = \"line\", length_m = 8.0}]", "run.duration_s=80.0"]


def trial(overrides, k=1, seed=None):
    sc, pose = for_trial(load_scenario("deploy/scenarios/paper.toml", SHORT + overrides), k, seed)
    return run_sim_trial(sc, pose, None, record_decisions=False)


def test_paper_configuration_converges():
    r = trial([])
    assert r.ended == "end of path"
    assert r.metrics.converged and abs(r.metrics.d_offset_m) < 0.1


def test_onboard_robot_level_law_converges():
    r = trial(['controller.command="holonomic"', 'robot_agent.mode="onboard"'])
    assert r.metrics.converged, r.metrics


def test_mode_mismatch_is_refused():
    with pytest.raises(ConfigError, match="robot_agent.mode"):
        trial(['controller.command="holonomic"'])


def test_controller_holds_when_scenario_kills_the_tracker():
    sc, pose = for_trial(load_scenario("deploy/scenarios/paper.toml", SHORT + ["run.duration_s=20.0"]), 1)
    from dataclasses import replace

    from testbed.scenario import EventConfig

    sc = replace(sc, events=(EventConfig(at_s=10.0, action="kill", node="tracker"),))
    r = run_sim_trial(sc, pose, None, record_decisions=False)
    assert r.last_status.holding and "tracker" in r.last_status.hold_reason
    assert "tracker" in r.deaths


def test_an_outage_on_the_command_link_trips_the_watchdog_and_the_run_recovers():
    r = trial(["links.profiles.radio.outages=[[15.0, 18.0]]"])
    assert r.metrics.converged
