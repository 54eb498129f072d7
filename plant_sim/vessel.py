"""The 3-DOF surface-vessel model (Fossen) and its thrusters, free of any physics engine.

Fossen, *Handbook of Marine Craft Hydrodynamics and Motion Control* (Wiley 2011),
eqs. (6.1)-(6.2) in 3 DOF (surge u, sway v, yaw rate r at the hull origin CO)::

    eta_dot = R(psi) nu
    M nu_r_dot + C(nu_r) nu_r + D(nu_r) nu_r = tau + tau_env,   nu_r = nu - nu_c

with M = M_RB + M_A (rigid body and added mass), C = C_RB + C_A (Coriolis and
centripetal, both skew-symmetric) and D(nu) = D_lin + D_nl(nu) (Skjetne, Smogeli &
Fossen, "A nonlinear ship manoeuvering model: identification and adaptive control
with experiments for a model ship", MIC 25(1), 2004: the CyberShip II form, with
|u|u, u^3, |v|v, |r|v, |v|r, |r|r terms). Writing the rigid body in nu_r is exact
for a current that is constant and irrotational in the world frame (Fossen 2011,
Ch. 8, ocean currents), which gives nu_dot = nu_r_dot + nu_c_dot with
nu_c_dot = (r v_c, -r u_c, 0).

Frames: this plant's plane is right-handed with z up (x forward, y to port, yaw
counter-clockwise), Fossen's is NED (y starboard, z down). The two differ by a half
turn about x, which flips v, r, Y and N together, so every equation and every
published derivative (Y_v, N_r, Y_|v|v, ...) is unchanged; only a thruster's
``angle_rad`` and ``y_m`` read in this plant's frame.

The equations and their coefficients live once, in :class:`control.vessel_level.VesselModel`
(built from the scenario's :class:`~testbed.scenario.HullConfig` by field name), which the
boats' controller uses as its model: the matrices (:func:`mass_matrices`,
:func:`coriolis_rb`, :func:`coriolis_a`, :func:`damping`, for reading and for tests) and
the scalar fast path (:meth:`Hull.restoring`) that the world steps with; tests hold them
equal. Thrust allocation is :class:`control.vessel_level.Thrusters`' too, so what a robot
agent lets through (its saturation) is exactly what the plant's allocation can give.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from control.vessel_level import Thrusters, VesselModel
from control.vessel_level import allocation_matrix as _allocation_matrix
from testbed.scenario import HullConfig, ThrusterConfig

Vec3 = tuple[float, float, float]
Array = NDArray[np.float64]


def mass_matrices(h: HullConfig) -> tuple[Array, Array]:
    """M_RB and M_A at CO (Fossen 2011, Ch. 6, in 3 DOF)::

        M_RB = [[m, 0, 0], [0, m, m xg], [0, m xg, Iz]]
        M_A = -[[X_udot, 0, 0], [0, Y_vdot, Y_rdot], [0, N_vdot, N_rdot]]

    >>> rb, a = mass_matrices(HullConfig())   # CyberShip II
    >>> float((rb + a)[0, 0]), float((rb + a)[2, 2])
    (25.8, 2.76)
    """
    m = VesselModel.from_fields(h)
    return m.rigid_body_mass(), m.added_mass()


def coriolis_rb(h: HullConfig, nu: Sequence[float]) -> Array:
    """C_RB(nu) (:meth:`VesselModel.coriolis_rb_matrix`).

    >>> float(coriolis_rb(HullConfig(), (1.0, 0.0, 0.0))[1, 2])
    23.8
    """
    return VesselModel.from_fields(h).coriolis_rb_matrix(nu)


def coriolis_a(h: HullConfig, nu: Sequence[float]) -> Array:
    """C_A(nu) (:meth:`VesselModel.coriolis_a_matrix`).

    >>> float(coriolis_a(HullConfig(), (1.0, 0.0, 0.0))[1, 2])
    2.0
    """
    return VesselModel.from_fields(h).coriolis_a_matrix(nu)


def damping(h: HullConfig, nu: Sequence[float]) -> Array:
    """D(nu) = D_lin + D_nl(nu) (:meth:`VesselModel.damping_matrix`, Skjetne et al. 2004).

    >>> round(float(damping(HullConfig(), (0.5, 0.0, 0.0))[0, 0]), 4)  # 0.7225 + 0.6637 + 1.4666
    2.8528
    """
    return VesselModel.from_fields(h).damping_matrix(nu)


class Hull:
    """One hull's model with its inverse mass matrix precomputed (the stepping fast path)."""

    def __init__(self, cfg: HullConfig) -> None:
        self.cfg = cfg
        self.model = VesselModel.from_fields(cfg)
        self.m_rb, self.m_a = self.model.rigid_body_mass(), self.model.added_mass()
        self.m = self.m_rb + self.m_a
        self.m_inv = np.linalg.inv(self.m)
        self._mi = [[float(x) for x in row] for row in self.m_inv]

    def restoring(self, nu: Vec3) -> Vec3:
        """-(C(nu) nu + D(nu) nu): what the water and the body's own inertia give back [N, N m]."""
        x, y, n = self.model.hydro(nu[0], nu[1], nu[2])
        return -x, -y, -n

    def accel(self, nu: Vec3, tau: Vec3, current_body: tuple[float, float] = (0.0, 0.0)) -> Vec3:
        """nu_dot from M nu_r_dot = tau - C(nu_r) nu_r - D(nu_r) nu_r, nu_dot = nu_r_dot + nu_c_dot.

        ``current_body``: the current's velocity (u_c, v_c) in the body frame [m/s].

        >>> hull = Hull(HullConfig())
        >>> round(hull.accel((0.0, 0.0, 0.0), (2.0, 0.0, 0.0))[0], 4)   # 2 N / (23.8 + 2) kg
        0.0775
        """
        uc, vc = current_body
        u, v, r = nu
        fx, fy, fn = self.restoring((u - uc, v - vc, r))
        bx, by, bn = tau[0] + fx, tau[1] + fy, tau[2] + fn
        mi = self._mi
        return (mi[0][0] * bx + mi[0][1] * by + mi[0][2] * bn + r * vc,
                mi[1][0] * bx + mi[1][1] * by + mi[1][2] * bn - r * uc,
                mi[2][0] * bx + mi[2][1] * by + mi[2][2] * bn)

    def rigid_body_wrench(self, nu: Vec3, nu_dot: Vec3) -> Vec3:
        """M_RB nu_dot + C_RB(nu) nu at CO: the wrench that gives a bare rigid body of this
        mass and inertia the acceleration ``nu_dot`` (what a physics engine must be handed)."""
        h = self.cfg
        m, xg = h.mass_kg, h.xg_m
        u, v, r = nu
        ud, vd, rd = nu_dot
        crb = m * (xg * r + v)
        return (m * ud - crb * r, m * vd + m * xg * rd + m * u * r,
                m * xg * vd + h.iz_kgm2 * rd + crb * u - m * u * v)

    def kinetic_energy_j(self, nu: Sequence[float]) -> float:
        """0.5 nu^T M nu, rigid body and added mass [J]."""
        n = np.asarray(nu, dtype=float)
        return float(0.5 * n @ self.m @ n)


