"""N robots and other objects (issue 13, items 5-6): the new scenarios load and their plant,
tracker and robot agents run on the simulation driver; 16 robots round a polygon; the
built-in controller refuses what it cannot push, naming the key."""

from __future__ import annotations

import glob
import math

import pytest

from testbed import keys
from testbed.config import ConfigError
from testbed.impair import LinkTable
from testbed.messages import TrackedPose, TruthState, VelocityCommand
from testbed.nodes import build_node, check_scenario
from testbed.placement import start_poses
from testbed.scenario import Scenario, for_trial, load_scenario, parse_scenario
from testbed.shapes import body_shapes, compose_pose, distance_to_parts_m, object_parts_m
from testbed.sim import SimDriver

NEW = {"three_long_box": (3, ["box"]), "four_two_faces": (4, ["box"]),
       "lshape_three": (3, ["box"]), "hinged": (3, ["box", "box_b"]),
       "scattered_approach": (2, ["box"])}


class Tap:
    """A sink that keeps the plant's truth and the tracker's poses."""

    record_decisions = False

    def __init__(self) -> None:
        self.truth: list[TruthState] = []
        self.tracked: dict[str, list[TrackedPose]] = {}
        self.wheels = 0

    def on_publish(self, key, payload, msg, sender, now_ns, epoch=None):  # noqa: ANN001
        if isinstance(msg, TruthState):
            self.truth.append(msg)
        elif isinstance(msg, TrackedPose):
            self.tracked.setdefault(msg.body, []).append(msg)
        elif key.endswith("/wheels"):
            self.wheels += 1

    def on_decision(self, *a):  # noqa: ANN001, ANN002
        pass


def run_without_controller(sc: Scenario, box_pose, seconds: float,
                           v_mps: float = 0.0) -> tuple[Tap, SimDriver]:
    """Plant, tracker and every robot agent; ``v_mps``: a 10 Hz forward command to each
    agent from the controller's keys (the controller itself is not built)."""
    names = ["plant", "tracker", *[f"robot_{i}" for i in sc.robot_ids]]
    tap = Tap()
    drv = SimDriver([build_node(n, sc, box_pose) for n in names], LinkTable(sc.links, sc.run.seed),
                    tap, run_id=sc.run.run_id, trust=sc.trust)
    seq = [0]

    def command(now_ns: int) -> list:
        seq[0] += 1
        drv.call_at(now_ns + 100_000_000, command, sender="controller")
        return [(keys.cmd(sc.run.run_id, i), VelocityCommand(now_ns, seq[0], i, v_mps, 0.0))
                for i in sc.robot_ids]

    if v_mps:
        drv.call_at(50_000_000, command, sender="controller")
    drv.run_until(round(seconds * 1e9))
    return tap, drv


def test_every_new_scenario_loads_and_its_plant_and_tracker_run():
    for name, (n, bodies) in NEW.items():
        sc, pose = for_trial(load_scenario(f"deploy/scenarios/{name}.toml"), 0)
        assert sc.robots == n, name
        check_scenario(sc)  # the built-in controller pushes N robots on the planned faces
        tap, _ = run_without_controller(sc, pose, 2.0)
        names = [b.name for b in tap.truth[-1].bodies]
        assert names == bodies + [f"robot_{i}" for i in sc.robot_ids], name
        assert len(tap.truth) == 120, name  # 60 Hz
        for body in names:  # every body tracked at 10 Hz (2 % dropout)
            assert len(tap.tracked.get(body, [])) >= 15, (name, body)
        first = {b.name: b for b in tap.truth[0].bodies}
        last = {b.name: b for b in tap.truth[-1].bodies}
        for b in names:  # nothing commanded: nothing moves (no overlap at the start either)
            assert math.hypot(last[b].x_m - first[b].x_m, last[b].y_m - first[b].y_m) < 0.01, (name, b)


