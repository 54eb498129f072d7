"""The boat-level velocity law and the vessel model it uses (control.vessel_level)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from control.dynamic import PlanarBody, pose_space_dynamics
from control.vessel_level import (
    Thrusters,
    VelocityGains,
    VesselModel,
    body_velocity_reference,
    velocity_to_wrench,
)
from plant_sim.vessel import Hull, thrust_wrench
from testbed.scenario import BoatConfig, HullConfig, ThrusterConfig

CS2 = VesselModel.from_fields(HullConfig())  # CyberShip II, the scenario's default boat
nus = st.tuples(st.floats(-1.0, 1.0), st.floats(-0.5, 0.5), st.floats(-1.0, 1.0))


def matrices_inverse_dynamics(m: VesselModel, nu: tuple[float, float, float],
                              nu_dot: tuple[float, float, float]) -> np.ndarray:
    """M nu_dot + C(nu) nu + D(nu) nu from the matrices (the written-out form's reference)."""
    n = np.array(nu)
    c = m.coriolis_rb_matrix(nu) + m.coriolis_a_matrix(nu)
    return m.mass_matrix() @ np.array(nu_dot) + (c + m.damping_matrix(nu)) @ n


def test_the_model_is_the_scenarios_hull_field_by_field():
    names = {f.name for f in dataclasses.fields(VesselModel)}
    assert names <= {f.name for f in dataclasses.fields(HullConfig)}
    for name in names:
        assert getattr(CS2, name) == getattr(HullConfig(), name), name
    boat = BoatConfig(mass_kg=30.0, x_uu=-2.0)  # a [marine.boat] table's numbers come through
    assert VesselModel.from_fields(boat).mass_kg == 30.0
    assert VesselModel.from_fields(boat).x_uu == -2.0


@settings(max_examples=60, deadline=None)
@given(nus, nus)
def test_feed_forward_is_exact_at_nu_equal_nu_d(nu_d, nu_dot_d):
    tau = velocity_to_wrench(nu_d, nu_d, nu_dot_d, CS2, VelocityGains(3.0, 2.0, 5.0))
    assert tau == pytest.approx(matrices_inverse_dynamics(CS2, nu_d, nu_dot_d), abs=1e-9)


@settings(max_examples=60, deadline=None)
@given(nus)
def test_the_fast_path_is_the_matrices_and_the_cluster_laws_body_model(nu):
    n = np.array(nu)
    assert CS2.hydro(*nu) == pytest.approx(matrices_inverse_dynamics(CS2, nu, (0, 0, 0)), abs=1e-9)
    # control.dynamic's C(nu) nu from M alone (Fossen 2011, Thm. 3.2) agrees with C_RB + C_A
    body = PlanarBody(CS2.mass_matrix())
    assert CS2.coriolis(n) == pytest.approx(body.coriolis(n), abs=1e-9)
    # and the plant steps with the same numbers
    assert Hull(HullConfig()).restoring(nu) == pytest.approx(-(CS2.coriolis(n) + CS2.damping(n)))


def test_it_is_a_body_model_of_the_dynamic_cluster_controller():
    """control.dynamic's pose-space form of this model holds for its own accelerations."""
    psi, nu, tau = 0.7, np.array([0.3, -0.05, 0.2]), np.array([1.5, 0.2, -0.1])
    nu_dot = np.linalg.solve(CS2.mass_matrix(), tau - CS2.hydro(*nu))
    c, s = math.cos(psi), math.sin(psi)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    eta_dot = rot @ nu
    eta_dd = rot @ (nu_dot + np.array([-nu[2] * nu[1], nu[2] * nu[0], 0.0]))
    m, v, f = pose_space_dynamics(CS2, np.array([1.0, 2.0, psi]), eta_dot)
    assert m @ eta_dd + v + f == pytest.approx(rot @ tau, abs=1e-12)


@pytest.mark.parametrize("nu_d", [(0.2, 0.0, 0.0), (0.15, 0.03, 0.1), (-0.1, 0.0, -0.2)])
def test_on_the_models_own_dynamics_the_error_decays_as_the_gains_say(nu_d):
    """Euler on M nu_dot = tau - C(nu) nu - D(nu) nu: e_(k+1) = (1 - k dt) e_k, exactly."""
    gains, dt = VelocityGains(0.8, 1.5, 2.0), 0.01
    m_inv = np.linalg.inv(CS2.mass_matrix())
    nu = np.zeros(3)
    k = np.array([gains.k_surge, gains.k_sway, gains.k_yaw])
    steps = 500
    for _ in range(steps):
        tau = velocity_to_wrench(tuple(nu), nu_d, (0.0, 0.0, 0.0), CS2, gains)
        nu = nu + dt * m_inv @ (np.array(tau) - CS2.hydro(*nu))
    expected = np.array(nu_d) * (1.0 - (1.0 - k * dt) ** steps)
    assert nu == pytest.approx(expected, abs=1e-9)
    assert nu == pytest.approx(nu_d, abs=0.02 * max(map(abs, nu_d)))  # 5 s: e^-4 and less


def test_it_tracks_a_turning_reference_on_the_plants_own_hull():
    """A continuous-time check on the plant's Hull.accel (the pymunk world's model):
    CyberShip II is directionally unstable, the loop holds it on a sinuous reference."""
    hull = Hull(HullConfig())
    gains = VelocityGains(1.0, 1.0, 1.0)

    def ref(t: float) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        return ((0.2 + 0.05 * math.sin(0.5 * t), 0.02 * math.cos(0.3 * t), 0.15 * math.sin(0.4 * t)),
                (0.025 * math.cos(0.5 * t), -0.006 * math.sin(0.3 * t), 0.06 * math.cos(0.4 * t)))

    def f(t: float, y: np.ndarray) -> list[float]:
        nu_d, nu_dot_d = ref(t)
        tau = velocity_to_wrench(tuple(y), nu_d, nu_dot_d, CS2, gains)
        return list(hull.accel((y[0], y[1], y[2]), tau))

    sol = solve_ivp(f, (0.0, 30.0), [0.0, 0.0, 0.0], rtol=1e-8, atol=1e-10, dense_output=True)
    for t in (20.0, 25.0, 30.0):  # the start's error has decayed (e^-20); tracking is exact
        assert sol.sol(t) == pytest.approx(ref(t)[0], abs=1e-5)
    # without the feedback the same feed-forward loses the reference (open-loop instability)
    def g(t: float, y: np.ndarray) -> list[float]:
        nu_d, nu_dot_d = ref(t)
        tau = velocity_to_wrench(tuple(y), nu_d, nu_dot_d, CS2, VelocityGains(0.0, 0.0, 0.0))
        return list(hull.accel((y[0], y[1], y[2]), tau))
    open_loop = solve_ivp(g, (0.0, 30.0), [0.0, 0.0, 0.0], rtol=1e-8, atol=1e-10)
    assert abs(open_loop.y[0, -1] - ref(30.0)[0][0]) > 0.05


def test_body_reference_rates_are_the_derivative_of_the_body_velocity():
    """nu_d(t) = R(psi(t))^T v(t) for a boat turning at r: differentiate numerically."""
    r = 0.3

    def world(t: float) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        return ((0.2 * math.cos(t), 0.1 + 0.05 * t, 0.4 * math.sin(t)),
                (-0.2 * math.sin(t), 0.05, 0.4 * math.cos(t)))

    t, h = 1.3, 1e-6
    nu, nu_dot = body_velocity_reference(*world(t), 0.2 + r * t, r)
    plus = body_velocity_reference(*world(t + h), 0.2 + r * (t + h), r)[0]
    minus = body_velocity_reference(*world(t - h), 0.2 + r * (t - h), r)[0]
    fd = [(a - b) / (2 * h) for a, b in zip(plus, minus)]
    assert nu_dot == pytest.approx(fd, abs=1e-7)
    speed = math.hypot(*world(t)[0][:2])
    assert math.hypot(nu[0], nu[1]) == pytest.approx(speed)


CS2_THRUSTERS = BoatConfig().thrusters
wrenches = st.tuples(st.floats(-5.0, 5.0), st.floats(-2.0, 2.0), st.floats(-1.0, 1.0))


@settings(max_examples=80, deadline=None)
@given(wrenches)
def test_saturation_keeps_the_direction_and_the_plants_allocation_gives_it_exactly(tau):
    ts = Thrusters(CS2_THRUSTERS)
    out, s = ts.saturate(tau)
    assert 0.0 <= s <= 1.0
    assert out == pytest.approx(np.multiply(s, tau), abs=1e-9)  # B is square: all of it, scaled
    f = ts.allocate(out)
    assert all(t.min_n - 1e-9 <= x <= t.max_n + 1e-9 for t, x in zip(CS2_THRUSTERS, f))
    assert thrust_wrench(f, CS2_THRUSTERS) == pytest.approx(out, abs=1e-9)  # no clip was needed
    if s < 1.0:  # and it is the largest such scale: one thruster is at a limit
        assert any(math.isclose(x, t.max_n, abs_tol=1e-9) or math.isclose(x, t.min_n, abs_tol=1e-9)
                   for t, x in zip(CS2_THRUSTERS, f))
    else:
        assert out == pytest.approx(tau, abs=1e-9)


def test_a_one_way_thruster_asked_to_pull_gives_nothing_and_a_missing_axis_is_dropped():
    tug = Thrusters([ThrusterConfig(-0.5, 0.0, 0.0, max_n=2.0, min_n=0.0)])  # one stern pusher
    assert tug.saturate((1.0, 0.0, 0.0)) == ((1.0, 0.0, 0.0), 1.0)
    assert tug.saturate((-1.0, 0.0, 0.0)) == ((0.0, 0.0, 0.0), 0.0)
    (x, y, n), s = tug.saturate((3.0, 1.0, 0.2))  # it cannot sway or turn: surge only, to 2 N
    assert (x, y, n) == pytest.approx((2.0, 0.0, 0.0)) and s == pytest.approx(2.0 / 3.0)
