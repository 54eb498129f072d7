"""Object path controller (Sec. II, eqs. 1-3) over a general path, and a curvature-aware law.

A :class:`Path` is a chain of line and circular-arc segments, G1-continuous
when built with :meth:`Path.chain`, or an arbitrary polyline
(:meth:`Path.polyline`). Projection finds the closest point; beyond the
first and last segment the path is extended along its end tangents so the
cross-track error stays defined before the start and after the end.

Sign convention: e_CT > 0 when the object is to the LEFT of the path
(CCW side of the path direction), so eq. (2) steers right, toward it.
Curvature kappa > 0 on a left (CCW) turn: +1/R on such an arc, -1/R on a
right turn, 0 on a line.

Two laws (``PathParams.law``):

* ``"paper"``: eqs. (1)-(3) exactly as the paper states them.
* ``"curvature"``: eq. (1) adds the torque a sliding box needs to turn at the
  path's rate (3a), on the curvature of the path just ahead (2c); the force
  demand ramps down over the last metre (3b); eq. (2) may take its path
  heading from a look-ahead point (2a, off by default). The architecture
  (``control.architecture``) adds the heading rate the path asks for at the
  commanded push speed (2b) to the formation's turn rate and, as the rigid
  motion of a turning box, to y_c (2b) and the robots' headings (2d), and
  measures the torque about the box's centre (14a). On a straight line the
  curvature terms vanish; (3b) and (14a) still differ from the paper's law.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from control.geometry import Array, wrap_angle


@dataclass(frozen=True, slots=True)
class Projection:
    """Closest point on a path: arc length, point, tangent heading, signed offset."""

    s_m: float
    x_m: float
    y_m: float
    heading_rad: float
    e_ct_m: float


@dataclass(frozen=True, slots=True)
class Line:
    """Straight segment from (x0, y0) to (x1, y1)."""

    x0: float
    y0: float
    x1: float
    y1: float

    @property
    def length_m(self) -> float:
        return math.hypot(self.x1 - self.x0, self.y1 - self.y0)

    @property
    def heading_rad(self) -> float:
        return math.atan2(self.y1 - self.y0, self.x1 - self.x0)

    def end_heading_rad(self) -> float:
        return self.heading_rad

    @property
    def curvature_1pm(self) -> float:
        return 0.0

    def heading_at(self, s_m: float) -> float:
        return self.heading_rad

    def point_at(self, s_m: float) -> tuple[float, float]:
        f = s_m / self.length_m
        return self.x0 + f * (self.x1 - self.x0), self.y0 + f * (self.y1 - self.y0)

    def project(self, x: float, y: float, lo: bool, hi: bool) -> Projection:
        """Projection; ``lo``/``hi`` allow extension before the start/after the end."""
        length = self.length_m
        ux, uy = (self.x1 - self.x0) / length, (self.y1 - self.y0) / length
        t = (x - self.x0) * ux + (y - self.y0) * uy
        if not lo:
            t = max(t, 0.0)
        if not hi:
            t = min(t, length)
        px, py = self.x0 + t * ux, self.y0 + t * uy
        e = ux * (y - py) - uy * (x - px)  # z of cross(tangent, p - closest)
        return Projection(t, px, py, self.heading_rad, e)


@dataclass(frozen=True, slots=True)
class Arc:
    """Circular arc about (cx, cy), radius r, from angle ``start_rad`` through ``sweep_rad``.

    ``sweep_rad`` > 0 turns left (CCW), < 0 turns right.
    """

    cx: float
    cy: float
    radius_m: float
    start_rad: float
    sweep_rad: float

    @property
    def length_m(self) -> float:
        return abs(self.sweep_rad) * self.radius_m

    def _at(self, a: float) -> tuple[float, float, float]:
        sgn = 1.0 if self.sweep_rad > 0 else -1.0
        return (self.cx + self.radius_m * math.cos(a), self.cy + self.radius_m * math.sin(a),
                wrap_angle(a + sgn * math.pi / 2))

    def end_heading_rad(self) -> float:
        return self._at(self.start_rad + self.sweep_rad)[2]

    @property
    def curvature_1pm(self) -> float:
        """+1/R turning left (CCW), -1/R turning right."""
        return (1.0 if self.sweep_rad > 0 else -1.0) / self.radius_m

    def heading_at(self, s_m: float) -> float:
        sgn = 1.0 if self.sweep_rad > 0 else -1.0
        return self._at(self.start_rad + sgn * s_m / self.radius_m)[2]

    def point_at(self, s_m: float) -> tuple[float, float]:
        sgn = 1.0 if self.sweep_rad > 0 else -1.0
        x, y, _ = self._at(self.start_rad + sgn * s_m / self.radius_m)
        return x, y

    def project(self, x: float, y: float, lo: bool, hi: bool) -> Projection:
        sgn = 1.0 if self.sweep_rad > 0 else -1.0
        sweep = abs(self.sweep_rad)
        if math.hypot(x - self.cx, y - self.cy) < 1e-12:
            delta = 0.0  # the centre: every point is closest; take the start
        else:
            ang = math.atan2(y - self.cy, x - self.cx)
            delta = math.fmod(sgn * (ang - self.start_rad), 2.0 * math.pi)
            if delta < 0.0:
                delta += 2.0 * math.pi
        if delta > sweep:  # outside the arc: nearest end (by angular gap)
            delta = sweep if (delta - sweep) < (2.0 * math.pi - delta) else 0.0
        if delta == 0.0 and lo or delta == sweep and hi:
            # beyond an end: extend along the end tangent like a line
            a = self.start_rad + sgn * delta
            px, py, h = self._at(a)
            ext = Line(px, py, px + math.cos(h), py + math.sin(h))
            p = ext.project(x, y, lo=(delta == 0.0), hi=(delta == sweep))
            if (delta == 0.0 and p.s_m < 0.0) or (delta == sweep and p.s_m > 0.0):
                return Projection(delta * self.radius_m + p.s_m, p.x_m, p.y_m, h, p.e_ct_m)
        px, py, h = self._at(self.start_rad + sgn * delta)
        e = math.cos(h) * (y - py) - math.sin(h) * (x - px)
        return Projection(delta * self.radius_m, px, py, h, e)


Segment = Line | Arc

# Progress window of :meth:`Path.project_near` [m]: behind (estimate noise, a box pushed
# back) and ahead (a few ticks' travel at any push speed, more than a noisy sample's jump)
WINDOW_BACK_M = 1.0
WINDOW_AHEAD_M = 2.0


class Path:
    """A sequence of segments with cumulative arc length."""

    def __init__(self, segments: list[Segment]) -> None:
        if not segments:
            raise ValueError("a path needs at least one segment")
        for seg in segments:
            if seg.length_m <= 0:
                raise ValueError(f"segment {seg} has zero length")
        self.segments = segments
        self.starts_m = np.concatenate([[0.0], np.cumsum([s.length_m for s in segments])[:-1]])
        self.length_m = float(sum(s.length_m for s in segments))

    @classmethod
    def polyline(cls, points: list[tuple[float, float]]) -> Path:
        """Straight segments through ``points`` (at least two)."""
        if len(points) < 2:
            raise ValueError("a polyline needs at least two points")
        return cls([Line(*a, *b) for a, b in zip(points[:-1], points[1:])])

    @classmethod
    def chain(cls, x_m: float, y_m: float, heading_rad: float,
              pieces: list[tuple[str, float, float]]) -> Path:
        """G1 chain from a start pose: ``("line", length, 0)`` or ``("arc", radius, turn)``."""
        segs: list[Segment] = []
        x, y, h = x_m, y_m, heading_rad
        for kind, a, b in pieces:
            if kind == "line":
                line = Line(x, y, x + a * math.cos(h), y + a * math.sin(h))
                x, y = line.x1, line.y1
                seg: Segment = line
            elif kind == "arc":
                sgn = 1.0 if b > 0 else -1.0
                cx, cy = x - sgn * a * math.sin(h), y + sgn * a * math.cos(h)
                start = math.atan2(y - cy, x - cx)
                seg = Arc(cx, cy, a, start, b)
                x, y, h = seg._at(start + b)
            else:
                raise ValueError(f"unknown segment kind {kind!r}; expected 'line' or 'arc'")
            h = seg.end_heading_rad()
            segs.append(seg)
        return cls(segs)

    def point_at(self, s_m: float) -> tuple[float, float]:
        """The path point at arc length ``s_m``, clamped to [0, length].

        >>> Path.chain(0, 0, 0, [("line", 2.0, 0.0), ("arc", 1.0, math.pi / 2)]).point_at(10.0)
        (3.0, 1.0)
        """
        s = min(max(s_m, 0.0), self.length_m)
        for seg, start in zip(self.segments, self.starts_m):
            if s <= start + seg.length_m:
                return seg.point_at(s - float(start))
        return self.segments[-1].point_at(self.segments[-1].length_m)

    def _segment_at(self, s_m: float) -> tuple[Segment, float]:
        """The segment holding arc length ``s_m`` (clamped to [0, length]) and ``s_m`` on it."""
        s = min(max(s_m, 0.0), self.length_m)
        for seg, start in zip(self.segments, self.starts_m):
            if s <= start + seg.length_m:
                return seg, s - float(start)
        last = self.segments[-1]
        return last, last.length_m

    def heading_at(self, s_m: float) -> float:
        """Tangent heading [rad] at arc length ``s_m``, clamped to [0, length].

        >>> p = Path.chain(0, 0, 0, [("line", 2.0, 0.0), ("arc", 4.0, math.pi / 2)])
        >>> round(p.heading_at(1.0), 6), round(p.heading_at(2.0 + math.pi), 6), round(p.heading_at(99.0), 6)
        (0.0, 0.785398, 1.570796)
        """
        seg, s = self._segment_at(s_m)
        return seg.heading_at(s)

    def curvature_at(self, s_m: float) -> float:
        """Curvature [1/m] at arc length ``s_m``: 0 on lines, +-1/R on arcs (> 0 turning
        left); 0 before the start and beyond the end, where the path runs on along its
        end tangents.

        >>> p = Path.chain(0, 0, 0, [("line", 2.0, 0.0), ("arc", 4.0, -1.0), ("line", 1.0, 0.0)])
        >>> p.curvature_at(1.0), p.curvature_at(3.0), p.curvature_at(6.5), p.curvature_at(-1.0)
        (0.0, -0.25, 0.0, 0.0)
        """
        if s_m < 0.0 or s_m > self.length_m:
            return 0.0
        return self._segment_at(s_m)[0].curvature_1pm

    def project(self, x_m: float, y_m: float) -> Projection:
        """Closest point (first segment wins ties).

        >>> p = Path.polyline([(0.0, 0.0), (10.0, 0.0)]).project(3.0, 1.0)
        >>> (p.s_m, p.e_ct_m, p.heading_rad)
        (3.0, 1.0, 0.0)
        """
        best: Projection | None = None
        best_d = math.inf
        last = len(self.segments) - 1
        for i, seg in enumerate(self.segments):
            p = seg.project(x_m, y_m, lo=(i == 0), hi=(i == last))
            d = math.hypot(x_m - p.x_m, y_m - p.y_m)
            if d < best_d - 1e-12:
                best_d = d
                best = Projection(float(self.starts_m[i]) + p.s_m, p.x_m, p.y_m,
                                  p.heading_rad, p.e_ct_m)
        assert best is not None
        return best

    def project_near(self, x_m: float, y_m: float, s_prev_m: float | None,
                     back_m: float = WINDOW_BACK_M, ahead_m: float = WINDOW_AHEAD_M) -> Projection:
        """Closest point with arc length in the window [s_prev - back, s_prev + ahead]:
        progress carried from the last sample, so a path that comes back near itself (a
        closed loop) cannot pull it back to an earlier pass. ``s_prev_m`` None (the first
        sample) is the global :meth:`project`, and so is any sample whose global closest
        point lies in the window: on a path that never comes within the window of itself
        the two are the same numbers. Otherwise the closest point of the window's part of
        the path: the nearest of the distance's local minima and the window's ends.

        >>> loop = Path.chain(0, -1, 0, [("arc", 1.0, 2 * math.pi)])   # unit circle, s = 0 at (0, -1)
        >>> round(loop.project(0.1, -1.1).s_m, 6)   # just past the closing point: s = 0 again
        0.09066
        >>> round(loop.project_near(0.1, -1.1, 6.2).s_m, 6)   # on the end tangent, 2 pi + 0.1
        6.383185
        """
        glob = self.project(x_m, y_m)
        if s_prev_m is None:
            return glob
        lo_s, hi_s = s_prev_m - back_m, s_prev_m + ahead_m
        if lo_s <= glob.s_m <= hi_s:
            return glob
        best: Projection | None = None
        best_d = math.inf
        last = len(self.segments) - 1
        for i, seg in enumerate(self.segments):
            a = float(self.starts_m[i])
            lo_i = lo_s - a if i == 0 else max(lo_s - a, 0.0)  # the window's part, on seg
            hi_i = hi_s - a if i == last else min(hi_s - a, seg.length_m)
            if lo_i > hi_i:
                continue
            # the distance's minimum over [lo_i, hi_i] is at a local minimum or an end
            for s in [*(f for f in _feet(seg, x_m, y_m, i == 0, i == last) if lo_i < f < hi_i),
                      lo_i, hi_i]:
                p = _point_projection(seg, s, x_m, y_m)
                d = math.hypot(x_m - p.x_m, y_m - p.y_m)
                if d < best_d - 1e-12:
                    best_d = d
                    best = Projection(a + s, p.x_m, p.y_m, p.heading_rad, p.e_ct_m)
        assert best is not None
        return best


def _feet(seg: Segment, x_m: float, y_m: float, lo: bool, hi: bool) -> list[float]:
    """Arc lengths on ``seg`` of the local minima of the distance from (x, y): the foot on
    a line; on an arc the radial foot, once more a turn either way (an arc of a full
    turn meets itself), and with ``lo``/``hi`` the feet on the tangents it extends along."""
    if isinstance(seg, Line):
        return [seg.project(x_m, y_m, lo=True, hi=True).s_m]
    n = 2.0 * math.pi * seg.radius_m
    s0 = seg.project(x_m, y_m, lo=False, hi=False).s_m  # radial foot, or the nearer end
    feet = [s0, s0 - n, s0 + n, 0.0, seg.length_m]  # the ends: the foot off the arc
    for on, s_end in ((lo, 0.0), (hi, seg.length_m)):
        if on:
            h = seg.heading_at(s_end)
            ex, ey = seg.point_at(s_end)
            feet.append(s_end + (x_m - ex) * math.cos(h) + (y_m - ey) * math.sin(h))
    return feet


def _point_projection(seg: Segment, s_m: float, x_m: float, y_m: float) -> Projection:
    """(x, y) referred to the point at ``s_m`` on ``seg`` (before 0 or beyond its length:
    on the end tangent): e_CT is the offset across the tangent there."""
    length = seg.length_m
    if s_m < 0.0 or s_m > length:
        s_end = 0.0 if s_m < 0.0 else length
        h = seg.heading_at(s_end)
        ex, ey = seg.point_at(s_end)
        px, py = ex + (s_m - s_end) * math.cos(h), ey + (s_m - s_end) * math.sin(h)
    else:
        px, py = seg.point_at(s_m)
        h = seg.heading_at(s_m)
    e = math.cos(h) * (y_m - py) - math.sin(h) * (x_m - px)
    return Projection(s_m, px, py, h, e)


@dataclass(frozen=True, slots=True)
class PathParams:
    """Object controller gains: k_CT [rad/m], k_H [N m/rad], F_obj [N].

    ``law``: ``"paper"`` is eqs. (1)-(3) as published; ``"curvature"`` adds
    (2a) the look-ahead ``lookahead_m`` [m] (off by default: with the
    feed-forwards right its lead is a steady offset kappa L_a / k_CT to the
    inside of a turn), (2b) the path's heading rate, (2c) the feed-forwards'
    curvature averaged over the next ``preview_m`` [m], (3a) the turning torque
    of a box sliding on its floor friction ``friction_n`` [N] (mu_k m g) with
    mean lever arm ``lever_arm_m`` [m], and (3b) the force ramp over the last
    ``slow_m`` [m] down to ``end_force_frac`` of F_obj. The extra fields are
    unused by ``"paper"``.

    Two terms for a floating object, off by default (0: the ground's numbers are
    unchanged), either law: (1a) yaw-rate damping ``k_omega`` [N m s/rad] about the
    path's own heading rate, and (2e) integral cross-track action ``ki_ct``
    [rad/(m s)], its share of theta_D bounded by ``ct_int_max_rad`` [rad] and
    integrated only within ``ct_int_band_m`` [m] of the path; (2f) sideslip compensation
    ``k_beta`` [-], the fraction of the object's measured sideslip (at most
    ``beta_max_rad``, faded in up to ``beta_speed_mps``) taken off theta_D, so that eq.
    (2) steers the object's course instead of its heading; (2g) the crab angle the object's
    sway drag needs on an arc, fed forward (``crab_mass_kg`` [kg] > 0: the mass the turn
    accelerates, ``crab_y_v`` [N s/m] and ``crab_y_vv`` [N s^2/m^2] its sway drag), (2f)
    then acting on the measured sideslip's departure from it.
    """

    # ranges (metadata, read by the scenario loader): a negative gain steers away from the path
    k_ct: float = field(default=1.0, metadata={"ge": 0.0})
    k_h: float = field(default=40.0, metadata={"ge": 0.0})
    f_obj_n: float = field(default=60.0, metadata={"ge": 0.0})
    t_max_nm: float = field(default=math.inf, metadata={"gt": 0.0})  # |T_obj| clamp
    end_tolerance_m: float = field(default=0.05, metadata={"ge": 0.0})
    law: Literal["paper", "curvature"] = "curvature"
    lookahead_m: float = field(default=0.0, metadata={"ge": 0.0})
    friction_n: float = field(default=78.5, metadata={"ge": 0.0})  # 0.4 * 20 kg * g
    lever_arm_m: float = field(default=0.447, metadata={"ge": 0.0})  # a 0.6 x 1.6 m footprint
    slow_m: float = field(default=1.0, metadata={"ge": 0.0})
    end_force_frac: float = field(default=0.6, metadata={"ge": 0.0, "le": 1.0})
    preview_m: float = field(default=1.0, metadata={"ge": 0.0})
    k_omega: float = field(default=0.0, metadata={"ge": 0.0})
    ki_ct: float = field(default=0.0, metadata={"ge": 0.0})
    ct_int_max_rad: float = field(default=0.3, metadata={"ge": 0.0, "le": math.pi / 2})
    ct_int_band_m: float = field(default=0.5, metadata={"ge": 0.0})
    k_beta: float = field(default=0.0, metadata={"ge": 0.0, "le": 1.0})
    beta_max_rad: float = field(default=0.6, metadata={"ge": 0.0, "le": math.pi / 2})
    beta_speed_mps: float = field(default=0.05, metadata={"gt": 0.0})
    crab_mass_kg: float = field(default=0.0, metadata={"ge": 0.0})
    crab_y_v: float = field(default=0.0, metadata={"ge": 0.0})
    crab_y_vv: float = field(default=0.0, metadata={"ge": 0.0})


@dataclass(frozen=True, slots=True)
class PathOutput:
    e_ct_m: float
    theta_p_rad: float
    theta_d_rad: float
    progress_m: float
    done: bool
    tau: Array  # (F_x, F_y, T_z) of eq. (3), object frame
    curvature_1pm: float = 0.0  # "curvature" law: (2c)'s, which (2b), (2d), (3a) use; else kappa(s)


def desired_heading(theta_p_rad: float, e_ct_m: float, k_ct: float) -> float:
    """Eq. (2): theta_D = theta_P - max(min(k_CT e_CT, pi/2), -pi/2).

    >>> round(desired_heading(0.0, 0.5, 1.0), 6)
    -0.5
    >>> round(desired_heading(0.0, -10.0, 1.0), 6)   # saturated: straight at the path
    1.570796
    """
    return wrap_angle(theta_p_rad - max(min(k_ct * e_ct_m, math.pi / 2), -math.pi / 2))


def heading_torque(theta_d_rad: float, theta_o_rad: float, k_h: float) -> float:
    """Eq. (1): T_obj = k_H (theta_D - theta_O), the difference wrapped to (-pi, pi].

    >>> round(heading_torque(0.1, -0.1, 50.0), 6)
    10.0
    >>> round(heading_torque(3.1, -3.1, 1.0), 6)   # across +-pi: the short way
    -0.083185
    """
    return k_h * wrap_angle(theta_d_rad - theta_o_rad)


def desired_heading_pi(theta_p_rad: float, e_ct_m: float, integral_m_s: float, k_ct: float,
                       ki_ct: float) -> float:
    """Eq. (2e): theta_D = theta_P - sat(k_CT e_CT + k_I int e_CT dt), sat to +-pi/2: eq. (2)
    with integral action. A floating object drifts with the water, so a cross current
    u_c asks for a crab angle atan(u_c / U) at push speed U; eq. (2) holds it only as a
    steady offset atan(u_c / U) / k_CT (0.4 m at 3 cm/s, 0.15 m/s, k_CT 0.5), the integral
    holds it at e_CT = 0 (the integral line-of-sight idea of Borhaug, Pavlov & Pettersen,
    "Integral LOS control for path following of underactuated marine surface vessels in
    the presence of constant ocean currents", CDC 2008). The caller owns the integral
    (:func:`ct_integral_step`).

    >>> round(desired_heading_pi(0.0, 0.0, -10.0, 0.5, 0.02), 6)   # on the path, crabbing 0.2 rad
    0.2
    >>> round(desired_heading_pi(0.0, 0.5, 0.0, 1.0, 0.02), 6) == round(desired_heading(0.0, 0.5, 1.0), 6)
    True
    """
    u = k_ct * e_ct_m + ki_ct * integral_m_s
    return wrap_angle(theta_p_rad - max(min(u, math.pi / 2), -math.pi / 2))


def ct_integral_step(integral_m_s: float, e_ct_m: float, dt_s: float, p: PathParams) -> float:
    """The integral of eq. (2e) one tick on: I + e_CT dt, integrated only while
    |e_CT| <= ``ct_int_band_m`` (an approach from far off would wind it up) and clamped
    so |k_I I| <= ``ct_int_max_rad`` (anti-windup: the crab angle a current can ask).

    >>> p = PathParams(ki_ct=0.02, ct_int_max_rad=0.3, ct_int_band_m=0.5)
    >>> ct_integral_step(1.0, 0.2, 0.1, p), ct_integral_step(1.0, 0.8, 0.1, p)   # outside the band: held
    (1.02, 1.0)
    >>> ct_integral_step(14.99, 0.4, 0.1, p)   # clamped at 0.3 rad / 0.02
    15.0
    """
    if p.ki_ct <= 0.0:
        return 0.0
    if abs(e_ct_m) <= p.ct_int_band_m:
        integral_m_s += e_ct_m * dt_s
    lim = p.ct_int_max_rad / p.ki_ct
    return max(min(integral_m_s, lim), -lim)


def yaw_damping_torque(omega_o_radps: float, kappa_1pm: float, v_s_mps: float,
                       k_omega: float) -> float:
    """Eq. (1a): T_omega = -k_omega (omega_O - kappa v_s) [N m], damping of the object's yaw
    rate omega_O about the rate kappa v_s the path asks at its speed along the path v_s
    (so it does not resist the turn itself). A box on a floor has its friction for
    damping; a barge (~150 kg m^2 with added inertia, ~2 N m s/rad of linear yaw drag)
    under eq. (1)'s spring k_H alone rings at sqrt(k_H / I) with a damping ratio of a few
    per cent: k_omega = 2 zeta sqrt(k_H I) gives it zeta.

    >>> yaw_damping_torque(0.05, 0.0, 0.15, 30.0)
    -1.5
    >>> abs(yaw_damping_torque(0.01875, 0.125, 0.15, 30.0))   # turning with an R = 8 m arc
    0.0
    """
    return -k_omega * (omega_o_radps - kappa_1pm * v_s_mps)


def sideslip_compensation(vx_mps: float, vy_mps: float, heading_rad: float,
                          p: PathParams) -> float:
    """Eq. (2f): the heading offset k_beta sat(beta) min(1, U / U_beta) [rad] to take off
    theta_D, beta = atan2(v, u) the object's sideslip (its velocity's angle in its own
    frame, measured), U its speed. A floating object has no keel: pushed along its x it
    moves along its course chi = psi + beta, and e_CT responds to chi, not psi; drift
    (current, wind on the pushers) and the sway drag that carries the centripetal force
    on an arc hold beta at tenths of a radian. Holding psi_D = theta_D - beta makes eq. (2)
    a course law: Fossen's LOS guidance with crab-angle compensation (Fossen, Handbook of
    Marine Craft Hydrodynamics and Motion Control, 2011, Sec. 10.3.2: psi_d = chi_d -
    beta). Faded out at low speed, where the velocity's direction is noise.

    >>> p = PathParams(k_beta=1.0, beta_max_rad=0.6, beta_speed_mps=0.05)
    >>> round(sideslip_compensation(0.15, -0.075, 0.0, p), 4)   # drifting right at 27 deg
    -0.4636
    >>> round(sideslip_compensation(0.02, -0.01, 0.0, p), 4)    # 0.022 m/s: 45 % of it
    -0.2073
    >>> sideslip_compensation(0.1, 0.2, 0.0, p)                 # bounded
    0.6
    """
    u_spd = math.hypot(vx_mps, vy_mps)
    if p.k_beta <= 0.0 or u_spd == 0.0:
        return 0.0
    beta = wrap_angle(math.atan2(vy_mps, vx_mps) - heading_rad)
    beta = max(min(beta, p.beta_max_rad), -p.beta_max_rad)
    return p.k_beta * beta * min(1.0, u_spd / p.beta_speed_mps)


def crab_angle_ff(kappa_1pm: float, u_mps: float, p: PathParams) -> float:
    """Eq. (2g): the sideslip beta_ff [rad] a keel-less object needs to follow an arc of
    curvature kappa at speed U: the centripetal force m U^2 kappa comes only from sway
    drag, Y_v |v| + Y_vv v^2 = m U^2 kappa, so v = (-Y_v + sqrt(Y_v^2 + 4 Y_vv m U^2
    |kappa|)) / (2 Y_vv) toward the outside of the turn and beta_ff = -sign(kappa)
    atan(v / U) (the steady-turn sway balance of Fossen 2011, Sec. 7.1, with no rudder or
    keel lift), bounded by ``beta_max_rad``. Off (0) unless ``crab_mass_kg`` > 0.

    >>> p = PathParams(crab_mass_kg=242.0, crab_y_v=4.8, crab_y_vv=96.0)
    >>> round(crab_angle_ff(1 / 8, 0.15, p), 3)   # the barge on R = 8 m at 0.15 m/s: 23 deg
    -0.397
    >>> round(crab_angle_ff(-1 / 8, 0.05, p), 3), crab_angle_ff(0.0, 0.15, p)  # slower: less
    (0.247, 0.0)
    """
    if p.crab_mass_kg <= 0.0 or kappa_1pm == 0.0 or u_mps <= 0.0:
        return 0.0
    f = p.crab_mass_kg * u_mps * u_mps * abs(kappa_1pm)
    if p.crab_y_vv > 0.0:
        v = (-p.crab_y_v + math.sqrt(p.crab_y_v ** 2 + 4.0 * p.crab_y_vv * f)) / (2.0 * p.crab_y_vv)
    elif p.crab_y_v > 0.0:
        v = f / p.crab_y_v
    else:
        return 0.0
    return -math.copysign(min(math.atan2(v, u_mps), p.beta_max_rad), kappa_1pm)


def lookahead_heading(path: Path, s_m: float, lookahead_m: float) -> float:
    """Eq. (2a): theta_P^a = theta_P(s + L_a), the path's tangent a look-ahead L_a
    ahead of the projection; it replaces theta_P in eq. (2) under the
    ``"curvature"`` law. On a line it is theta_P; inside an arc it leads theta_P
    by kappa L_a (the turn the path makes over L_a); before an arc it turns the
    reference in L_a early; beyond the end it is the end tangent.

    >>> p = Path.chain(0, 0, 0, [("line", 2.0, 0.0), ("arc", 4.0, math.pi / 2), ("line", 3.0, 0.0)])
    >>> round(lookahead_heading(p, 3.0, 0.8), 6), round(lookahead_heading(p, 0.5, 0.8), 6)
    (0.45, 0.0)
    >>> round(lookahead_heading(p, 1.6, 0.8), 6)   # 0.4 m into the arc: 0.4 / 4 rad
    0.1
    """
    return path.heading_at(s_m + lookahead_m)


def preview_curvature(path: Path, s_m: float, preview_m: float) -> float:
    """Eq. (2c): kappa_f = wrap(theta_P(s + L_p) - theta_P(s)) / L_p [1/m], the mean
    curvature over the next L_p of path (kappa(s) itself for L_p = 0): the curvature
    the feed-forward terms (2b) and (3a) use. Equal to kappa inside an arc longer
    than L_p, it ramps in linearly over the L_p before a curvature change instead of
    stepping at it, and it is 0 beyond the end (the path runs on along its tangent).

    >>> p = Path.chain(0, 0, 0, [("line", 2.0, 0.0), ("arc", 4.0, math.pi / 2), ("line", 3.0, 0.0)])
    >>> preview_curvature(p, 0.5, 1.0), round(preview_curvature(p, 1.5, 1.0), 6), round(preview_curvature(p, 3.0, 1.0), 6)
    (0.0, 0.125, 0.25)
    >>> preview_curvature(p, 1.5, 0.0), round(preview_curvature(p, 2.0 + math.pi * 2 - 0.25, 1.0), 6)
    (0.0, 0.0625)
    """
    if preview_m <= 0.0:
        return path.curvature_at(s_m)
    return wrap_angle(path.heading_at(s_m + preview_m) - path.heading_at(s_m)) / preview_m


def path_heading_rate(kappa_1pm: float, v_mps: float) -> float:
    """Eq. (2b): omega_P = kappa v [rad/s], the heading rate the path asks of a box
    moving along it at v (the commanded push speed); fed forward to the
    formation's turn rate (theta_c) so the force loop need not hold an error
    to turn it.

    >>> path_heading_rate(0.25, 0.12)   # R = 4 m at 0.12 m/s
    0.03
    """
    return kappa_1pm * v_mps


def turning_torque(kappa_1pm: float, friction_n: float, lever_arm_m: float) -> float:
    """Eq. (3a): T_kappa = a c^2 kappa / sqrt(1 + c^2 kappa^2) [N m], the floor-friction
    torque a sliding box must be given to turn at the path's rate.

    Derivation: on an ellipsoidal limit surface (Goyal, Ruina & Papadopoulos
    1991; the plant's model) the friction wrench of a box sliding at speed v
    and turning at omega is F = a^2 v / s, T = b^2 omega / s with
    s = sqrt(a^2 v^2 + b^2 omega^2), a = mu_k m g and b = a c (c: the mean
    lever arm of the pressure over the footprint). Following the path means
    omega = kappa v (2b), so v cancels: T = b^2 kappa / sqrt(a^2 + b^2 kappa^2),
    the expression above, independent of speed. The inertia terms are left
    out: I d(omega)/dt = I v^2 d(kappa)/ds is zero on lines and arcs (constant
    kappa; an impulse at a joint, which (2a)'s look-ahead spreads out) and the
    centripetal force m v^2 kappa is ~0.1 N at 0.15 m/s on R = 4 m.

    >>> round(turning_torque(0.25, 78.5, 0.447), 3)   # R = 4 m, the paper's box
    3.897
    >>> turning_torque(0.0, 78.5, 0.447), round(turning_torque(-1 / 3, 78.5, 0.447), 3)
    (0.0, -5.171)
    """
    c2k = lever_arm_m * lever_arm_m * kappa_1pm
    return friction_n * c2k / math.sqrt(1.0 + c2k * kappa_1pm)


def end_slowdown(s_m: float, s_stop_m: float, slow_m: float) -> float:
    """Eq. (3b), the ramp: r = clip((s_stop - s) / L_slow, 0, 1), 1 until the last
    L_slow before the stop point s_stop = length - end tolerance, 0 at it.

    >>> end_slowdown(5.0, 11.7, 1.0), end_slowdown(11.2, 11.7, 1.0), end_slowdown(11.7, 11.7, 1.0)
    (1.0, 0.5, 0.0)
    """
    if slow_m <= 0.0:
        return 1.0 if s_m < s_stop_m else 0.0
    return min(max((s_stop_m - s_m) / slow_m, 0.0), 1.0)


def end_force(f_obj_n: float, ramp: float, end_force_frac: float) -> float:
    """Eq. (3b), the force: F = F_obj (rho + (1 - rho) r), r from :func:`end_slowdown`.

    The demand falls from F_obj to rho F_obj at the stop point, where the law
    stops pushing (tau = 0). The floor rho is there because of Coulomb
    friction: a box pushed with much less than its kinetic friction stops
    where it is, short of the end (and the stall watchdog then fires); with
    the paper's hybrid gains rho = 0.6 still slides it at about a third of
    the cruise speed.

    >>> end_force(98.0, 1.0, 0.6), round(end_force(98.0, 0.5, 0.6), 6), round(end_force(98.0, 0.0, 0.6), 6)
    (98.0, 78.4, 58.8)
    """
    return f_obj_n * (end_force_frac + (1.0 - end_force_frac) * ramp)


def actuation_vector(f_obj_n: float, t_obj_nm: float) -> Array:
    """Eq. (3): tau = (F_x, F_y, T_z) = (F_obj, 0, T_obj).

    >>> actuation_vector(60.0, -2.5).tolist()
    [60.0, 0.0, -2.5]
    """
    return np.array([f_obj_n, 0.0, t_obj_nm])


def path_control(path: Path, box_x_m: float, box_y_m: float, box_heading_rad: float,
                 p: PathParams, s_prev_m: float | None = None,
                 box_vel_world: tuple[float, float, float] = (0.0, 0.0, 0.0),
                 ct_integral_m_s: float = 0.0) -> PathOutput:
    """One tick of the object controller.

    ``s_prev_m``: the last tick's progress (``PathOutput.progress_m``), which windows
    the projection (:meth:`Path.project_near`); None: the global closest point.
    ``box_vel_world`` (vx, vy, omega) and ``ct_integral_m_s`` are used only by (1a), (2e)
    (2f) and (2g) (``k_omega``, ``ki_ct``, ``k_beta``, ``crab_mass_kg`` > 0).

    End of path: once progress reaches ``length - end_tolerance`` the output
    is ``done`` and tau = 0 (stop pushing; the caller holds the robots).
    ``law = "paper"``: eqs. (2), (1), (3). ``law = "curvature"``: eq. (2) on
    (2a)'s heading, T_obj = (1) + (3a) at (2c)'s curvature, F_obj from (3b).

    >>> out = path_control(Path.polyline([(0, 0), (10, 0)]), 2.0, 1.0, 0.0, PathParams(k_ct=1.0, k_h=10.0, f_obj_n=50.0, law="paper"))
    >>> round(out.theta_d_rad, 6), out.tau.round(6).tolist()
    (-1.0, [50.0, 0.0, -10.0])
    >>> arc = Path.chain(0, 0, 0, [("arc", 4.0, math.pi)])
    >>> x, y = arc.point_at(2.0)   # on the arc at s = 2 m, on its tangent (heading 0.5 rad)
    >>> out = path_control(arc, x, y, 0.5, PathParams(k_h=10.0, f_obj_n=50.0, lookahead_m=0.8))
    >>> round(out.theta_d_rad, 6), out.tau.round(3).tolist()   # leads by 0.8 / 4 rad: 2 + 3.897 N m
    (0.7, [50.0, 0.0, 5.897])
    """
    proj = path.project_near(box_x_m, box_y_m, s_prev_m)
    s_stop = path.length_m - p.end_tolerance_m
    done = proj.s_m >= s_stop
    curved = p.law == "curvature"
    kappa = preview_curvature(path, proj.s_m, p.preview_m) if curved else path.curvature_at(proj.s_m)
    theta_ref = lookahead_heading(path, proj.s_m, p.lookahead_m) if curved else proj.heading_rad
    if p.ki_ct > 0.0:
        theta_d = desired_heading_pi(theta_ref, proj.e_ct_m, ct_integral_m_s, p.k_ct, p.ki_ct)
    else:
        theta_d = desired_heading(theta_ref, proj.e_ct_m, p.k_ct)
    if p.k_beta > 0.0 or p.crab_mass_kg > 0.0:
        beta_ff = crab_angle_ff(kappa, math.hypot(box_vel_world[0], box_vel_world[1]), p)
        beta_fb = sideslip_compensation(box_vel_world[0], box_vel_world[1],
                                        box_heading_rad + beta_ff, p)
        theta_d = wrap_angle(theta_d - beta_ff - beta_fb)
    if done:
        tau = np.zeros(3)
    else:
        t_obj = heading_torque(theta_d, box_heading_rad, p.k_h)
        if p.k_omega > 0.0:
            v_s = (box_vel_world[0] * math.cos(proj.heading_rad)
                   + box_vel_world[1] * math.sin(proj.heading_rad))
            t_obj += yaw_damping_torque(box_vel_world[2], kappa, v_s, p.k_omega)
        f_obj = p.f_obj_n
        if curved:
            t_obj += turning_torque(kappa, p.friction_n, p.lever_arm_m)
            f_obj = end_force(p.f_obj_n, end_slowdown(proj.s_m, s_stop, p.slow_m),
                              p.end_force_frac)
        tau = actuation_vector(f_obj, max(min(t_obj, p.t_max_nm), -p.t_max_nm))
    return PathOutput(proj.e_ct_m, proj.heading_rad, theta_d, proj.s_m, done, tau, kappa)