def test_optimised_starts_put_each_plate_just_off_a_face_and_scattered_ones_2_to_5_m_away():
    for name in ("three_long_box", "four_two_faces", "lshape_three", "hinged"):
        sc, pose = for_trial(load_scenario(f"deploy/scenarios/{name}.toml"), 1)
        parts = [tuple(compose_pose(pose, (x, y, 0.0))[:2] for x, y in part)
                 for part in object_parts_m(sc.object_spec)]
        reach = sc.robot.length_m / 2 + sc.robot.plate_gap_m  # centre to plate hinge
        for x, y, h in start_poses(sc, pose):  # square to the face or along the push
            hinge = (x + reach * math.cos(h), y + reach * math.sin(h))
            assert distance_to_parts_m(hinge, parts) == pytest.approx(
                sc.robot.plate_depth_m + 0.01, abs=1e-6), name
    sc = load_scenario("deploy/scenarios/scattered_approach.toml")
    for trial in range(3):
        sc_t, pose = for_trial(sc, trial)
        parts = [tuple(compose_pose(pose, (x, y, 0.0))[:2] for x, y in part)
                 for part in object_parts_m(sc_t.object_spec)]
        poses = start_poses(sc_t, pose)
        assert poses != start_poses(for_trial(sc, trial + 1)[0], pose)  # seeded per trial
        for x, y, _ in poses:
            assert 2.0 <= distance_to_parts_m((x, y), parts) <= 5.0
            x0, y0, x1, y1 = sc_t.plant.walls
            assert x0 < x < x1 and y0 < y < y1


def test_the_tracker_tags_each_part_of_a_hinged_object_and_its_pose_is_the_parts():
    sc, pose = for_trial(load_scenario("deploy/scenarios/hinged.toml",
                                       ["tracker.sigma_m=0.0", "tracker.dropout=0.0"]), 0)
    tap, _ = run_without_controller(sc, pose, 1.0)
    truth = {b.name: b for b in tap.truth[-1].bodies}
    for shape in body_shapes(sc.object_spec):
        x, y, h = compose_pose(pose, shape.com_pose)
        assert (truth[shape.name].x_m, truth[shape.name].y_m) == pytest.approx((x, y), abs=1e-6)
        p = tap.tracked[shape.name][-1]
        assert (p.x_m, p.y_m, p.heading_rad) == pytest.approx((x, y, math.remainder(h, math.tau)), abs=1e-6)


def test_sixteen_robots_round_a_polygon_drive_into_it_and_push_it():
    octagon = [[round(1.5 * math.cos(k * math.pi / 4), 6), round(1.5 * math.sin(k * math.pi / 4), 6)]
               for k in range(8)]
    sc = parse_scenario(f"""
robots = 16
[run]
duration_s = 4.0
[plant]
walls = []
[object]
kind = "polygon"
mass_kg = 60.0
vertices_m = {octagon}
[placement]
mode = "explicit"
""" + "".join(f"""
[[robot_start]]
x_m = {2.3 * math.cos(a):.6f}
y_m = {2.3 * math.sin(a):.6f}
heading_rad = {math.remainder(a + math.pi, math.tau):.6f}
""" for a in (2 * math.pi * k / 16 for k in range(16))))
    tap, drv = run_without_controller(sc, (0.0, 0.0, 0.0), 4.0, v_mps=0.3)
    assert [b.name for b in tap.truth[-1].bodies] == ["box"] + [f"robot_{i}" for i in range(1, 17)]
    assert tap.wheels > 16 * 4 * 40  # every agent drove its wheels at ~50 Hz
    bodies = {b.name: b for b in tap.truth[-1].bodies}
    for i in range(1, 17):  # each robot drove in from 2.3 m until its plate met the octagon
        r = bodies[f"robot_{i}"]
        assert 1.3 < math.hypot(r.x_m, r.y_m) < 2.0, i
    for name in bodies:
        assert len(tap.tracked[name]) >= 30  # 4 s at 10 Hz, 2 % dropout
    # pushed from all round, evenly: the octagon barely moves
    assert math.hypot(bodies["box"].x_m, bodies["box"].y_m) < 0.05


