"""Validation of the plant against hand physics (issue: plant_sim)."""

import math

import numpy as np
import pytest

from plant_sim.world import World
from testbed.scenario import BoxConfig, PlantConfig, RobotConfig

G = 9.81
BOX = BoxConfig(mass_kg=20.0, mu_static=0.5, mu_kinetic=0.4)


def world(robot_poses=(), box=BOX, box_pose=(0.0, 0.0, 0.0), **plant):
    return World(box, RobotConfig(), PlantConfig(**plant), box_pose, list(robot_poses))


def behind_box(y=0.0, gap=0.005):
    r = RobotConfig()
    return (-(BOX.length_m / 2 + r.plate_gap_m + r.plate_depth_m + r.length_m / 2 + gap), y, 0.0)


def run(w, seconds, each=None):
    for _ in range(round(seconds / w.dt_s)):
        if each:
            each(w)
        w.step()


def test_push_below_static_friction_leaves_box_still():
    w = world()
    f = 0.95 * BOX.mu_static * BOX.mass_kg * G
    run(w, 2.0, lambda w: w.box.apply_force_at_local_point((f, 0.0), (0.0, 0.0)))
    assert w.box.position.length < 1e-6
    assert w.box.velocity.length < 1e-6


def test_push_above_static_friction_accelerates_at_kinetic_rate():
    w = world()
    f = 1.3 * BOX.mu_static * BOX.mass_kg * G
    run(w, 0.5, lambda w: w.box.apply_force_at_local_point((f, 0.0), (0.0, 0.0)))
    v0, t0 = w.box.velocity.x, w.time_s
    run(w, 1.0, lambda w: w.box.apply_force_at_local_point((f, 0.0), (0.0, 0.0)))
    a = (w.box.velocity.x - v0) / (w.time_s - t0)
    expected = (f - BOX.mu_kinetic * BOX.mass_kg * G) / BOX.mass_kg
    assert a == pytest.approx(expected, rel=0.02)


def test_torque_below_rotational_limit_does_not_turn():
    w = world()
    t = 0.95 * w.box_torque_static_nm
    run(w, 2.0, lambda w: setattr(w.box, "torque", t))
    assert abs(w.box.angle) < 1e-6
    w2 = world()
    run(w2, 1.0, lambda w: setattr(w.box, "torque", 1.2 * w2.box_torque_static_nm))
    assert abs(w2.box.angle) > 0.01  # and above it, it does


def test_casters_cut_friction():
    w = world(box=BoxConfig(casters=True, mu_casters=0.03))
    f = 0.2 * BOX.mu_static * BOX.mass_kg * G
    run(w, 1.0, lambda w: w.box.apply_force_at_local_point((f, 0.0), (0.0, 0.0)))
    assert w.box.velocity.x > 0.1


def test_robot_tracks_speed_without_side_slip():
    w = world([(5.0, 5.0, 0.3)])
    w.set_wheels(1, 0.35, 0.45)  # a curve: v = 0.4 m/s, omega = 0.25 rad/s
    worst_lat = 0.0
    for _ in range(int(4.0 / w.dt_s)):
        w.step()
        if w.time_s > 2.0:
            worst_lat = max(worst_lat, abs(w.lateral_speed_mps(1)))
    b = w.robots[0].body
    v_long = b.velocity.dot(b.rotation_vector)
    assert v_long == pytest.approx(0.4, rel=0.01)
    assert b.angular_velocity == pytest.approx(0.1 / 0.4, rel=0.01)
    assert worst_lat < 1e-3


def test_robot_respects_speed_and_acceleration_limits():
    w = world([(5.0, 5.0, 0.0)])
    w.set_wheels(1, 5.0, 5.0)
    run(w, 1.0)
    b = w.robots[0].body
    assert b.velocity.length == pytest.approx(RobotConfig().accel_max_mps2 * 1.0, rel=0.02)
    run(w, 4.0)
    assert b.velocity.length == pytest.approx(RobotConfig().v_max_mps, rel=0.01)


def test_steady_straight_push_plate_force_equals_kinetic_friction():
    w = world([behind_box()])
    w.set_wheels(1, 0.2, 0.2)
    forces = []
    run(w, 6.0, lambda w: forces.append(w.plate_force(w.robots[0])[0]) if w.time_s > 3.0 else None)
    assert w.box.velocity.x > 0.15
    kinetic = BOX.mu_kinetic * BOX.mass_kg * G
    assert np.mean(forces) == pytest.approx(kinetic, rel=0.05)


def test_beyond_traction_the_wheels_slip():
    w = world([behind_box()], box=BoxConfig(mass_kg=200.0, mu_static=0.9, mu_kinetic=0.8))
    w.set_wheels(1, 0.5, 0.5)
    run(w, 3.0)
    rs = w.robots[0]
    r = RobotConfig()
    limit = r.mu_traction * (r.mass_kg + r.plate_mass_kg) * G
    assert w.box.velocity.length < 1e-3  # the box does not move
    f, contact = w.plate_force(rs)
    assert contact and f <= 1.05 * limit  # force bounded by traction
    assert f > 0.8 * limit
    assert rs.left_mps == pytest.approx(0.5)  # wheels spin at speed: they slip
    assert rs.odom[0] - behind_box()[0] > 0.5  # and odometry runs away from the truth


def test_robot_sliding_off_the_end_hits_the_box_with_its_body():
    # plate mostly beyond the box's end: the body's corner meets the box's corner
    w = world([behind_box(y=BOX.width_m / 2 + 0.15)])
    w.set_wheels(1, 0.3, 0.3)
    worst_depth = 0.0
    for _ in range(int(3.0 / w.dt_s)):
        w.step()
        robot_shape = next(s for s in w.robots[0].body.shapes if s.collision_type == 2)
        for hit in w.space.shape_query(robot_shape):
            if hit.shape.body is w.box:
                for p in hit.contact_point_set.points:
                    worst_depth = min(worst_depth, p.distance)
    assert abs(w.box.angle) > 0.05  # the off-centre hit turned the box
    assert worst_depth > -0.02  # and the body never passed through it


def test_same_commands_same_trajectory():
    def traj():
        w = world([behind_box(0.3), behind_box(-0.3)])
        out = []
        for k in range(600):
            w.set_wheels(1, 0.2 + 0.1 * math.sin(k / 50), 0.25)
            w.set_wheels(2, 0.25, 0.2)
            w.step()
            out.append((*w.box.position, w.box.angle, *w.robots[0].body.position))
        return out

    assert traj() == traj()
