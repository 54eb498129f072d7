"""The plant's direct chipmunk reads and writes (issue 14, item 4) equal what pymunk's
properties give, to the bit, in a push with contact, sliding and turning: the friction
caps, the wheels' ground body, the plate's force and angle."""

from __future__ import annotations

import math

from plant_sim.objects import friction_caps
from plant_sim.world import BOX, World
from testbed.scenario import BoxConfig, PlantConfig, RobotConfig

BOXCFG = BoxConfig(mass_kg=20.0, mu_static=0.5, mu_kinetic=0.4)


def pushing_world() -> World:
    r = RobotConfig()
    x = -(BOXCFG.length_m / 2 + r.plate_gap_m + r.plate_depth_m + r.length_m / 2 + 0.005)
    return World(BOXCFG, r, PlantConfig(), (0.0, 0.0, 0.0), [(x, 0.3, 0.0), (x, -0.3, 0.05)])


def plate_force_by_pymunk(w: World, i: int) -> tuple[float, bool]:
    plate = w.robots[i].plate
    n = plate.rotation_vector
    total, contact = 0.0, False

    def each(arb):  # noqa: ANN001, ANN202
        nonlocal total, contact
        a, b = arb.shapes
        if a.collision_type == BOX or b.collision_type == BOX:
            j = arb.total_impulse
            total += abs(j.x * n.x + j.y * n.y)
            contact = True

    plate.each_arbiter(each)
    return total / w.dt_s, contact


def test_direct_reads_and_writes_equal_pymunks_properties():
    w = pushing_world()
    seen_contact = seen_sliding = False
    for k in range(1200):  # 5 s: contact, break-away, sliding, a turn
        if k % 12 == 0:
            w.set_wheels(1, 0.25, 0.25 + 0.1 * math.sin(k / 200))
            w.set_wheels(2, 0.25, 0.2)
        drive = w.steps % w.drive_every == 0
        w.step()
        if drive:  # the ground bodies were just set (the heading: the test below)
            for rs in w.robots:
                v = 0.5 * (rs.left_mps + rs.right_mps)
                assert rs.ground.angular_velocity == (rs.right_mps - rs.left_mps) / w.robot_cfg.track_m
                assert abs(rs.ground.velocity.length - abs(v)) < 1e-12
        for f in w.obj.frictions:  # caps from the state now, through both paths
            f.update(w.dt_s)
            b = f.body
            want = friction_caps(f.limits, b.velocity.length, b.angular_velocity,
                                 f.pivot.impulse / w.dt_s, f.gear.impulse / w.dt_s, f.v_stick_mps)
            assert (f.pivot.max_force, f.gear.max_force) == want
            seen_sliding |= b.velocity.length > f.v_stick_mps
        for i, rs in enumerate(w.robots):
            got = w.plate_force(rs)
            assert got == plate_force_by_pymunk(w, i)
            seen_contact |= got[1]
            assert w.plate_angle_rad(rs) == math.remainder(rs.plate.angle - rs.body.angle,
                                                            2 * math.pi)
    assert seen_contact and seen_sliding


def test_the_ground_body_moves_along_the_mid_interval_heading():
    w = pushing_world()
    w.set_wheels(1, 0.2, 0.3)
    w.set_wheels(2, 0.3, 0.2)
    for _ in range(40):
        w.step()
    rs = w.robots[0]
    th0 = rs.body.angle  # the heading the next drive update reads
    assert w.steps % w.drive_every == 0
    w._drive(rs, w.dt_s * w.drive_every)
    v = 0.5 * (rs.left_mps + rs.right_mps)
    th = th0 + 0.5 * rs.ground.angular_velocity * w.dt_s * w.drive_every
    assert tuple(rs.ground.velocity) == (v * math.cos(th), v * math.sin(th))
    assert w.bodies() == w.bodies() and w.bodies() is not w.bodies()  # a fresh list each time
    assert [n for n, _ in w.bodies()] == ["box", "robot_1", "robot_2"]