def test_bad_object_and_placement_config_fails_at_load_with_its_dotted_key():
    cases = [
        ('[object]\nkind = "circle"', r"object\.kind: expected one of"),
        ('[object]\nkind = "polygon"\nmass_kg = 1.0\nvertices_m = [[0, 0], [0, 1], [1, 0]]',
         r"object\.vertices_m: expected counter-clockwise"),
        ('[object]\nkind = "lshape"\nmass_kg = 1.0\narm_a_m = 0.3\narm_b_m = 1.0\nthickness_m = 0.5',
         r"object\.arm_a_m: expected > thickness_m"),
        ('[object]\nkind = "box"\nlength_m = 2.0', r"object\.length_m: unknown key.*\[box\]"),
        ('[object]\nkind = "hinged"\nhinge_m = [0, 0]\n[object.part_a]\nkind = "box"\nmass_kg = 1.0\n'
         'length_m = 1.0\nwidth_m = 1.0\n[object.part_b]\nkind = "box"\nmass_kg = -1.0\n'
         'length_m = 1.0\nwidth_m = 1.0', r"object\.part_b\.mass_kg: expected a value > 0"),
        ('[object]\nkind = "hinged"\nhinge_m = [0, 0]\n[object.part_a]\nkind = "box"\nmass_kg = 1.0\n'
         'length_m = 1.0\nwidth_m = 1.0', r"object\.part_b: missing"),
        ('[object]\nkind = "hinged"\nhinge_m = [5, 0]\n[object.part_a]\nkind = "box"\nmass_kg = 1.0\n'
         'length_m = 1.0\nwidth_m = 1.0\n[object.part_b]\nkind = "box"\nmass_kg = 1.0\n'
         'length_m = 1.0\nwidth_m = 1.0', r"object\.hinge_m: expected a point within"),
        ("robots = 3", r"placement\.mode: \"paper\" places two robots"),
        ("robots = 65", r"robots: expected a value >= 1 and <= 64"),
        ('robots = 3\n[placement]\nmode = "explicit"\n[[robot_start]]\nx_m = 1.0',
         r"robot_start: expected 3 poses"),
        ('[[robot_start]]\nx_m = 1.0', r"robot_start: given with placement\.mode = \"paper\""),
        ('[placement]\nmode = "scattered"\nmin_m = 6.0', r"placement\.min_m: expected <= max_m"),
    ]
    for text, match in cases:
        with pytest.raises(ConfigError, match=match):
            parse_scenario(text)


def test_the_builtin_controller_refuses_what_it_cannot_drive_naming_the_key():
    with pytest.raises(ConfigError, match=r'^placement\.mode: "paper" places two robots'):
        load_scenario("deploy/scenarios/paper.toml", ["robots=3"])
    nine = [f"controller.hybrid.{k}=[{', '.join(['1.0'] * 9)}]"  # a 3-robot cluster's gains
            for k in ("kp_force", "kff", "kp_pos", "ki_pos", "selection", "pos_rate_max")]
    sc = load_scenario("deploy/scenarios/three_long_box.toml", [*nine, "robots=4"])
    with pytest.raises(ConfigError, match=r"^controller\.hybrid\.selection: expected 6 values .* 12, got 9"):
        build_node("controller", sc, (0.0, 0.0, 0.0))
    sc = load_scenario("deploy/scenarios/three_long_box.toml", ["controller.contact.enabled=true"])
    with pytest.raises(ConfigError, match=r"^controller\.contact\.enabled: contact recovery knows"):
        build_node("controller", sc, (0.0, 0.0, 0.0))
    sc = load_scenario("deploy/scenarios/three_long_box.toml",
                       ['controller.kind="dynamic"', 'robot.command="torque"'])
    with pytest.raises(ConfigError, match=r"^controller\.kind: the dynamic controller drives"):
        build_node("controller", sc, (0.0, 0.0, 0.0))
    sc = load_scenario("deploy/scenarios/scattered_approach.toml",
                       ['controller.command="holonomic"', 'robot_agent.mode="onboard"'])
    with pytest.raises(ConfigError, match=r"^controller\.command: the task state machine drives"):
        build_node("controller", sc, (0.0, 0.0, 0.0))
    sc = load_scenario("deploy/scenarios/paper.toml", ["controller.task.enabled=true",
                                                       "controller.contact.enabled=true"])
    with pytest.raises(ConfigError, match=r"^controller\.contact\.enabled: the task state machine"):
        build_node("controller", sc, (0.0, 0.0, 0.0))


def test_every_shipped_scenario_still_loads():
    for path in sorted(glob.glob("deploy/scenarios/*.toml")):
        load_scenario(path)


def test_a_placement_that_cannot_be_made_fails_at_load_naming_the_key():
    from testbed.nodes import check_scenario

    sc = load_scenario("deploy/scenarios/scattered_approach.toml",
                       ["placement.min_m=40.0", "placement.max_m=41.0",  # beyond the walls
                        'controller.module="external"'])  # past the built-in's refusal
    with pytest.raises(ConfigError, match=r"^placement: no room to scatter"):
        check_scenario(sc)


def test_ground_only_settings_are_refused_with_a_marine_plant():
    for ov, key in (('placement.mode="optimised"', "placement.mode"),
                    ('robot.command="torque"', "robot.command"),
                    ("robot_start=[{x_m = 1.0, y_m = 0.0, heading_rad = 0.0}]", "robot_start")):
        with pytest.raises(ConfigError, match=rf"^{key}: a ground-plant setting"):
            load_scenario("deploy/scenarios/marine.toml", [ov])
