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
