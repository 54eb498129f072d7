"""The controller's scenario table is the laws' parameters plus the node's own: the laws'
fields (path, hybrid, robot, c_d) are declared once, in control.architecture."""

from __future__ import annotations

import dataclasses

import pytest

from control.architecture import ArchitectureParams
from testbed.config import ConfigError
from testbed.scenario import ControllerConfig, load_scenario


def test_the_laws_fields_are_declared_once_and_keep_their_scenario_keys():
    laws = [f.name for f in dataclasses.fields(ArchitectureParams)]
    assert laws == ["path", "hybrid", "robot", "c_d", "plate_reach_m", "rigid_headings"]
    assert not set(laws) & set(vars(ControllerConfig).get("__annotations__", {}))
    sc = load_scenario("deploy/scenarios/paper.toml", ["controller.path.k_ct=0.7",
                                                       "controller.c_d=[-0.8, 0, 0, 0.6, 0, 0]"])
    assert isinstance(sc.controller, ArchitectureParams)  # passed to the laws as it is
    assert sc.controller.path.k_ct == 0.7 and sc.controller.c_d[3] == 0.6
    assert sc.controller.robot.v_max_mps == 0.4 and sc.controller.rate_hz == 10.0


def test_the_cluster_size_check_lives_with_the_law_and_names_the_scenario_key():
    with pytest.raises(ValueError, match=r"^c_d\[3\]: expected a value > 0"):
        ArchitectureParams(c_d=(-0.8, 0.0, 0.0, 0.0, 0.0, 0.0))
    with pytest.raises(ConfigError, match=r"^controller\.c_d\[3\]: expected a value > 0"):
        load_scenario("deploy/scenarios/paper.toml", ["controller.c_d.3=0.0"])
