"""Contact points and the cluster set point by optimisation (issue 13, item 2).

The paper's future work asks for "an optimization function to determine
robot position set points to ensure stability and efficient torque
generation for a different numbers of robots and for more complex objects".
This module is that function for a convex object pushed by N robots with
hinged plates.

**Inputs.** The object: a convex polygon in {O} (counter-clockwise
vertices; face k runs from vertex k to vertex k+1; a rectangle is
:meth:`ConvexObject.rectangle`) and the faces robots may push on. What the
path asks for (:class:`PushDemand`): a net force F along the push direction
e and a torque T_req that must be available both ways while that force is
applied; :func:`demand_for_path` derives them from a mass and friction
estimate (F = mu_k m g, the box's kinetic floor friction; T_req = eq. (3a)'s
limit-surface turning torque at the path's sharpest curvature, plus a
margin for heading corrections; on an ellipsoidal limit surface the speed
cancels). Each robot's traction limit F_i (the most its wheels can push,
mu_traction m_robot g). The plate width w and the robots' width set the
geometry.

**Decision.** For each robot i, a face f_i and a position s_i along it.
The plate can only push, along the face's inward normal n_f: robot i applies
f_i n_i at p_i = v_f + s_i t_f (t_f: the face's unit tangent), a torque
f_i r_i about the object's centroid g with lever r_i = (p_i - g) x n_f =
r_f + s_i (affine in s_i, because t_f x n_f = 1).

**Problem (P).** With two force allocations, f+ for turning CCW and f- for
CW, sharing the same contacts::

    maximise   t
    over       s_i, f+_i, f-_i, t
    subject to sum_i f+_i n_i = F e,   sum_i f-_i n_i = F e      the force the path needs, no side force
               sum_i f+_i r_i(s_i) >= t,  -sum_i f-_i r_i(s_i) >= t   torque authority both ways
               0 <= f+-_i <= F_i                                  push only, within traction
               m <= s_i <= L_f - m,  m >= w/2                    no plate near a corner
               s_j - s_i >= robot width + clearance               neighbours on a face do not touch

t* = max min(T_ccw, T_cw) is the torque the formation can add either way
while still pushing with F: the object controller's eq. (1)/(3a) torque
stays within it. (P) is bilinear (f_i r_i(s_i)); for fixed contacts it is
two linear programmes, which give the exact authority of any candidate.

**Solution.** (1) Enumerate the assignments of robots to faces (how many on
each allowed face; robots fill the slots in the order given, along each
face in the direction of its tangent); drop assignments that do not fit
the faces or cannot produce F e at all. (2) Bound each assignment from
above by the linear relaxation w_i = f_i s_i, m f_i <= w_i <= (L - m) f_i,
with the two allocations' contacts decoupled (an LP, HiGHS), and visit the
assignments best bound first, stopping when no bound can reach the best
found (branch and bound). (3) In each, solve (P) with SLSQP (analytic
gradients, forces scaled by traction) from a few deterministic starts
(robots spread over the face, bunched at its middle, golden-ratio spaced),
forces initialised from the exact LPs; re-evaluate the result with the
exact LPs. (4) Among solutions within a fraction ``tie_tol`` (1e-3) of
the best t*, prefer the steadiest straight push: minimise the peak
traction fraction max_i f0_i / F_i of the zero-torque allocation
(sum f0_i n_i = F e, sum f0_i r_i = 0), a second SLSQP with
t >= (1 - tie_tol) t* kept; this places a middle robot at the face's
centre, where pushing straight loads every robot equally. (5) The plan's robot poses are the contact
points backed off by the plate standoff along -n_f, headings along n_f;
the cluster set point is :class:`control.cluster_n.NRobotCluster` ``forward``
of those poses (pair = the plan's first and last robot).

**Failure and re-planning.** A force beyond the robots' total traction
raises :class:`InfeasiblePushError` before any search, and so does a force
no assignment of robots to the allowed faces can produce (wrong directions,
or no room for the robots); a torque demand above the best authority raises
it with the best plan attached (``best_plan``), so a caller may accept less. When a robot is lost
(or added), :func:`replan` solves (P) again for the surviving set.

**Blocked stretches.** A lost robot's base stops where it died, often on a
face. ``blocked=((face, s_lo, s_hi), ...)`` marks stretches of faces that
something else occupies (:func:`blocked_by` turns robot poses into them).
No plate centre may lie within e = max(plate width, robot width) / 2 +
clearance of a blocked stretch: the plate does not overlap it, and a robot's
body keeps the same clearance from what stands there as from a neighbour
(for a robot square on a face, whose stretch is its width, this is the
spacing rule). Face f's feasible set becomes a union of closed free
intervals, [m, L_f - m] minus the open intervals (s_lo - e, s_hi + e).
It is handled exactly, as the faces are: step (1) enumerates assignments of
robots to free intervals (how many in each interval of each allowed face,
in face then interval order), and each robot's bounds in (P), the relaxation
and the starts are its interval's. Two intervals of one face are at least
2 e > spacing apart, so only robots in the same interval need the spacing
constraint. With no stretch (or none on an allowed face) every face is one
interval and the search is exactly the unblocked one. A face left with no
room is named in the error when nothing else works.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
from scipy.optimize import linprog, minimize

from control.cluster_n import NRobotCluster
from control.geometry import Array
from control.path import turning_torque

_GOLDEN = 0.6180339887498949


class InfeasiblePushError(ValueError):
    """No contact set meets the demand; ``best_plan`` is the best one found, if any."""

    def __init__(self, message: str, best_plan: SetpointPlan | None = None) -> None:
        super().__init__(message)
        self.best_plan = best_plan


@dataclass(frozen=True, slots=True)
class Face:
    """Face k of a convex polygon in {O}: start vertex, unit tangent, inward normal, length."""

    start_m: tuple[float, float]
    tangent: tuple[float, float]
    normal: tuple[float, float]
    length_m: float

    def point(self, s_m: float) -> tuple[float, float]:
        return (self.start_m[0] + s_m * self.tangent[0], self.start_m[1] + s_m * self.tangent[1])


@dataclass(frozen=True, slots=True)
class ConvexObject:
    """A convex polygon in {O}: CCW vertices [m]; ``pushable`` = faces robots may push on
    (None: every face whose inward normal does not oppose the push, n . e >= 0)."""

    vertices_m: tuple[tuple[float, float], ...]
    pushable: tuple[int, ...] | None = None

    def __post_init__(self) -> None:
        v = self.vertices_m
        if len(v) < 3 or not all(len(p) == 2 and all(math.isfinite(x) for x in p) for p in v):
            raise ValueError(f"vertices_m: expected >= 3 finite (x, y) pairs, got {v!r}")
        n = len(v)
        for k in range(n):
            (x0, y0), (x1, y1), (x2, y2) = v[k], v[(k + 1) % n], v[(k + 2) % n]
            if (x1 - x0) * (y2 - y1) - (y1 - y0) * (x2 - x1) <= 0.0:
                raise ValueError("vertices_m: expected a strictly convex polygon listed "
                                 f"counter-clockwise; the turn at vertex {(k + 1) % n} is not a "
                                 "left turn")
        if self.pushable is not None and (
                len(set(self.pushable)) != len(self.pushable)
                or not all(0 <= f < n for f in self.pushable) or not self.pushable):
            raise ValueError(f"pushable: expected distinct face indices in 0..{n - 1}, "
                             f"got {self.pushable!r}")

    @classmethod
    def rectangle(cls, length_m: float, width_m: float,
                  pushable: tuple[int, ...] | None = None) -> ConvexObject:
        """A length x width box centred on {O}, length along x. Faces: 0 = -y side,
        1 = front (+x), 2 = +y side, 3 = rear (x = -length/2, pushed toward +x).

        >>> ConvexObject.rectangle(0.6, 1.6).face(3)
        Face(start_m=(-0.3, 0.8), tangent=(0.0, -1.0), normal=(1.0, 0.0), length_m=1.6)
        """
        a, b = 0.5 * length_m, 0.5 * width_m
        return cls(((-a, -b), (a, -b), (a, b), (-a, b)), pushable)

    @property
    def n_faces(self) -> int:
        return len(self.vertices_m)

    def face(self, k: int) -> Face:
        (x0, y0), (x1, y1) = self.vertices_m[k], self.vertices_m[(k + 1) % self.n_faces]
        length = math.hypot(x1 - x0, y1 - y0)
        tx, ty = (x1 - x0) / length, (y1 - y0) / length
        return Face((x0, y0), (tx, ty), (-ty + 0.0, tx), length)  # n = t turned +90 deg: inward

    def centroid_m(self) -> tuple[float, float]:
        """Area centroid g (the torque reference; the centre of a uniform floor pressure).

        >>> ConvexObject(((0, 0), (2, 0), (0, 2))).centroid_m()
        (0.6666666666666666, 0.6666666666666666)
        """
        v = self.vertices_m
        a = cx = cy = 0.0
        for k in range(len(v)):
            (x0, y0), (x1, y1) = v[k], v[(k + 1) % len(v)]
            w = x0 * y1 - x1 * y0
            a += w
            cx += (x0 + x1) * w
            cy += (y0 + y1) * w
        return cx / (3.0 * a), cy / (3.0 * a)

    def area_m2(self) -> float:
        v = self.vertices_m
        return 0.5 * sum(v[k][0] * v[(k + 1) % len(v)][1] - v[(k + 1) % len(v)][0] * v[k][1]
                         for k in range(len(v)))

    def mean_lever_arm_m(self) -> float:
        """c = (1/A) integral |rho| dA about g: the limit surface's b = mu m g c (eq. 3a).

        Exact, per edge: the triangle (g, edge) in polar form about g, at distance h from
        the edge's line and along-edge coordinate a of its ends relative to the foot,
        integral R^3/3 dpsi = [a h sqrt(h^2 + a^2) + h^3 asinh(a / h)] / 6 between the ends.

        >>> round(ConvexObject.rectangle(0.6, 1.6).mean_lever_arm_m(), 4)   # the paper's box
        0.4472
        """
        gx, gy = self.centroid_m()
        total = 0.0
        for k in range(self.n_faces):
            f = self.face(k)
            ex, ey = f.start_m[0] - gx, f.start_m[1] - gy
            h = -(ex * f.normal[0] + ey * f.normal[1])  # g lies inside: (g - v) . n > 0
            a1 = ex * f.tangent[0] + ey * f.tangent[1]
            for a, sign in ((a1 + f.length_m, 1.0), (a1, -1.0)):
                total += sign * (a * h * math.sqrt(h * h + a * a) + h ** 3 * math.asinh(a / h)) / 6
        return total / self.area_m2()


@dataclass(frozen=True, slots=True)
class PushDemand:
    """What the path asks for: net ``force_n`` [N] along ``direction_rad`` (in {O}) and
    ``torque_nm`` [N m] available both ways while applying it."""

    force_n: float
    torque_nm: float = 0.0
    direction_rad: float = 0.0

    def __post_init__(self) -> None:
        for name in ("force_n", "torque_nm"):
            val = getattr(self, name)
            if not (math.isfinite(val) and val >= 0.0):
                raise ValueError(f"{name}: expected a finite value >= 0, got {val!r}")


def demand_for_path(obj: ConvexObject, mass_kg: float, mu_kinetic: float, kappa_max_1pm: float,
                    force_n: float | None = None, torque_margin_nm: float = 0.0,
                    gravity_mps2: float = 9.81, direction_rad: float = 0.0) -> PushDemand:
    """F = mu_k m g (or the path's ``force_n``), T_req = |T_kappa| + margin with eq. (3a)
    T_kappa = a c^2 kappa / sqrt(1 + c^2 kappa^2), a = mu_k m g, c = the footprint's mean
    lever arm; the speed cancels on an ellipsoidal limit surface (see (3a)).

    >>> d = demand_for_path(ConvexObject.rectangle(0.6, 1.6), 20.0, 0.4, 0.25, torque_margin_nm=5.0)
    >>> round(d.force_n, 2), round(d.torque_nm, 3)
    (78.48, 8.9)
    """
    friction = mu_kinetic * mass_kg * gravity_mps2
    t_kappa = abs(turning_torque(abs(kappa_max_1pm), friction, obj.mean_lever_arm_m()))
    return PushDemand(friction if force_n is None else force_n, t_kappa + torque_margin_nm,
                      direction_rad)


@dataclass(frozen=True, slots=True)
class SetpointParams:
    """Geometry and solver settings. ``standoff_m``: face to robot centre at contact (half
    the robot's length + plate gap + plate depth); ``corner_margin_m`` (None: half the plate
    width, the least allowed); ``starts``: SLSQP starts per face assignment; ``tie_tol``:
    the fraction of the best authority t* within which the straight-push load decides."""

    plate_width_m: float = field(default=0.45, metadata={"gt": 0.0})
    robot_width_m: float = field(default=0.497, metadata={"gt": 0.0})
    clearance_m: float = field(default=0.05, metadata={"ge": 0.0})
    standoff_m: float = field(default=0.304, metadata={"ge": 0.0})
    corner_margin_m: float | None = None
    starts: int = field(default=3, metadata={"ge": 1})
    tie_tol: float = field(default=1e-3, metadata={"gt": 0.0})

    def __post_init__(self) -> None:
        for f in fields(self):
            val, lim = getattr(self, f.name), f.metadata
            if ("gt" in lim and not val > lim["gt"]) or ("ge" in lim and not val >= lim["ge"]):
                bound = f"> {lim['gt']}" if "gt" in lim else f">= {lim['ge']}"
                raise ValueError(f"{f.name}: expected a value {bound}, got {val!r}")
        if self.corner_margin_m is not None and not self.corner_margin_m >= 0.5 * self.plate_width_m:
            raise ValueError(f"corner_margin_m: expected >= half the plate width "
                             f"({0.5 * self.plate_width_m} m), got {self.corner_margin_m!r}")

    @property
    def margin_m(self) -> float:
        return 0.5 * self.plate_width_m if self.corner_margin_m is None else self.corner_margin_m

    @property
    def spacing_m(self) -> float:
        return max(self.robot_width_m, self.plate_width_m) + self.clearance_m

    @property
    def blocked_margin_m(self) -> float:
        """e: the least distance from a plate centre to a blocked stretch [m]."""
        return 0.5 * max(self.robot_width_m, self.plate_width_m) + self.clearance_m


@dataclass(frozen=True, slots=True)
class Contact:
    """Robot ``robot`` pushes face ``face`` at ``s_m`` along it: ``point_m`` in {O}, along
    the inward normal at ``normal_rad``."""

    robot: int
    face: int
    s_m: float
    point_m: tuple[float, float]
    normal_rad: float


@dataclass(frozen=True, slots=True)
class SetpointPlan:
    """The optimiser's answer. Forces [N] per contact, in contact order: ``forces_ccw_n`` and
    ``forces_cw_n`` reach the authorities, ``forces_straight_n`` is the zero-torque push
    (peak traction fraction ``peak_load_frac``). ``robot_poses`` = r_d in {O} (3 per robot),
    ``c_d`` = the set point of ``NRobotCluster(len(robots))`` over the robots in the order
    of ``robots`` (None for one robot)."""

    robots: tuple[int, ...]
    contacts: tuple[Contact, ...]
    torque_ccw_nm: float
    torque_cw_nm: float
    forces_ccw_n: tuple[float, ...]
    forces_cw_n: tuple[float, ...]
    forces_straight_n: tuple[float, ...]
    peak_load_frac: float
    robot_poses: Array
    c_d: Array | None

    @property
    def torque_authority_nm(self) -> float:
        return min(self.torque_ccw_nm, self.torque_cw_nm)


# ---- the exact LPs for fixed contacts -------------------------------------------------


@dataclass(frozen=True, slots=True)
class _Slots:
    """Per-contact data of one face assignment: lever r_i(s) = r0 + s."""

    faces: tuple[int, ...]
    r0: Array
    lo: Array
    hi: Array
    fmax: Array
    a_eq: Array  # force rows (push direction, and lateral where any face has a component)
    b_eq: Array
    pairs: tuple[tuple[int, int], ...]  # neighbours in an interval, s_j - s_i >= spacing
    spacing_m: float


# A free interval of a face: (face, lo_m, hi_m), where plate centres may go.
_Segment = tuple[int, float, float]


def _whole_faces(obj: ConvexObject, faces: Sequence[int], params: SetpointParams) -> list[_Segment]:
    return [(f, params.margin_m, obj.face(f).length_m - params.margin_m) for f in faces]


def _slots(obj: ConvexObject, demand: PushDemand, segments: Sequence[_Segment],
           traction: Sequence[float], params: SetpointParams) -> _Slots:
    """One assignment: robot i in free interval ``segments[i]`` (sorted, as enumerated)."""
    gx, gy = obj.centroid_m()
    ex, ey = math.cos(demand.direction_rad), math.sin(demand.direction_rad)
    r0, lo, hi, rows = [], [], [], []
    faces = [f for f, _, _ in segments]
    for f, s_lo, s_hi in segments:
        fc = obj.face(f)
        r0.append((fc.start_m[0] - gx) * fc.normal[1] - (fc.start_m[1] - gy) * fc.normal[0])
        lo.append(s_lo)
        hi.append(s_hi)
        rows.append((fc.normal[0] * ex + fc.normal[1] * ey, -fc.normal[0] * ey + fc.normal[1] * ex))
    a = np.array(rows).T
    b = np.array([demand.force_n, 0.0])
    # drop an identically zero row (no face pushes sideways): SLSQP needs independent rows
    keep = [j for j in range(2) if np.any(np.abs(a[j]) > 1e-12) or b[j] != 0.0]
    pairs = tuple((i, i + 1) for i in range(len(faces) - 1) if segments[i] == segments[i + 1])
    return _Slots(tuple(faces), np.array(r0), np.array(lo), np.array(hi),
                  np.asarray(traction, dtype=float), a[keep], b[keep],
                  pairs, params.spacing_m)


def _lp(c: Array, sl: _Slots) -> tuple[float, Array] | None:
    res = linprog(c, A_eq=sl.a_eq, b_eq=sl.b_eq, bounds=list(zip(np.zeros_like(sl.fmax), sl.fmax)),
                  method="highs")
    if res.status != 0:
        return None
    return float(res.fun), np.asarray(res.x, dtype=float)


def _authority(sl: _Slots, s: Array) -> tuple[float, Array, float, Array] | None:
    """Exact (T_ccw, f+, T_cw, f-) at contacts s: max and min of sum f_i r_i(s_i) over the
    force polytope (two LPs); None when the force cannot be produced at all."""
    r = sl.r0 + s
    ccw, cw = _lp(-r, sl), _lp(r, sl)
    if ccw is None or cw is None:
        return None
    return -ccw[0], ccw[1], -cw[0], cw[1]


def _straight(sl: _Slots, s: Array) -> tuple[float, Array] | None:
    """min u s.t. sum f n = F e, sum f r = 0, 0 <= f_i <= u F_i (<= F_i): peak load fraction."""
    n = len(sl.fmax)
    r = sl.r0 + s
    a_eq = np.vstack([np.hstack([sl.a_eq, np.zeros((len(sl.b_eq), 1))]), np.append(r, 0.0)])
    b_eq = np.append(sl.b_eq, 0.0)
    a_ub = np.hstack([np.eye(n), -sl.fmax[:, None]])
    res = linprog(np.append(np.zeros(n), 1.0), A_ub=a_ub, b_ub=np.zeros(n), A_eq=a_eq, b_eq=b_eq,
                  bounds=[(0.0, float(fm)) for fm in sl.fmax] + [(0.0, 1.0)], method="highs")
    if res.status != 0:
        return None
    return float(res.x[-1]), np.asarray(res.x[:n], dtype=float)


def _upper_bound(sl: _Slots) -> float | None:
    """The LP relaxation of (P) with w_i = f_i s_i (each allocation its own contacts)."""
    n = len(sl.fmax)
    ne = len(sl.b_eq)
    nv = 4 * n + 1  # fp, wp, fm, wm, t
    fp, wp, fm, wm, t = (slice(0, n), slice(n, 2 * n), slice(2 * n, 3 * n), slice(3 * n, 4 * n),
                         4 * n)
    a_eq = np.zeros((2 * ne, nv))
    a_eq[:ne, fp] = sl.a_eq
    a_eq[ne:, fm] = sl.a_eq
    rows = []
    row = np.zeros(nv)
    row[t], row[fp], row[wp] = 1.0, -sl.r0, -1.0  # t <= sum r0 fp + wp
    rows.append(row)
    row = np.zeros(nv)
    row[t], row[fm], row[wm] = 1.0, sl.r0, 1.0  # t <= -(sum r0 fm + wm)
    rows.append(row)
    for i in range(n):
        for f, w in ((fp, wp), (fm, wm)):
            lo_row, hi_row = np.zeros(nv), np.zeros(nv)
            lo_row[f.start + i], lo_row[w.start + i] = sl.lo[i], -1.0  # lo f <= w
            hi_row[f.start + i], hi_row[w.start + i] = -sl.hi[i], 1.0  # w <= hi f
            rows += [lo_row, hi_row]
    fb = [(0.0, float(x)) for x in sl.fmax]
    wb = [(None, None)] * n
    res = linprog(np.eye(nv)[t] * -1.0, A_ub=np.array(rows), b_ub=np.zeros(len(rows)),
                  A_eq=a_eq, b_eq=np.concatenate([sl.b_eq, sl.b_eq]),
                  bounds=fb + wb + fb + wb + [(None, None)], method="highs")
    return None if res.status != 0 else -float(res.fun)


# ---- the bilinear programme (P) -------------------------------------------------------


def _nlp(sl: _Slots, s0: Array, start: tuple[float, Array, float, Array], t0_nm: float,
         t_min_nm: float | None) -> Array:
    """SLSQP on (P) from s0 (``start``: its exact LPs) (stage 1: max t; with ``t_min_nm``:
    stage 2, min the straight push's peak load keeping t >= t_min). Variables, forces as
    traction fractions: x = [s, phi+, phi-, tau(, phi0, u)], tau = t / t0. Returns s."""
    n = len(sl.fmax)
    stage2 = t_min_nm is not None
    phi_p, phi_m = start[1] / sl.fmax, start[3] / sl.fmax
    x0 = [s0, phi_p, phi_m, [min(start[0], start[2]) / t0_nm]]
    if stage2:
        st = _straight(sl, s0)
        x0 += [np.full(n, 1.0) if st is None else st[1] / sl.fmax, [1.0 if st is None else st[0]]]
    x0v = np.concatenate([np.asarray(v, dtype=float) for v in x0])
    nv = len(x0v)
    S, P, M, T = slice(0, n), slice(n, 2 * n), slice(2 * n, 3 * n), 3 * n
    Z, U = slice(3 * n + 1, 4 * n + 1), 4 * n + 1
    ne = len(sl.b_eq)
    fsc = float(np.sum(sl.fmax))
    a_force = sl.a_eq * sl.fmax / fsc  # in traction fractions, scaled to O(1)
    b_force = sl.b_eq / fsc

    def eq_fun(x: Array) -> Array:
        out = [a_force @ x[P] - b_force, a_force @ x[M] - b_force]
        if stage2:
            out += [a_force @ x[Z] - b_force,
                    np.array([np.sum(sl.fmax * x[Z] * (sl.r0 + x[S])) / t0_nm])]
        return np.concatenate(out)

    def eq_jac(x: Array) -> Array:
        rows = 2 * ne + (ne + 1 if stage2 else 0)
        j = np.zeros((rows, nv))
        j[:ne, P] = a_force
        j[ne:2 * ne, M] = a_force
        if stage2:
            j[2 * ne:3 * ne, Z] = a_force
            j[3 * ne, S] = sl.fmax * x[Z] / t0_nm
            j[3 * ne, Z] = sl.fmax * (sl.r0 + x[S]) / t0_nm
        return j

    def ineq_fun(x: Array) -> Array:
        r = sl.r0 + x[S]
        out = [np.array([np.sum(sl.fmax * x[P] * r) / t0_nm - x[T],
                         -np.sum(sl.fmax * x[M] * r) / t0_nm - x[T]]),
               np.array([x[j] - x[i] - sl.spacing_m for i, j in sl.pairs])]
        if stage2:
            out.append(x[U] - x[Z])
        return np.concatenate(out)

    def ineq_jac(x: Array) -> Array:
        r = sl.r0 + x[S]
        rows = 2 + len(sl.pairs) + (n if stage2 else 0)
        j = np.zeros((rows, nv))
        j[0, S], j[0, P], j[0, T] = sl.fmax * x[P] / t0_nm, sl.fmax * r / t0_nm, -1.0
        j[1, S], j[1, M], j[1, T] = -sl.fmax * x[M] / t0_nm, -sl.fmax * r / t0_nm, -1.0
        for k, (i, jj) in enumerate(sl.pairs):
            j[2 + k, i], j[2 + k, jj] = -1.0, 1.0
        if stage2:
            base = 2 + len(sl.pairs)
            j[base:base + n, U] = 1.0
            j[base:base + n, Z] = -np.eye(n)
        return j

    tau_lo = None if t_min_nm is None else t_min_nm / t0_nm
    bounds: list[tuple[float | None, float | None]] = (
        list(zip(sl.lo.tolist(), sl.hi.tolist())) + [(0.0, 1.0)] * (2 * n) + [(tau_lo, None)])
    if tau_lo is not None:
        bounds += [(0.0, 1.0)] * n + [(0.0, 1.0)]
        x0v[T] = max(x0v[T], tau_lo)

    def objective(x: Array) -> tuple[float, Array]:
        g = np.zeros(nv)
        if stage2:
            g[U] = 1.0
            return float(x[U]), g
        g[T] = -1.0
        return -float(x[T]), g

    cons: list[dict[str, Any]] = [{"type": "eq", "fun": eq_fun, "jac": eq_jac},
                                  {"type": "ineq", "fun": ineq_fun, "jac": ineq_jac}]
    res = minimize(objective, x0v, jac=True, method="SLSQP", bounds=bounds, constraints=cons,
                   options={"maxiter": 300, "ftol": 1e-10})
    s: Array = np.clip(np.asarray(res.x[S], dtype=float), sl.lo, sl.hi)
    return s


# ---- search over face assignments ----------------------------------------------------


def _start(sl: _Slots, q: int) -> Array | None:
    """Deterministic start q for one assignment (None if the robots do not fit an interval):
    0 = spread over each interval, 1 = bunched at its middle, >= 2 = golden-ratio spaced."""
    s = np.zeros(len(sl.faces))
    pairs = set(sl.pairs)  # a run of neighbours = the robots in one free interval
    i = 0
    while i < len(sl.faces):
        k = 1
        while i + k < len(sl.faces) and (i + k - 1, i + k) in pairs:
            k += 1
        span = sl.hi[i] - sl.lo[i] - (k - 1) * sl.spacing_m
        if span < 0.0:
            return None
        if q == 0:
            x = [j / (k - 1) if k > 1 else 0.5 for j in range(k)]
        elif q == 1:
            x = [0.5] * k
        else:
            x = sorted(math.fmod((j + 1) * _GOLDEN + 0.5 * q * _GOLDEN, 1.0) for j in range(k))
        for j in range(k):
            s[i + j] = sl.lo[i] + span * x[j] + j * sl.spacing_m
        i += k
    return s


@dataclass(frozen=True, slots=True)
class _Solution:
    t_nm: float
    s: Array
    sl: _Slots
    lps: tuple[float, Array, float, Array]  # the exact authority LPs at s


def _evaluate(sl: _Slots, s: Array) -> _Solution | None:
    ev = _authority(sl, s)
    return None if ev is None else _Solution(min(ev[0], ev[2]), s, sl, ev)


def _peak_load(sol: _Solution) -> float:
    """The straight push's peak traction fraction; 2 (worse than any) if there is none."""
    st = _straight(sol.sl, sol.s)
    return 2.0 if st is None else st[0]


def _allowed_faces(obj: ConvexObject, demand: PushDemand) -> tuple[int, ...]:
    if obj.pushable is not None:
        return tuple(sorted(obj.pushable))
    ex, ey = math.cos(demand.direction_rad), math.sin(demand.direction_rad)
    return tuple(k for k in range(obj.n_faces)
                 if obj.face(k).normal[0] * ex + obj.face(k).normal[1] * ey >= -1e-9)


Stretch = tuple[int, float, float]  # (face, s_lo_m, s_hi_m): a blocked part of a face


def _check_blocked(obj: ConvexObject, blocked: Sequence[Stretch]) -> tuple[Stretch, ...]:
    out = []
    for j, b in enumerate(blocked):
        ok = (len(b) == 3 and isinstance(b[0], (int, np.integer)) and not isinstance(b[0], bool)
              and 0 <= b[0] < obj.n_faces and all(math.isfinite(float(v)) for v in b[1:])
              and float(b[1]) <= float(b[2]))
        if not ok:
            raise ValueError(f"blocked[{j}]: expected (face in 0..{obj.n_faces - 1}, s_lo_m, "
                             f"s_hi_m) with finite s_lo_m <= s_hi_m, got {b!r}")
        out.append((int(b[0]), float(b[1]), float(b[2])))
    return tuple(out)


def free_intervals(obj: ConvexObject, face: int, params: SetpointParams,
                   blocked: Sequence[Stretch] = ()) -> list[tuple[float, float]]:
    """Where plate centres may go on ``face`` [m along it]: [m, L - m] minus the open
    intervals (s_lo - e, s_hi + e) of its blocked stretches, e = ``blocked_margin_m`` (less
    1 nm, so rounding never loses the place exactly one spacing off a body); closed
    intervals, in order along the face.

    >>> box = ConvexObject.rectangle(0.6, 3.0)
    >>> [(round(a, 4), round(b, 4)) for a, b in free_intervals(box, 3, SetpointParams(),
    ...                                                        [(3, 1.25, 1.75)])]
    [(0.225, 0.9515), (2.0485, 2.775)]
    """
    e = params.blocked_margin_m - 1e-9  # 1 nm of slack: a neighbour one spacing off stays
    free = [(params.margin_m, obj.face(face).length_m - params.margin_m)]
    for f, s_lo, s_hi in blocked:
        if f != face:
            continue
        cut_lo, cut_hi = s_lo - e, s_hi + e
        nxt = []
        for a, b in free:
            if cut_hi <= a or cut_lo >= b:  # open cut: an end exactly at the edge leaves it
                nxt.append((a, b))
                continue
            if a <= cut_lo:
                nxt.append((a, cut_lo))
            if cut_hi <= b:
                nxt.append((cut_hi, b))
        free = nxt
    return [(a, b) for a, b in free if a <= b]


def _build_plan(obj: ConvexObject, ids: tuple[int, ...], sol: _Solution,
                params: SetpointParams) -> SetpointPlan:
    sl, s, ev = sol.sl, sol.s, sol.lps
    st = _straight(sl, s)
    contacts, poses = [], np.zeros(3 * len(ids))
    for i, (rid, f) in enumerate(zip(ids, sl.faces)):
        fc = obj.face(f)
        px, py = fc.point(float(s[i]))
        heading = math.atan2(fc.normal[1], fc.normal[0])
        contacts.append(Contact(rid, f, float(s[i]), (px, py), heading))
        poses[3 * i:3 * i + 3] = (px - params.standoff_m * fc.normal[0],
                                  py - params.standoff_m * fc.normal[1], heading)
    c_d = NRobotCluster(len(ids)).forward(poses) if len(ids) >= 2 else None
    nan = (math.nan,) * len(ids)
    return SetpointPlan(ids, tuple(contacts), ev[0], ev[2], tuple(ev[1].tolist()),
                        tuple(ev[3].tolist()), nan if st is None else tuple(st[1].tolist()),
                        math.nan if st is None else st[0], poses, c_d)


def plan_setpoints(obj: ConvexObject, demand: PushDemand, traction_n: Sequence[float],
                   params: SetpointParams | None = None,
                   robots: Sequence[int] | None = None,
                   blocked: Sequence[Stretch] = ()) -> SetpointPlan:
    """Solve (P) (module docstring) for the robots ``robots`` (ids into ``traction_n`` [N],
    default all); the plan lists them in that order, which is also the order along a face.
    ``blocked``: (face, s_lo_m, s_hi_m) stretches no plate may come near (the module
    docstring's blocked stretches; :func:`blocked_by`).

    Two robots behind the paper's 1.6 m face, 98 N asked of 2 x 82.4 N of traction: the
    plates go to the corner margins (0.225 m in), 38.4 N m either way, robot 0 at +y:

    >>> box = ConvexObject.rectangle(0.6, 1.6, pushable=(3,))
    >>> p = plan_setpoints(box, PushDemand(98.0, 10.0), [82.4, 82.4])
    >>> [round(c.point_m[1], 3) for c in p.contacts], round(p.torque_authority_nm, 1)
    ([0.575, -0.575], 38.4)
    >>> (p.c_d.round(3) + 0.0).tolist()
    [-0.604, 0.0, 0.0, 0.575, 0.0, 0.0]

    A third robot's body left at the +y corner (:func:`blocked_by`: its width about s =
    0.225 m) keeps robot 0 one spacing off it, 0.028 m short of the centre: 60 N x 0.028 m
    of clockwise authority is all there is:

    >>> q = plan_setpoints(box, PushDemand(60.0), [82.4, 82.4], blocked=[(3, 0.0, 0.4735)])
    >>> [round(c.s_m, 3) for c in q.contacts], round(q.torque_authority_nm, 2)
    ([0.772, 1.319], 1.68)
    """
    params = SetpointParams() if params is None else params
    blocked = _check_blocked(obj, blocked)
    ids = tuple(range(len(traction_n))) if robots is None else tuple(robots)
    if not ids or len(set(ids)) != len(ids) or not all(0 <= i < len(traction_n) for i in ids):
        raise ValueError(f"robots: expected distinct ids in 0..{len(traction_n) - 1}, got {ids!r}")
    fmax = [float(traction_n[i]) for i in ids]
    if not all(math.isfinite(f) and f > 0.0 for f in fmax):
        raise ValueError(f"traction_n: expected finite values > 0, got {fmax!r}")
    total = math.fsum(fmax)
    if demand.force_n > total * (1.0 + 1e-9):
        raise InfeasiblePushError(f"push force {demand.force_n:.1f} N exceeds the total traction "
                                  f"of robots {list(ids)} ({total:.1f} N)")
    allowed = _allowed_faces(obj, demand)
    gx, gy = obj.centroid_m()
    reach = max(math.hypot(x - gx, y - gy) for x, y in obj.vertices_m)
    t0 = max(total, demand.force_n) * reach  # torque scale of the solver

    def tol(best: float) -> float:  # relative to the best authority, floored near t* = 0
        return params.tie_tol * max(abs(best), 0.01 * t0)
    segments = [(f, a, b) for f in allowed for a, b in free_intervals(obj, f, params, blocked)]
    cands: list[tuple[float, _Slots]] = []
    for segs in itertools.combinations_with_replacement(segments, len(ids)):
        sl = _slots(obj, demand, segs, fmax, params)
        if _start(sl, 0) is None:
            continue
        ub = _upper_bound(sl)
        if ub is not None:
            cands.append((ub, sl))
    if not cands:
        shut = [f for f in allowed if not free_intervals(obj, f, params, blocked)
                and free_intervals(obj, f, params)]
        raise InfeasiblePushError(
            f"no placement of {len(ids)} robots on faces {list(allowed)} gives {demand.force_n:.1f} N "
            f"along {demand.direction_rad:.3f} rad (the faces' directions, or their room for "
            f"robots {params.spacing_m:.3f} m apart and {params.margin_m:.3f} m from corners"
            + (f", {params.blocked_margin_m:.3f} m from blocked stretches" if blocked else "")
            + ")" + "".join(f"; face {f} is blocked along its whole length ("
                            + ", ".join(f"{lo:.3f}-{hi:.3f} m" for g, lo, hi in blocked if g == f)
                            + ")" for f in shut))
    cands.sort(key=lambda c: -c[0])
    best_t = -math.inf
    sols: list[_Solution] = []
    for ub, sl in cands:
        if ub < best_t - tol(best_t):
            break  # no later bound can tie the best: branch and bound
        for q in range(params.starts):
            s0 = _start(sl, q)
            assert s0 is not None
            first = _evaluate(sl, s0)
            assert first is not None  # the force polytope does not depend on s
            sol = _evaluate(sl, _nlp(sl, s0, first.lps, t0, None))
            for cand in (first, sol):  # keep the start if SLSQP ended worse
                if cand is not None:
                    sols.append(cand)
                    best_t = max(best_t, cand.t_nm)
    t_tie = best_t - tol(best_t)
    ties = [sl_ for sl_ in sols if sl_.t_nm >= t_tie]
    seen: set[tuple[tuple[int, ...], tuple[float, ...]]] = set()
    finals: list[tuple[float, _Solution]] = []
    for sol in ties:
        key = (sol.sl.faces, tuple(np.round(sol.s, 5).tolist()))
        if key in seen:
            continue
        seen.add(key)
        finals.append((_peak_load(sol), sol))
        refined = _evaluate(sol.sl, _nlp(sol.sl, sol.s, sol.lps, t0, t_tie))
        if refined is not None and refined.t_nm >= t_tie - 1e-9 * t0:
            finals.append((_peak_load(refined), refined))
    # the steadiest straight push, then, among pushes as steady to 1e-4 of traction, the
    # most authority
    u_best = min(u for u, _ in finals)
    best = max((x for u, x in finals if u <= u_best + 1e-4), key=lambda x: x.t_nm)
    plan = _build_plan(obj, ids, best, params)
    if plan.torque_authority_nm < demand.torque_nm - 1e-9:
        raise InfeasiblePushError(
            f"torque authority {plan.torque_authority_nm:.1f} N m both ways (robots {list(ids)}) "
            f"is below the {demand.torque_nm:.1f} N m asked for", best_plan=plan)
    return plan


def replan(obj: ConvexObject, demand: PushDemand, traction_n: Sequence[float],
           surviving: Sequence[int], params: SetpointParams | None = None,
           blocked: Sequence[Stretch] = ()) -> SetpointPlan:
    """Re-solve (P) for the robots still in the formation (a robot lost or added), kept
    clear of the ``blocked`` stretches (the lost robots' bodies, :func:`blocked_by`).

    >>> box = ConvexObject.rectangle(0.6, 1.6, pushable=(3,))
    >>> p = replan(box, PushDemand(60.0), [82.4, 82.4, 82.4], surviving=[0, 2])
    >>> p.robots, round(p.torque_authority_nm, 1)
    ((0, 2), 34.5)
    """
    if not surviving:
        raise InfeasiblePushError("no robots left to push with")
    return plan_setpoints(obj, demand, traction_n, params, robots=surviving, blocked=blocked)


def blocked_by(obj: ConvexObject, poses_obj: Sequence[Sequence[float]], robot_width_m: float,
               standoff_m: float, within_m: float = 0.05) -> tuple[Stretch, ...]:
    """The stretches robots standing at ``poses_obj`` ((x, y, heading) in {O} [m, rad]; a lost
    robot's last estimate) block. A robot counts as on face k when its plate's front, c +
    standoff u (u = (cos h, sin h)), is within ``within_m`` of the face. Its body, a
    rectangle ``robot_width_m`` wide reaching ``standoff_m`` ahead of (and, conservatively,
    behind) its centre c, covers s_c -+ a along the face: s_c = (c - v_k) . t_k, a =
    (w/2) |u . n_k| + standoff |u . t_k|, clipped to [0, L_k].

    A robot square on the paper box's rear face, 0.4 m along it:

    >>> box = ConvexObject.rectangle(0.6, 1.6)
    >>> [(f, round(a, 4), round(b, 4)) for f, a, b in blocked_by(box, [(-0.604, 0.4, 0.0)], 0.497, 0.304)]
    [(3, 0.1515, 0.6485)]
    >>> blocked_by(box, [(-0.704, 0.4, 0.0)], 0.497, 0.304)   # 10 cm back: not on the face
    ()
    """
    for name, val in (("robot_width_m", robot_width_m), ("standoff_m", standoff_m),
                      ("within_m", within_m)):
        if not (math.isfinite(val) and val >= 0.0):
            raise ValueError(f"{name}: expected a finite value >= 0, got {val!r}")
    out: list[Stretch] = []
    for j, pose in enumerate(poses_obj):
        if len(pose) != 3 or not all(math.isfinite(float(v)) for v in pose):
            raise ValueError(f"poses_obj[{j}]: expected finite (x_m, y_m, heading_rad), got {pose!r}")
        cx, cy, h = (float(v) for v in pose)
        ux, uy = math.cos(h), math.sin(h)
        fx, fy = cx + standoff_m * ux, cy + standoff_m * uy
        for k in range(obj.n_faces):
            fc = obj.face(k)
            (vx, vy), (tx, ty), (nx, ny) = fc.start_m, fc.tangent, fc.normal
            along = min(max((fx - vx) * tx + (fy - vy) * ty, 0.0), fc.length_m)
            if math.hypot(fx - vx - along * tx, fy - vy - along * ty) > within_m:
                continue
            s_c = (cx - vx) * tx + (cy - vy) * ty
            a = 0.5 * robot_width_m * abs(ux * nx + uy * ny) + standoff_m * abs(ux * tx + uy * ty)
            lo, hi = max(s_c - a, 0.0), min(s_c + a, fc.length_m)
            if lo <= hi:
                out.append((k, lo, hi))
    return tuple(out)


def torque_authority(obj: ConvexObject, demand: PushDemand, contacts: Sequence[tuple[int, float]],
                     traction_n: Sequence[float]) -> tuple[float, float]:
    """(T_ccw, T_cw) [N m] for fixed contacts ((face, s_m) per robot): the two exact LPs of
    (P), max and -min of sum f_i r_i with sum f_i n_i = F e and 0 <= f_i <= F_i.

    >>> box = ConvexObject.rectangle(0.6, 1.6)
    >>> [round(t, 2) for t in torque_authority(box, PushDemand(60.0), [(3, 0.2), (3, 1.4)], [82.4, 82.4])]
    [36.0, 36.0]
    """
    params = SetpointParams()
    sl = _slots(obj, demand, _whole_faces(obj, [f for f, _ in contacts], params), traction_n, params)
    ev = _authority(sl, np.array([s for _, s in contacts], dtype=float))
    if ev is None:
        raise InfeasiblePushError(f"these contacts cannot give {demand.force_n:.1f} N along "
                                  f"{demand.direction_rad:.3f} rad")
    return ev[0], ev[2]
