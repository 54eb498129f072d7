import math

import numpy as np
import pytest

from control.cluster import TwoRobotCluster
from control.hybrid import (
    HybridParams,
    HybridState,
    force_law,
    hybrid_step,
    rigid_cluster_velocity,
    robot_velocities_world,
    selection_matrices,
)
from control.robot_level import RobotLevelParams, robot_level

K = TwoRobotCluster()
ANG = K.angular


def _step(params, tau_m=np.zeros(6), c=np.zeros(6), rigid=np.zeros(6)):
    c_d = np.array([0.3, 0.2, 0.1, 0.6, 0.05, -0.05])
    tau_d = np.array([50.0, 0.0, 5.0, 0.0, 0.0, 0.0])
    return hybrid_step(params, HybridState(), ANG, c, c_d, tau_d, tau_m, rigid, 0.05)[1]


def test_selection_all_position_passes_only_position_terms():
    out = _step(HybridParams(selection=(1.0,) * 6, kp_pos=(1.0,) * 6, object_motion_ff=False))
    np.testing.assert_allclose(out.cdot_cmd, [0.3, 0.2, 0.1, 0.6, 0.05, -0.05])


def test_selection_all_force_passes_only_force_terms():
    p = HybridParams(selection=(0.0,) * 6, kp_force=(0.01,) * 6, kff=(0.001,) * 6,
                     theta_rate_max_radps=10.0)
    out = _step(p, rigid=np.ones(6))  # ride-along must not leak into force dims
    np.testing.assert_allclose(out.cdot_cmd, [0.55, 0, 0.055, 0, 0, 0])


def test_default_selection_mixes_as_the_paper():
    s, sp = selection_matrices(HybridParams().selection)
    assert np.diag(s).tolist() == [0, 1, 0, 1, 1, 1]
    np.testing.assert_array_equal(s + sp, np.eye(6))


def test_conditioner_limits_theta_rate():
    p = HybridParams(kp_force=(0, 0, 1.0, 0, 0, 0), kff=(0,) * 6, theta_rate_max_radps=0.2)
    assert _step(p).cdot_cmd[2] == pytest.approx(0.2)


def test_force_law_feed_forward_sets_speed_at_zero_error():
    tau = np.array([60.0, 0, 0, 0, 0, 0])
    assert force_law(tau, tau, np.full(6, 1.0), np.full(6, 0.002))[0] == pytest.approx(0.12)


def test_integral_term_removes_steady_offset_only_when_enabled():
    c = np.array([0, 0, 0, 0.5, 0, 0.0])
    c_d = np.array([0, 0, 0, 0.6, 0, 0.0])
    p_off = HybridParams(object_motion_ff=False)
    p_on = HybridParams(ki_pos=(0, 0, 0, 1.0, 0, 0), object_motion_ff=False)
    s_off = s_on = HybridState()
    for _ in range(20):
        s_off, o_off = hybrid_step(p_off, s_off, ANG, c, c_d, np.zeros(6), np.zeros(6), np.zeros(6), 0.1)
        s_on, o_on = hybrid_step(p_on, s_on, ANG, c, c_d, np.zeros(6), np.zeros(6), np.zeros(6), 0.1)
    assert o_off.cdot_cmd[3] == pytest.approx(0.08)
    assert o_on.cdot_cmd[3] == pytest.approx(0.08 + 0.2)


def test_rigid_ride_along_keeps_relative_pose():
    # box turning at 0.5 rad/s: robots moving with it see a zero relative cluster velocity
    r = np.array([-1.0, 0.5, 0.0, -1.0, -0.5, 0.0])
    cd = rigid_cluster_velocity(K, r, np.array([0.1, 0.0]), 0.5)
    rd = K.jacobian_inverse(K.forward(r)) @ cd
    np.testing.assert_allclose(rd, [0.1 - 0.25, -0.5, 0.5, 0.1 + 0.25, -0.5, 0.5], atol=1e-12)


def test_robot_velocities_rotate_into_world():
    c = np.array([0, 0, 0, 0.5, 0, 0.0])
    out = robot_velocities_world(K, c, np.array([0.2, 0, 0, 0, 0, 0]), math.pi)
    np.testing.assert_allclose(out, [-0.2, 0, 0, -0.2, 0, 0], atol=1e-12)


def test_robot_level_limits_and_projection():
    p = RobotLevelParams(k_heading=10.0, v_max_mps=0.5, omega_max_radps=1.0)
    v, w = robot_level(2.0, 0.0, 0.0, p)
    assert (v, w) == (0.5, 0.0)
    v, w = robot_level(0.3, 0.3, 0.0, p)
    assert v == pytest.approx(0.3 * math.sqrt(2) * math.cos(math.pi / 4))
    assert w == 1.0
    v, w = robot_level(0.0, -0.3, 0.0, RobotLevelParams(allow_reverse=False, k_heading=1.0))
    assert v == pytest.approx(0.0, abs=1e-12) and w == pytest.approx(-math.pi / 2)
