"""Boat-level control: one vessel's 3-DOF model, what its thrusters can give, and the
model-based velocity law that turns a desired body velocity into a wrench request.

The model (Fossen, *Handbook of Marine Craft Hydrodynamics and Motion Control*, Wiley
2011, eqs. (6.1)-(6.2) in surge u, sway v, yaw rate r at the hull origin CO)::

    M nu_dot + C(nu) nu + D(nu) nu = tau,   M = M_RB + M_A,  C = C_RB + C_A

with D(nu) the CyberShip II form of Skjetne, Smogeli & Fossen (MIC 25(1), 2004: linear
plus |u|u, u^3, |v|v, |r|v, |v|r, |r|r terms). :class:`VesselModel` holds the
coefficients under the names of ``testbed.scenario.HullConfig`` (Fossen's signs:
damping and added-mass derivatives <= 0) and is built from any object that has them
(:meth:`VesselModel.from_fields`), so the plant's hull and the controller's model are
the same numbers from the scenario's ``[marine.boat]`` table, stepped by the same
equations (``plant_sim.vessel`` uses this class). It also satisfies
``control.dynamic.BodyModel`` (``mass_matrix``, ``coriolis``, ``damping``).

Frames: right-handed plane, z up (x forward, y to port, yaw counter-clockwise); Fossen's
NED frame differs by a half turn about x, which flips v, r, Y and N together and leaves
every equation and published derivative unchanged.

Thrusters (:class:`Thrusters`): fixed ones, tau = B f (Fossen 2011, Ch. 12, control
allocation). The boat's computer allocates f = pinv(B) tau and each thruster holds its
own range; :meth:`Thrusters.saturate` is what a robot agent passes on: the request
scaled down, direction kept, until that allocation fits every thruster's range.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from control.geometry import Array

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class VesselModel:
    """A hull's 3-DOF maneuvering coefficients (SI; body frame at CO, CG ``xg_m`` ahead).

    Only ``mass_kg`` and ``iz_kgm2`` (about CO's z axis) are required: every derivative
    left out is 0 (a bare rigid body). The numbers of a real boat come from its scenario
    (``VesselModel.from_fields(sc.marine.boat)``, CyberShip II by default).
    """

    mass_kg: float
    iz_kgm2: float
    xg_m: float = 0.0
    x_udot: float = 0.0
    y_vdot: float = 0.0
    y_rdot: float = 0.0
    n_vdot: float = 0.0
    n_rdot: float = 0.0
    x_u: float = 0.0
    x_uu: float = 0.0  # X_|u|u
    x_uuu: float = 0.0
    y_v: float = 0.0
    y_vv: float = 0.0  # Y_|v|v
    y_rv: float = 0.0  # Y_|r|v
    y_r: float = 0.0
    y_vr: float = 0.0  # Y_|v|r
    y_rr: float = 0.0  # Y_|r|r
    n_v: float = 0.0
    n_vv: float = 0.0  # N_|v|v
    n_rv: float = 0.0  # N_|r|v
    n_r: float = 0.0
    n_vr: float = 0.0  # N_|v|r
    n_rr: float = 0.0  # N_|r|r

    @classmethod
    def from_fields(cls, obj: Any) -> VesselModel:
        """The model from any object with these field names (a ``HullConfig``)."""
        return cls(**{f.name: float(getattr(obj, f.name)) for f in dataclasses.fields(cls)})

    # -- matrices (for reading, and for tests against the fast path) ----------------
    def rigid_body_mass(self) -> Array:
        """M_RB = [[m, 0, 0], [0, m, m xg], [0, m xg, Iz]] at CO (Fossen 2011, Ch. 6).

        >>> VesselModel(23.8, 1.76, 0.046).rigid_body_mass().round(4).tolist()
        [[23.8, 0.0, 0.0], [0.0, 23.8, 1.0948], [0.0, 1.0948, 1.76]]
        """
        m, xg = self.mass_kg, self.xg_m
        return np.array([[m, 0.0, 0.0], [0.0, m, m * xg], [0.0, m * xg, self.iz_kgm2]])

    def added_mass(self) -> Array:
        """M_A = -[[X_udot, 0, 0], [0, Y_vdot, Y_rdot], [0, N_vdot, N_rdot]].

        >>> VesselModel(1.0, 1.0, x_udot=-2.0, y_vdot=-10.0, n_rdot=-1.0).added_mass().diagonal().tolist()
        [2.0, 10.0, 1.0]
        """
        return -np.array([[self.x_udot, 0.0, 0.0], [0.0, self.y_vdot, self.y_rdot],
                          [0.0, self.n_vdot, self.n_rdot]]) + 0.0

    def mass_matrix(self) -> Array:
        """M = M_RB + M_A (constant, symmetric positive definite for a physical hull).

        >>> VesselModel(23.8, 1.76, x_udot=-2.0, n_rdot=-1.0).mass_matrix().diagonal().round(4).tolist()
        [25.8, 23.8, 2.76]
        """
        return self.rigid_body_mass() + self.added_mass()

    def coriolis_rb_matrix(self, nu: Sequence[float]) -> Array:
        """C_RB(nu) = [[0, 0, -m (xg r + v)], [0, 0, m u], [m (xg r + v), -m u, 0]].

        >>> float(VesselModel(23.8, 1.76).coriolis_rb_matrix((1.0, 0.0, 0.0))[1, 2])
        23.8
        """
        u, v, r = nu
        m = self.mass_kg
        a = m * (self.xg_m * r + v)
        return np.array([[0.0, 0.0, -a], [0.0, 0.0, m * u], [a, -m * u, 0.0]])

    def coriolis_a_matrix(self, nu: Sequence[float]) -> Array:
        """C_A(nu) = [[0, 0, Y_vdot v + Y_rdot r], [0, 0, -X_udot u],
        [-(Y_vdot v + Y_rdot r), X_udot u, 0]] (symmetric M_A: Y_rdot = N_vdot).

        >>> float(VesselModel(1.0, 1.0, x_udot=-2.0).coriolis_a_matrix((1.0, 0.0, 0.0))[1, 2])
        2.0
        """
        u, v, r = nu
        a = self.y_vdot * v + 0.5 * (self.y_rdot + self.n_vdot) * r
        b = self.x_udot * u
        return np.array([[0.0, 0.0, a], [0.0, 0.0, -b], [-a, b, 0.0]])

    def damping_matrix(self, nu: Sequence[float]) -> Array:
        """D(nu) = D_lin + D_nl(nu) (Skjetne et al. 2004)::

            d11 = -X_u - X_|u|u |u| - X_uuu u^2
            d22 = -Y_v - Y_|v|v |v| - Y_|r|v |r|      d23 = -Y_r - Y_|v|r |v| - Y_|r|r |r|
            d32 = -N_v - N_|v|v |v| - N_|r|v |r|      d33 = -N_r - N_|v|r |v| - N_|r|r |r|

        >>> m = VesselModel(23.8, 1.76, x_u=-0.72253, x_uu=-1.32742, x_uuu=-5.86643)
        >>> round(float(m.damping_matrix((0.5, 0.0, 0.0))[0, 0]), 4)  # 0.7225 + 0.6637 + 1.4666
        2.8528
        """
        u, v, r = nu
        au, av, ar = abs(u), abs(v), abs(r)
        return np.array([
            [-self.x_u - self.x_uu * au - self.x_uuu * u * u, 0.0, 0.0],
            [0.0, -self.y_v - self.y_vv * av - self.y_rv * ar,
             -self.y_r - self.y_vr * av - self.y_rr * ar],
            [0.0, -self.n_v - self.n_vv * av - self.n_rv * ar,
             -self.n_r - self.n_vr * av - self.n_rr * ar]])

    # -- vectors (control.dynamic.BodyModel) ------------------------------------------
    def coriolis(self, nu: Array) -> Array:
        """C(nu) nu [N, N, N m]."""
        u, v, r = (float(x) for x in nu)
        return np.array(self._coriolis(u, v, r))

    def damping(self, nu: Array) -> Array:
        """D(nu) nu [N, N, N m]."""
        u, v, r = (float(x) for x in nu)
        return np.array(self._damping(u, v, r))

    # -- the scalar fast path (the plant steps with it; tests hold it to the matrices) --
    def hydro(self, u: float, v: float, r: float) -> Vec3:
        """C(nu) nu + D(nu) nu, written out from the matrices above [N, N, N m].

        >>> VesselModel(10.0, 1.0, x_u=-2.0).hydro(0.5, 0.0, 0.1)  # (-m v r, m u r, 0) + (2 u, 0, 0)
        (1.0, 0.5, 0.0)
        """
        cx, cy, cn = self._coriolis(u, v, r)
        dx, dy, dn = self._damping(u, v, r)
        return cx + dx, cy + dy, cn + dn

    def _coriolis(self, u: float, v: float, r: float) -> Vec3:
        m = self.mass_kg
        crb = m * (self.xg_m * r + v)
        ca = self.y_vdot * v + 0.5 * (self.y_rdot + self.n_vdot) * r
        cb = self.x_udot * u
        return (-crb + ca) * r, (m * u - cb) * r, (crb - ca) * u + (-m * u + cb) * v

    def _damping(self, u: float, v: float, r: float) -> Vec3:
        au, av, ar = abs(u), abs(v), abs(r)
        d11 = -self.x_u - self.x_uu * au - self.x_uuu * u * u
        d22 = -self.y_v - self.y_vv * av - self.y_rv * ar
        d23 = -self.y_r - self.y_vr * av - self.y_rr * ar
        d32 = -self.n_v - self.n_vv * av - self.n_rv * ar
        d33 = -self.n_r - self.n_vr * av - self.n_rr * ar
        return d11 * u, d22 * v + d23 * r, d32 * v + d33 * r


# -- the velocity law ------------------------------------------------------------------

@dataclass(frozen=True, slots=True)
class VelocityGains:
    """Bandwidths of the body-velocity loop [1/s] (surge, sway, yaw rate): with an exact
    model each velocity error decays as e^(-k t); 0 leaves an axis to the feed-forward."""

    # ranges (metadata, read by the scenario loader)
    k_surge: float = field(default=1.0, metadata={"ge": 0.0})
    k_sway: float = field(default=1.0, metadata={"ge": 0.0})
    k_yaw: float = field(default=1.0, metadata={"ge": 0.0})


def velocity_to_wrench(nu: Sequence[float], nu_d: Sequence[float], nu_dot_d: Sequence[float],
                       model: VesselModel, gains: VelocityGains) -> Vec3:
    """The boat-level model-based velocity law, body frame at CO::

        tau = M (nu_dot_d + K (nu_d - nu)) + C(nu) nu + D(nu) nu,  K = diag(k_surge, k_sway, k_yaw)

    Fossen's inverse dynamics as feed-forward plus a proportional term on the body
    velocity error, scaled by M so that K is a bandwidth: on the model's own dynamics
    (M nu_dot = tau - C(nu) nu - D(nu) nu) the error obeys e_dot = -K e exactly, the
    sway-yaw instability of a hull like CyberShip II included. At nu = nu_d it is the
    pure feed-forward M nu_dot_d + C(nu_d) nu_d + D(nu_d) nu_d. Saturation is the
    thrusters' (:meth:`Thrusters.saturate`), not the law's.

    ``nu``, ``nu_d``: (u [m/s], v [m/s], r [rad/s]); ``nu_dot_d`` their rates; returns
    (X [N], Y [N], N [N m]).

    >>> m = VesselModel(10.0, 2.0, x_udot=-2.0, x_u=-3.0)
    >>> velocity_to_wrench((0.2, 0.0, 0.0), (0.2, 0.0, 0.0), (0.0, 0.0, 0.0), m, VelocityGains())
    (0.6000000000000001, 0.0, 0.0)
    >>> [round(x, 6) for x in velocity_to_wrench((0.0, 0.0, 0.0), (0.2, 0.0, 0.0), (0.0, 0.0, 0.0),
    ...                                          m, VelocityGains(k_surge=0.5))]  # 12 kg * 0.5/s * 0.2 m/s
    [1.2, 0.0, 0.0]
    """
    u, v, r = (float(x) for x in nu)
    k = (gains.k_surge, gains.k_sway, gains.k_yaw)
    a = [float(nu_dot_d[i]) + k[i] * (float(nu_d[i]) - float(nu[i])) for i in range(3)]
    mx = model.mass_matrix()
    hx, hy, hn = model.hydro(u, v, r)
    return (float(mx[0] @ a) + hx, float(mx[1] @ a) + hy, float(mx[2] @ a) + hn)


def body_velocity_reference(v_world: Sequence[float], a_world: Sequence[float],
                            heading_rad: float, r_radps: float) -> tuple[Vec3, Vec3]:
    """A world velocity reference (vx, vy, omega) and its rate -> (nu_d, nu_dot_d) in the body
    frame of a boat at ``heading_rad`` turning at ``r_radps`` (its measured yaw rate)::

        nu_d = R(psi)^T v,  nu_dot_d = R(psi)^T a + r (v_d, -u_d, 0) + (0, 0, omega_dot)

    (d/dt R^T = -S(r) R^T: the body frame turns under a fixed world vector.)

    >>> nu, nud = body_velocity_reference((0.0, 0.2, 0.0), (0.0, 0.0, 0.0), math.pi / 2, 0.1)
    >>> [round(x, 6) + 0.0 for x in nu], [round(x, 6) + 0.0 for x in nud]
    ([0.2, 0.0, 0.0], [0.0, -0.02, 0.0])
    """
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    vx, vy, w = (float(x) for x in v_world)
    ax, ay, wd = (float(x) for x in a_world)
    u, v = c * vx + s * vy, -s * vx + c * vy
    return (u, v, w), (c * ax + s * ay + r_radps * v, -s * ax + c * ay - r_radps * u, wd)


# -- thrusters --------------------------------------------------------------------------

class Thruster(Protocol):
    """A fixed thruster (``testbed.scenario.ThrusterConfig``): position at CO [m], the
    direction of positive thrust [rad, from the body x axis], its range [N]."""

    @property
    def x_m(self) -> float: ...

    @property
    def y_m(self) -> float: ...

    @property
    def angle_rad(self) -> float: ...

    @property
    def max_n(self) -> float: ...

    @property
    def min_n(self) -> float: ...


def allocation_matrix(thrusters: Sequence[Thruster]) -> Array:
    """B with tau = B f: column i = (cos a_i, sin a_i, x_i sin a_i - y_i cos a_i) (Fossen 2011,
    Ch. 12, control allocation: a fixed thruster's force and its moment about CO).

    >>> from types import SimpleNamespace as T
    >>> allocation_matrix([T(x_m=-0.5, y_m=0.1, angle_rad=0.0)]).round(3).tolist()
    [[1.0], [0.0], [-0.1]]
    """
    cols = [(math.cos(t.angle_rad), math.sin(t.angle_rad),
             t.x_m * math.sin(t.angle_rad) - t.y_m * math.cos(t.angle_rad)) for t in thrusters]
    return np.array(cols, dtype=float).T.reshape(3, len(cols))


class Thrusters:
    """One boat's thrusters: B, its pseudo-inverse and the ranges, built once.

    CyberShip II's layout (two stern propellers, 1 N ahead, 0.5 N astern; a 0.5 N bow
    tunnel thruster):

    >>> from types import SimpleNamespace as T
    >>> ts = Thrusters([T(x_m=-0.55, y_m=0.07, angle_rad=0.0, max_n=1.0, min_n=-0.5),
    ...                 T(x_m=-0.55, y_m=-0.07, angle_rad=0.0, max_n=1.0, min_n=-0.5),
    ...                 T(x_m=0.45, y_m=0.0, angle_rad=math.pi / 2, max_n=0.5, min_n=-0.5)])
    >>> [round(x, 6) + 0.0 for x in ts.allocate((1.0, 0.0, 0.0))]
    [0.5, 0.5, 0.0]
    >>> tau, s = ts.saturate((4.0, 0.0, 0.0)); [round(x, 6) + 0.0 for x in tau], round(s, 6)
    ([2.0, 0.0, 0.0], 0.5)
    >>> round(ts.surge_reach_n(), 6)
    2.0
    """

    def __init__(self, thrusters: Sequence[Thruster]) -> None:
        if not thrusters:
            raise ValueError("thrusters: expected at least one")
        self.b = allocation_matrix(thrusters)
        self.b_pinv = np.linalg.pinv(self.b)
        self.lo = [float(t.min_n) for t in thrusters]
        self.hi = [float(t.max_n) for t in thrusters]

    def allocate(self, tau: Sequence[float]) -> list[float]:
        """f = pinv(B) tau, each clipped to its range (no redistribution): a stand-in for the
        boat computer's allocation (a proper one is constrained: Fossen 2011, Ch. 12)."""
        f = self.b_pinv @ np.asarray(tau, dtype=float)
        return [min(h, max(lo, float(x))) for lo, h, x in zip(self.lo, self.hi, f)]

    def surge_reach_n(self) -> float:
        """The surge [N] this allocation gives at saturation with no sway or yaw asked
        (:meth:`saturate` of a pure surge request: f = s pinv(B) e_x at the largest s
        keeping every f_i in range; 2 N for the layout above, both stern propellers full
        ahead)."""
        p = self.b_pinv[:, 0]
        s = math.inf
        for lo, h, x in zip(self.lo, self.hi, p):
            x = float(x)
            if x > 1e-12:
                s = min(s, h / x)
            elif x < -1e-12:
                s = min(s, lo / x)
        return 0.0 if not math.isfinite(s) else max(0.0, s * float((self.b @ p)[0]))

    def saturate(self, tau: Sequence[float]) -> tuple[Vec3, float]:
        """(B s f, s) with f = pinv(B) tau and s in [0, 1] the largest scale at which every
        s f_i lies in [min_n, max_n]: the wrench the thrusters give for this request, its
        direction kept (the part outside B's range, if any, dropped). s < 1: it was cut."""
        f = self.b_pinv @ np.asarray(tau, dtype=float)
        s = 1.0
        for lo, h, x in zip(self.lo, self.hi, f):
            x = float(x)
            if x > h:
                s = min(s, h / x)
            elif x < lo:
                s = min(s, lo / x)  # 0 for a one-way thruster asked to pull
        out = self.b @ (s * f)
        return (float(out[0]) + 0.0, float(out[1]) + 0.0, float(out[2]) + 0.0), s