def rhs(hull: Hull, state: Sequence[float], tau: Vec3,
        current_world: tuple[float, float] = (0.0, 0.0)) -> list[float]:
    """d/dt of (x, y, psi, u, v, r): eta_dot = R(psi) nu and :meth:`Hull.accel`."""
    x, y, psi, u, v, r = state
    c, s = math.cos(psi), math.sin(psi)
    cur = (c * current_world[0] + s * current_world[1], -s * current_world[0] + c * current_world[1])
    ud, vd, rd = hull.accel((u, v, r), tau, cur)
    return [c * u - s * v, s * u + c * v, r, ud, vd, rd]


def surge_coast_mps(u0: float, t_s: float, m11: float, x_u: float, x_uu: float) -> float:
    """Free deceleration in pure surge, linear plus quadratic drag (u0 >= 0, X_u < 0).

    m11 du/dt = X_u u + X_|u|u u^2 is a Bernoulli equation; with a = -X_u, b = -X_|u|u,
    k = a / m11, 1/u obeys a linear ODE and::

        u(t) = a u0 e^(-k t) / (a + b u0 (1 - e^(-k t)))

    (b = 0: u0 e^(-k t); a = 0: u0 / (1 + b u0 t / m11)).

    >>> round(surge_coast_mps(1.0, 5.0, 25.8, -0.72253, -1.32742), 4)
    0.701
    """
    a, b = -x_u, -x_uu
    if a == 0.0:
        return u0 / (1.0 + b * u0 * t_s / m11)
    e = math.exp(-a * t_s / m11)
    return a * u0 * e / (a + b * u0 * (1.0 - e))


