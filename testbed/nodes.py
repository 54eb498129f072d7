"""Which package runs which node: the one place that maps names to code.

The launcher and the simulation runtime import node packages only through
this table (by module name), so ``testbed`` has no static dependency on them.
"""

from __future__ import annotations

import importlib

from testbed.node import Node
from testbed.scenario import Scenario

NODE_MODULES = {
    "plant": "plant_sim",
    "tracker": "tracker_service",
    "controller": "offboard_controller",
    "robot": "robot_agent",
}


def module_for(node_name: str) -> tuple[str, int | None]:
    """``robot_2`` -> (``robot_agent``, 2); ``plant`` -> (``plant_sim``, None)."""
    if node_name.startswith("robot_"):
        return NODE_MODULES["robot"], int(node_name.split("_", 1)[1])
    try:
        return NODE_MODULES[node_name], None
    except KeyError:
        raise ValueError(f"unknown node {node_name!r}; expected plant, tracker, controller "
                         "or robot_<id>") from None


def build_node(node_name: str, sc: Scenario, box_pose: tuple[float, float, float]) -> Node:
    module, robot_id = module_for(node_name)
    factory = importlib.import_module(f"{module}.node").build
    return factory(sc, box_pose, robot_id)  # type: ignore[no-any-return]
