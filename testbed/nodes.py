"""Which code runs which node: node implementations are plugins, found by name.

Every implementation registers a factory ``build(scenario, box_pose, robot_id)
-> Node`` under the ``testbed.nodes`` entry-point group (the built-in nodes
register the same way, in ``pyproject.toml``). A scenario chooses one per
role with ``module``: ``[controller] module = "my_controller"`` names an
entry point, or a module path (``my_pkg.node``, or ``my_pkg.node:build``)
for code that is not installed as a distribution. Empty means the built-in
one. Both runtimes build nodes only through :func:`build_node`, so
``testbed`` has no static dependency on any node package.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from importlib import metadata

from testbed.config import ConfigError
from testbed.node import Node
from testbed.scenario import Scenario

NodeFactory = Callable[[Scenario, tuple[float, float, float], int | None], Node]
GROUP = "testbed.nodes"
ROLES = {"plant": "plant", "tracker": "tracker", "controller": "controller", "robot": "robot_agent"}
"""Role -> the scenario table whose ``module`` chooses its implementation."""
BUILTIN = {"plant": "plant", "tracker": "tracker", "controller": "controller", "robot": "robot"}
"""Role -> the entry-point name of the built-in implementation."""
EXTERNAL = "external"
"""``module = "external"``: the launcher starts nothing for the role; a process of the user's
own (any language, docs/wire-protocol.md) joins the run over Zenoh (Zenoh runtime only)."""


def external(sc: Scenario, node_name: str) -> bool:
    """Whether the scenario leaves this node to a process the launcher does not start."""
    return spec_for(role_of(node_name)[0], sc)[1] == EXTERNAL


def role_of(node_name: str) -> tuple[str, int | None]:
    """``robot_2`` -> (``robot``, 2); ``plant`` -> (``plant``, None)."""
    if node_name.startswith("robot_"):
        try:
            return "robot", int(node_name.split("_", 1)[1])
        except ValueError:
            pass
    elif node_name in ROLES:
        return node_name, None
    raise ConfigError(f"unknown node {node_name!r}; expected plant, tracker, controller "
                      "or robot_<id>")


def installed() -> dict[str, str]:
    """Entry-point name -> ``module:function`` of every installed implementation."""
    return {ep.name: ep.value for ep in sorted(metadata.entry_points(group=GROUP),
                                               key=lambda ep: ep.name)}


def spec_for(role: str, sc: Scenario) -> tuple[str, str]:
    """(dotted scenario key, implementation name) of a role in a scenario."""
    table = ROLES[role]
    return f"{table}.module", getattr(sc, table).module or BUILTIN[role]


def factory_for(spec: str, where: str = "module") -> NodeFactory:
    """Resolve an entry-point name or a module path to its factory, or fail naming ``where``."""
    eps = {ep.name: ep for ep in metadata.entry_points(group=GROUP)}
    try:
        if spec in eps:
            obj = eps[spec].load()
        else:
            mod_name, _, attr = spec.partition(":")
            mod = importlib.import_module(mod_name)
            obj = getattr(mod, attr or "build", None)
            if obj is None and not attr:  # a package whose node module has build()
                obj = getattr(importlib.import_module(f"{mod_name}.node"), "build", None)
    except ImportError as exc:
        obj, why = None, f" ({exc})"
    else:
        why = ""
    if not callable(obj):
        raise ConfigError(f"{where}: no node implementation {spec!r}{why}; installed: "
                          f"{', '.join(eps) or 'none'} (or a module path with a build() "
                          "function)")
    return obj  # type: ignore[no-any-return]


def check_builtin_controller(sc: Scenario) -> None:
    """What the built-in controller cannot drive fails at load, naming the key, instead
    of mid-run: it pushes ground robots, N on the faces ``placement`` gives (scattered
    robots approach them first: the task state machine); the dynamic controller and
    contact recovery only the paper's two robots on the rear face."""
    if sc.controller.module not in ("", BUILTIN["controller"]):
        return
    if sc.plant.kind == "marine":  # the boats' loop (offboard_controller.marine)
        if sc.controller.kind != "kinematic":
            raise ConfigError("controller.kind: the boats run the cluster law with each hull's "
                              "velocity law (controller.vessel); expected \"kinematic\" here")
        if sc.controller.contact.enabled or sc.controller.task.enabled:
            key = "contact" if sc.controller.contact.enabled else "task"
            raise ConfigError(f"controller.{key}.enabled: it drives ground robots to their "
                              "faces with unicycle commands; expected false for boats")
    elif sc.plant.kind != "ground":
        raise ConfigError(f"plant.kind: the controller drives ground robots or boats, got "
                          f"{sc.plant.kind!r}")
    mode = sc.placement.mode
    task = sc.controller.task.enabled or mode == "scattered"
    if task and sc.controller.command != "velocity":
        raise ConfigError("controller.command: the task state machine drives the robots with "
                          f"unicycle commands; expected \"velocity\", got {sc.controller.command!r}")
    if task and sc.controller.contact.enabled:
        raise ConfigError("controller.contact.enabled: the task state machine re-engages a "
                          "lost face itself; expected false")
    if sc.robots < 2:
        raise ConfigError(f"robots: a cluster needs at least 2 robots, got {sc.robots}")
    n6 = len(sc.controller.hybrid.selection)
    if n6 not in (6, 3 * sc.robots):
        raise ConfigError(f"controller.hybrid.selection: expected 6 values (spread over the "
                          f"cluster) or 3 x robots = {3 * sc.robots}, got {n6}")
    paper = mode == "paper" and sc.object is None
    if sc.controller.kind == "dynamic" and not paper:
        raise ConfigError("controller.kind: the dynamic controller drives the paper's two "
                          "robots behind the [box]; expected \"kinematic\" here")
    if sc.plant.kind == "ground":  # the formation it will push in, planned now (cached)
        from testbed.placement import formation_for

        formation_for(sc)
    if sc.controller.contact.enabled and not paper:
        raise ConfigError("controller.contact.enabled: contact recovery knows the paper's "
                          "rear-face slots only; expected false here")


def check_scenario(sc: Scenario) -> None:
    """Every role's implementation resolves, and the built-in controller can push the
    scenario's object (fails at load, naming the key)."""
    for role in ROLES:
        where, spec = spec_for(role, sc)
        if spec != EXTERNAL:
            factory_for(spec, where)
    check_builtin_controller(sc)
    if sc.plant.kind == "ground":  # an infeasible plan or no room to scatter: here, not mid-build
        from testbed.scenario import for_trial, robot_start_poses

        robot_start_poses(sc, for_trial(sc, 0)[1])


def build_node(node_name: str, sc: Scenario, box_pose: tuple[float, float, float],
               module: str | None = None) -> Node:
    """The node for ``node_name`` from the implementation the scenario (or ``module``) names."""
    role, robot_id = role_of(node_name)
    where, spec = spec_for(role, sc)
    if role == "controller" and module is None:
        check_builtin_controller(sc)
    if (module or spec) == EXTERNAL:
        raise ConfigError(f"{where}: \"external\" nodes are processes of their own; only the "
                          "Zenoh runtime runs them (testbed run --runtime zenoh)")
    node = factory_for(module or spec, where)(sc, box_pose, robot_id)
    if not isinstance(node, Node):
        raise ConfigError(f"{where}: {module or spec!r} built a {type(node).__name__}, "
                          "not a testbed.api.Node")
    if node.name != node_name:
        raise ConfigError(f"{where}: {module or spec!r} built a node named {node.name!r} "
                          f"for {node_name!r}")
    return node
