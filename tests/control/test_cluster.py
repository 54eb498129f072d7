import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from control.cluster import (
    SingularConfigurationError,
    TwoRobotCluster,
    cluster_force,
    cluster_velocity,
    robot_force,
    robot_velocity,
)
from control.geometry import wrap_angle, wrap_angles

K = TwoRobotCluster()
coord = st.floats(-5, 5)
angle = st.floats(-math.pi + 1e-9, math.pi)


@st.composite
def cluster_poses(draw):
    return np.array([draw(coord), draw(coord), draw(angle), draw(st.floats(0.05, 3)),
                     draw(angle), draw(angle)])


@st.composite
def robot_poses(draw):
    r = np.array([draw(coord), draw(coord), draw(angle), draw(coord), draw(coord), draw(angle)])
    if math.hypot(r[0] - r[3], r[1] - r[4]) < 0.1:
        r[3] += 0.5
    return r


def assert_pose_close(a, b, angular):
    diff = a - b
    diff[list(angular)] = wrap_angles(diff[list(angular)])
    np.testing.assert_allclose(diff, 0.0, atol=1e-9)


@given(cluster_poses())
def test_forward_of_inverse_is_identity(c):
    assert_pose_close(K.forward(K.inverse(c)), c, [2, 4, 5])


@given(robot_poses())
def test_inverse_of_forward_is_identity(r):
    assert_pose_close(K.inverse(K.forward(r)), r, [2, 5])


def test_definition_matches_paper_geometry():
    # robot 1 at +y, robot 2 at -y, both facing +x: y_C points to robot 1 -> theta_c = 0
    c = K.forward(np.array([1.0, 0.7, 0.1, 1.0, -0.3, -0.2]))
    np.testing.assert_allclose(c, [1.0, 0.2, 0.0, 0.5, 0.1, -0.2], atol=1e-12)
    # swap the robots: the cluster frame turns round
    c2 = K.forward(np.array([1.0, -0.3, 0.0, 1.0, 0.7, 0.0]))
    assert abs(abs(c2[2]) - math.pi) < 1e-12


def _fd_jacobian(r, h=1e-6):
    j = np.zeros((6, 6))
    for k in range(6):
        e = np.zeros(6)
        e[k] = h
        d = K.forward(r + e) - K.forward(r - e)
        d[[2, 4, 5]] = wrap_angles(d[[2, 4, 5]])
        j[:, k] = d / (2 * h)
    return j


@settings(max_examples=200)
@given(robot_poses())
def test_analytic_jacobian_matches_central_differences(r):
    np.testing.assert_allclose(K.jacobian(r), _fd_jacobian(r), rtol=1e-6, atol=1e-6)


@given(robot_poses())
def test_jacobian_times_inverse_is_identity(r):
    c = K.forward(r)
    np.testing.assert_allclose(K.jacobian(r) @ K.jacobian_inverse(c), np.eye(6), atol=1e-9)


@given(robot_poses(), st.lists(st.floats(-2, 2), min_size=6, max_size=6),
       st.lists(st.floats(-50, 50), min_size=6, max_size=6))
def test_virtual_work_duality(r, rdot, f):
    rdot, f = np.array(rdot), np.array(f)
    c = K.forward(r)
    cdot = cluster_velocity(K, r, rdot)
    tau = cluster_force(K, c, f)
    assert f @ rdot == pytest.approx(tau @ cdot, rel=1e-9, abs=1e-7)


@given(cluster_poses(), st.lists(st.floats(-50, 50), min_size=6, max_size=6))
def test_force_maps_round_trip(c, tau):
    tau = np.array(tau)
    np.testing.assert_allclose(cluster_force(K, c, robot_force(K, c, tau)), tau, atol=1e-8)


@given(cluster_poses(), st.lists(st.floats(-2, 2), min_size=6, max_size=6))
def test_velocity_maps_round_trip(c, cdot):
    cdot = np.array(cdot)
    r = K.inverse(c)
    np.testing.assert_allclose(cluster_velocity(K, r, robot_velocity(K, c, cdot)), cdot, atol=1e-9)


def test_singularity_is_a_clear_error():
    with pytest.raises(SingularConfigurationError, match="theta_c is undefined"):
        K.forward(np.array([1.0, 1.0, 0.0, 1.0, 1.0, 0.0]))
    with pytest.raises(SingularConfigurationError):
        K.jacobian_inverse(np.array([0, 0, 0, 0.0, 0, 0]))


def test_wrap_angle_convention():
    assert wrap_angle(math.pi) == math.pi
    assert wrap_angle(-math.pi) == math.pi
    assert wrap_angle(3 * math.pi) == pytest.approx(math.pi)
    assert wrap_angle(0.1 - 2 * math.pi) == pytest.approx(0.1)