def steady_surge_mps(thrust_n: float, x_u: float, x_uu: float, x_uuu: float = 0.0) -> float:
    """The speed where drag balances a constant surge thrust T >= 0 (v = r = 0)::

        -X_u u - X_|u|u u^2 - X_uuu u^3 = T,  u >= 0

    With X_uuu = 0: u = (-a + sqrt(a^2 + 4 b T)) / (2 b), a = -X_u, b = -X_|u|u.

    >>> round(steady_surge_mps(2.0, -0.72253, -1.32742), 4)
    0.9851
    """
    a, b, c = -x_u, -x_uu, -x_uuu
    if c == 0.0:
        return thrust_n / a if b == 0.0 else (-a + math.sqrt(a * a + 4.0 * b * thrust_n)) / (2.0 * b)
    roots = np.roots([c, b, a, -thrust_n])
    real = [float(z.real) for z in roots if abs(z.imag) < 1e-9 and z.real >= 0.0]
    return min(real)


# -- thrusters -------------------------------------------------------------

def allocation_matrix(thrusters: Sequence[ThrusterConfig]) -> Array:
    """B with tau = B f (:func:`control.vessel_level.allocation_matrix`).

    >>> allocation_matrix([ThrusterConfig(-0.5, 0.1, 0.0)]).round(3).tolist()
    [[1.0], [0.0], [-0.1]]
    """
    return _allocation_matrix(thrusters)


def allocate(thrusters: Sequence[ThrusterConfig], tau: Vec3) -> list[float]:
    """f = pinv(B) tau, each clipped to its range (:meth:`control.vessel_level.Thrusters.allocate`).

    >>> f = allocate([ThrusterConfig(-0.5, 0.1, 0.0), ThrusterConfig(-0.5, -0.1, 0.0)], (1.0, 0.0, 0.0))
    >>> [round(x, 6) for x in f]
    [0.5, 0.5]
    """
    return Thrusters(thrusters).allocate(tau)


def thrusters_step(thrust_n: list[float], set_n: Sequence[float],
                   thrusters: Sequence[ThrusterConfig], dt_s: float) -> None:
    """Move each thrust toward its set point clipped to [min_n, max_n], at most slew_nps*dt.

    In place; a one-way thruster (min_n = 0) never pulls.

    >>> f = [0.0]; thrusters_step(f, [5.0], [ThrusterConfig(max_n=1.0, slew_nps=2.0)], 0.1); f
    [0.2]
    """
    for i, t in enumerate(thrusters):
        goal = min(t.max_n, max(t.min_n, set_n[i]))
        dv = t.slew_nps * dt_s
        thrust_n[i] += max(-dv, min(dv, goal - thrust_n[i]))


def thrust_wrench(thrust_n: Sequence[float], thrusters: Sequence[ThrusterConfig]) -> Vec3:
    """tau = B f at CO, body frame [N, N, N m]."""
    x = y = n = 0.0
    for f, t in zip(thrust_n, thrusters):
        c, s = math.cos(t.angle_rad), math.sin(t.angle_rad)
        x += f * c
        y += f * s
        n += f * (t.x_m * s - t.y_m * c)
    return x, y, n
