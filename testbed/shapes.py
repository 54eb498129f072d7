"""Object footprints: specs, convex parts, mass properties and the geometry every process
shares (issue 13, item 3).

The specs (:class:`RectangleSpec`, :class:`PolygonSpec`, :class:`LShapeSpec`,
:class:`HingedSpec`) are frozen and validated on construction, their ranges in field
metadata, so the scenario loader builds them from an ``[object]`` table and names the
dotted key of a bad value. The plant builds them into pymunk
(:mod:`plant_sim.objects`); the tracker places its tags, the Foxglove view draws the
parts and the robot placement plans contacts from the same geometry here, so a shape is
described once. Pure Python: no pymunk, no numpy.

**Bodies and frames.** A rigid object is one body, truth name ``box``; a hinged object is
two, ``box`` (part a) and ``box_b`` (part b) (:data:`BODY_NAMES`). The object frame is
part a's spec frame; truth reports each body at its centre of mass with its part's
frame angle, so a body's footprint in its own frame is its spec parts less its centroid
(:func:`body_shapes`). The paper's box is centred on its frame, so its truth is the frame.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any

from testbed.bounds import bounded, bounds_of, violation

Point = tuple[float, float]
Vertices = tuple[Point, ...]
Pose = tuple[float, float, float]

BODY_NAMES = ("box", "box_b")
"""Truth and tracker names of an object's bodies: part a (or the only one), part b."""


# -- footprint geometry (pure) ---------------------------------------------------------
def _cross(ax: float, ay: float, bx: float, by: float) -> float:
    return ax * by - ay * bx


def polygon_area_m2(v: Sequence[Point]) -> float:
    """Signed area (shoelace), > 0 for counter-clockwise vertices.

    >>> polygon_area_m2(((0, 0), (2, 0), (2, 1), (0, 1)))
    2.0
    """
    n = len(v)
    return 0.5 * sum(_cross(*v[k], *v[(k + 1) % n]) for k in range(n))


def polygon_centroid_m(v: Sequence[Point]) -> Point:
    """Area centroid: c = sum (p_k + p_k+1) (p_k x p_k+1) / (6 A).

    >>> polygon_centroid_m(((0, 0), (3, 0), (0, 3)))
    (1.0, 1.0)
    """
    n = len(v)
    cx = cy = w_sum = 0.0
    for k in range(n):
        (x0, y0), (x1, y1) = v[k], v[(k + 1) % n]
        w = _cross(x0, y0, x1, y1)
        w_sum += w
        cx += (x0 + x1) * w
        cy += (y0 + y1) * w
    return cx / (3.0 * w_sum), cy / (3.0 * w_sum)


def polar_moment_m4(v: Sequence[Point], about: Point = (0.0, 0.0)) -> float:
    """J = integral |r - q|^2 dA = sum (p_k x p_k+1)(p_k.p_k + p_k.p_k+1 + p_k+1.p_k+1) / 12,
    vertices taken relative to q (signed: negative for clockwise vertices).

    >>> polar_moment_m4(((-1, -1), (1, -1), (1, 1), (-1, 1)))   # a 2 x 2 square: (4 + 4) * 4 / 12
    2.6666666666666665
    """
    n, qx, qy = len(v), about[0], about[1]
    total = 0.0
    for k in range(n):
        x0, y0 = v[k][0] - qx, v[k][1] - qy
        x1, y1 = v[(k + 1) % n][0] - qx, v[(k + 1) % n][1] - qy
        total += _cross(x0, y0, x1, y1) * (x0 * x0 + y0 * y0 + x0 * x1 + y0 * y1 + x1 * x1 + y1 * y1)
    return total / 12.0


def distance_integral_m3(v: Sequence[Point], about: Point) -> float:
    """integral_A |r - q| dA over a polygon, exact, for any point q (inside or not).

    The polygon is the signed sum of triangles (q, p_k, p_k+1). In polar form about
    q, with h the signed distance from q to the edge's line (> 0 for a
    counter-clockwise triangle) and a the coordinate along the edge from the foot
    of the perpendicular (ends a0, a1 at distances s0, s1)::

        integral R^3/3 dpsi = (h/6) [a1 s1 - a0 s0 + h^2 (asinh(a1/|h|) - asinh(a0/|h|))]

    and 0 for an edge through q.

    >>> round(distance_integral_m3(((-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)), (0, 0)), 6)
    0.382598
    """
    n, qx, qy = len(v), about[0], about[1]
    total = 0.0
    for k in range(n):
        x0, y0 = v[k][0] - qx, v[k][1] - qy
        x1, y1 = v[(k + 1) % n][0] - qx, v[(k + 1) % n][1] - qy
        length = math.hypot(x1 - x0, y1 - y0)
        tx, ty = (x1 - x0) / length, (y1 - y0) / length
        h = _cross(x0, y0, tx, ty)
        if h == 0.0:
            continue
        a0, a1 = x0 * tx + y0 * ty, x1 * tx + y1 * ty
        s0, s1, ah = math.hypot(x0, y0), math.hypot(x1, y1), abs(h)
        total += h / 6.0 * (a1 * s1 - a0 * s0 + h * h * (math.asinh(a1 / ah) - math.asinh(a0 / ah)))
    return total


@dataclass(frozen=True, slots=True)
class MassProperties:
    """A rigid footprint at uniform areal density: mass [kg], area [m^2], centroid in the
    spec frame [m] (= centre of mass = centre of friction), moment of inertia about it
    [kg m^2], and ``arm_m``, the footprint's mean distance from the centroid [m]."""

    mass_kg: float
    area_m2: float
    centroid_m: Point
    moment_kgm2: float
    arm_m: float


def mass_properties(parts: Sequence[Vertices], mass_kg: float) -> MassProperties:
    """Union of disjoint convex parts (counter-clockwise): A = sum A_i, c = sum A_i c_i / A,
    I = (m / A) sum J_i(c), arm = sum integral_i |r - c| dA / A.

    >>> p = mass_properties([((0, 0), (2, 0), (2, 1), (0, 1))], 6.0)
    >>> p.centroid_m, p.moment_kgm2   # m (L^2 + W^2) / 12 = 6 * 5 / 12
    ((1.0, 0.5), 2.5)
    """
    areas = [polygon_area_m2(v) for v in parts]
    area = sum(areas)
    cents = [polygon_centroid_m(v) for v in parts]
    c = (sum(a * q[0] for a, q in zip(areas, cents)) / area,
         sum(a * q[1] for a, q in zip(areas, cents)) / area)
    moment = mass_kg / area * sum(polar_moment_m4(v, c) for v in parts)
    arm = sum(distance_integral_m3(v, c) for v in parts) / area
    return MassProperties(mass_kg, area, c, moment, arm)


def rectangle_mean_distance_m(length_m: float, width_m: float) -> float:
    """Mean distance of a rectangle from its centre, closed form (a, b half sides,
    d = sqrt(a^2 + b^2)): [2 a b d + a^3 ln((b + d)/a) + b^3 ln((a + d)/b)] / (6 a b).

    >>> round(rectangle_mean_distance_m(0.6, 1.6), 6)   # the paper's box
    0.447205
    """
    a, b = 0.5 * length_m, 0.5 * width_m
    d = math.hypot(a, b)
    return (2 * a * b * d + a ** 3 * math.log((b + d) / a) + b ** 3 * math.log((a + d) / b)) / (6 * a * b)


# -- specs --------------------------------------------------------------------------------
def _check_fields(spec: Any) -> None:
    """Each field's declared range, and finiteness of every float in it."""
    for f in fields(spec):
        val = getattr(spec, f.name)
        items = val if isinstance(val, tuple) else (val,)
        for x in items:
            if isinstance(x, float) and not math.isfinite(x):
                raise ValueError(f"{f.name}: expected finite numbers, got {val!r}")
        msg = violation(val, bounds_of(f))
        if msg is not None:
            raise ValueError(f"{f.name}: {msg}, got {val!r}")


def check_convex_ccw(v: Sequence[Point], name: str = "vertices_m") -> None:
    """Raise ValueError unless ``v`` is a non-degenerate, strictly convex, simple polygon
    listed counter-clockwise: every turn a left turn and the turns summing to one
    revolution (a star polygon turns left everywhere but twice round)."""
    if len(v) < 3 or not all(len(p) == 2 and all(math.isfinite(x) for x in p) for p in v):
        raise ValueError(f"{name}: expected >= 3 finite (x, y) pairs, got {v!r}")
    n = len(v)
    scale = max(max(abs(x) for x in p) for p in v) or 1.0
    edges = [(v[(k + 1) % n][0] - v[k][0], v[(k + 1) % n][1] - v[k][1]) for k in range(n)]
    for k, (ex, ey) in enumerate(edges):
        if math.hypot(ex, ey) <= 1e-9 * scale:
            raise ValueError(f"{name}: vertices {k} and {(k + 1) % n} coincide")
    if polygon_area_m2(v) <= 0.0:
        raise ValueError(f"{name}: expected counter-clockwise vertices (positive signed "
                         f"area), got area {polygon_area_m2(v):.6g} m^2")
    turning = 0.0
    for k in range(n):
        (ax, ay), (bx, by) = edges[k - 1], edges[k]
        cross = _cross(ax, ay, bx, by)
        if cross <= 1e-12 * math.hypot(ax, ay) * math.hypot(bx, by):
            raise ValueError(f"{name}: expected a strictly convex polygon; the turn at "
                             f"vertex {k} is not a left turn")
        turning += math.atan2(cross, ax * bx + ay * by)
    if abs(turning - 2 * math.pi) > 1e-6:
        raise ValueError(f"{name}: expected a simple convex polygon; its edges wind "
                         f"{turning / (2 * math.pi):.3g} times round")


@dataclass(frozen=True, slots=True, kw_only=True)
class _Rigid:
    """One rigid body's mass and surfaces: floor friction (static, kinetic) and the
    contact friction of its sides against the plates and robots."""

    mass_kg: float = bounded(gt=0)
    mu_static: float = bounded(0.5, ge=0)
    mu_kinetic: float = bounded(0.4, ge=0)
    contact_friction: float = bounded(0.3, ge=0)

    def parts_m(self) -> tuple[Vertices, ...]:
        """The convex parts, counter-clockwise, in the spec frame."""
        raise NotImplementedError

    def mass_properties(self) -> MassProperties:
        return mass_properties(self.parts_m(), self.mass_kg)


@dataclass(frozen=True, slots=True, kw_only=True)
class RectangleSpec(_Rigid):
    """A length x width box centred on its frame, length along x (the paper's: 0.6 x 1.6)."""

    length_m: float = bounded(gt=0)
    width_m: float = bounded(gt=0)

    def __post_init__(self) -> None:
        _check_fields(self)

    def parts_m(self) -> tuple[Vertices, ...]:
        a, b = 0.5 * self.length_m, 0.5 * self.width_m
        return (((-a, -b), (a, -b), (a, b), (-a, b)),)

    def mass_properties(self) -> MassProperties:
        """Closed forms; the moment m (L^2 + W^2) / 12 in chipmunk's cpMomentForBox order of
        operations, so the bits world.py has always used (tests compare with pymunk)."""
        m, length, width = self.mass_kg, self.length_m, self.width_m
        return MassProperties(m, length * width, (0.0, 0.0),
                              m * (length * length + width * width) / 12.0,
                              rectangle_mean_distance_m(length, width))


@dataclass(frozen=True, slots=True, kw_only=True)
class PolygonSpec(_Rigid):
    """A convex polygon: counter-clockwise vertices in its frame [m]."""

    vertices_m: Vertices = bounded(min_len=3)

    def __post_init__(self) -> None:
        _check_fields(self)
        check_convex_ccw(self.vertices_m)

    def parts_m(self) -> tuple[Vertices, ...]:
        return (self.vertices_m,)


@dataclass(frozen=True, slots=True, kw_only=True)
class LShapeSpec(_Rigid):
    """An angled object of two arms of one thickness, non-convex: the outer corner at the
    frame's origin, arm a along +x (outer edge ``arm_a_m`` long), arm b along
    ``angle_rad`` (outer edge ``arm_b_m``), both on the inside of the angle; pi/2 is an L.

    Two convex parts, split from the outer corner to the inner one at
    q = t (cot(alpha/2), 1): a trapezoid for each arm.
    """

    arm_a_m: float = bounded(gt=0)
    arm_b_m: float = bounded(gt=0)
    thickness_m: float = bounded(gt=0)
    angle_rad: float = bounded(math.pi / 2, gt=0, lt=math.pi)

    def __post_init__(self) -> None:
        _check_fields(self)
        reach = self.thickness_m / math.tan(0.5 * self.angle_rad)  # inner corner along each arm
        for name in ("arm_a_m", "arm_b_m"):
            if not getattr(self, name) > reach + 1e-9:
                raise ValueError(f"{name}: expected > thickness_m / tan(angle_rad / 2) = "
                                 f"{reach:.6g} (the inner corner), got {getattr(self, name)!r}")

    def parts_m(self) -> tuple[Vertices, ...]:
        t, al = self.thickness_m, self.angle_rad
        c, s = math.cos(al), math.sin(al)
        q = (t / math.tan(0.5 * al), t)
        end_b = (self.arm_b_m * c, self.arm_b_m * s)
        arm_a = ((0.0, 0.0), (self.arm_a_m, 0.0), (self.arm_a_m, t), q)
        arm_b = ((0.0, 0.0), q, (end_b[0] + t * s, end_b[1] - t * c), end_b)
        return arm_a, arm_b


RigidSpec = RectangleSpec | PolygonSpec | LShapeSpec


def _inside(p: Point, v: Vertices, tol_m: float) -> bool:
    n = len(v)
    for k in range(n):
        (x0, y0), (x1, y1) = v[k], v[(k + 1) % n]
        if _cross(x1 - x0, y1 - y0, p[0] - x0, p[1] - y0) < -tol_m * math.hypot(x1 - x0, y1 - y0):
            return False
    return True


def _overlap_m(u: Vertices, v: Vertices) -> float:
    """Penetration depth of two convex polygons (<= 0: apart or touching), by separating axes."""
    depth = math.inf
    for poly in (u, v):
        n = len(poly)
        for k in range(n):
            (x0, y0), (x1, y1) = poly[k], poly[(k + 1) % n]
            length = math.hypot(x1 - x0, y1 - y0)
            nx, ny = (y1 - y0) / length, (x0 - x1) / length
            pu = [x * nx + y * ny for x, y in u]
            pv = [x * nx + y * ny for x, y in v]
            depth = min(depth, min(max(pu), max(pv)) - max(min(pu), min(pv)))
    return depth


def _place(parts: tuple[Vertices, ...], pose: tuple[float, float, float]) -> tuple[Vertices, ...]:
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return tuple(tuple((pose[0] + c * x - s * y, pose[1] + s * x + c * y) for x, y in part)
                 for part in parts)


@dataclass(frozen=True, slots=True)
class HingedSpec:
    """Two rigid parts on a pin. The object's frame is ``part_a``'s; ``offset_b`` is
    part b's frame in it (x, y [m], angle [rad]) at hinge angle 0; ``hinge_m`` the pin in
    the object frame, within (or on the edge of) both parts' footprints.
    ``limit_rad``: (lo, hi) of angle_b - angle_a with lo <= 0 <= hi, None for a free
    pin; ``hinge_friction_nm``: the pin's Coulomb friction torque (0: frictionless).
    The parts do not collide with each other."""

    part_a: RigidSpec
    part_b: RigidSpec
    hinge_m: Point = bounded(ge=-100, le=100)  # within an object: the wide range catches typos
    offset_b: tuple[float, float, float] = bounded((0.0, 0.0, 0.0), ge=-100, le=100)
    limit_rad: tuple[float, float] | None = None
    hinge_friction_nm: float = bounded(0.0, ge=0)

    def __post_init__(self) -> None:
        _check_fields(self)
        if self.limit_rad is not None:
            lo, hi = self.limit_rad
            if not (-math.pi <= lo <= 0.0 <= hi <= math.pi and lo < hi):
                raise ValueError(f"limit_rad: expected (lo, hi) with -pi <= lo <= 0 <= hi <= pi "
                                 f"and lo < hi, got {self.limit_rad!r}")
        parts_b = _place(self.part_b.parts_m(), self.offset_b)
        scale = max(abs(x) for part in (*self.part_a.parts_m(), *parts_b) for p in part for x in p)
        tol = 1e-9 * max(scale, 1.0)
        for name, parts in (("part_a", self.part_a.parts_m()), ("part_b", parts_b)):
            if not any(_inside(self.hinge_m, v, tol) for v in parts):
                raise ValueError(f"hinge_m: expected a point within {name}'s footprint, "
                                 f"got {self.hinge_m!r}")
        for u in self.part_a.parts_m():
            for v in parts_b:
                if _overlap_m(u, v) > tol:
                    raise ValueError(f"offset_b: the parts overlap by {_overlap_m(u, v):.3g} m "
                                     "at hinge angle 0; expected them side by side")


ObjectSpec = RigidSpec | HingedSpec


def compose_pose(p: Pose, q: Pose) -> Pose:
    """Pose q given in the frame of pose p, in p's parent frame (x, y [m], angle [rad]).

    >>> [round(x, 9) for x in compose_pose((1.0, 2.0, math.pi / 2), (1.0, 0.0, 0.1))]
    [1.0, 3.0, 1.670796327]
    """
    c, s = math.cos(p[2]), math.sin(p[2])
    return p[0] + c * q[0] - s * q[1], p[1] + s * q[0] + c * q[1], p[2] + q[2]


# -- the object as bodies and one footprint ----------------------------------------------
def rigid_parts(spec: ObjectSpec) -> tuple[tuple[RigidSpec, Pose], ...]:
    """Each rigid part and its spec frame in the object frame (hinge angle 0)."""
    if isinstance(spec, HingedSpec):
        return (spec.part_a, (0.0, 0.0, 0.0)), (spec.part_b, spec.offset_b)
    return ((spec, (0.0, 0.0, 0.0)),)


def object_parts_m(spec: ObjectSpec) -> tuple[Vertices, ...]:
    """Every convex part of the footprint in the object frame, hinge angle 0.

    >>> object_parts_m(RectangleSpec(length_m=2.0, width_m=1.0, mass_kg=1.0))
    (((-1.0, -0.5), (1.0, -0.5), (1.0, 0.5), (-1.0, 0.5)),)
    """
    return tuple(part for rs, frame in rigid_parts(spec) for part in _place(rs.parts_m(), frame))


@dataclass(frozen=True, slots=True)
class BodyShape:
    """One body of an object: its truth ``name``, its convex parts in the body frame (about
    its centre of mass, the point truth reports) and that point's pose in the object
    frame at hinge angle 0 (``com_pose``)."""

    name: str
    parts_m: tuple[Vertices, ...]
    com_pose: Pose


def body_shapes(spec: ObjectSpec) -> tuple[BodyShape, ...]:
    """The object's bodies (names :data:`BODY_NAMES`), as :mod:`plant_sim.objects` builds them.

    >>> b, = body_shapes(LShapeSpec(arm_a_m=1.0, arm_b_m=1.0, thickness_m=0.2, mass_kg=1.0))
    >>> b.name, [round(x, 4) for x in b.com_pose]   # (0.2 * 0.5 + 0.16 * 0.1) / 0.36
    ('box', [0.3222, 0.3222, 0.0])
    """
    out = []
    for name, (rs, frame) in zip(BODY_NAMES, rigid_parts(spec)):
        cx, cy = rs.mass_properties().centroid_m
        parts = tuple(tuple((x - cx, y - cy) for x, y in part) for part in rs.parts_m())
        out.append(BodyShape(name, parts, compose_pose(frame, (cx, cy, 0.0))))
    return tuple(out)


def object_pose(poses: Sequence[Pose], masses: Sequence[float]) -> Pose:
    """The whole object's pose from its bodies' (centre-of-mass poses, :data:`BODY_NAMES`
    order): the mass centre, at part a's heading turned by each other part's mass share
    of its angle to part a (a hinged pair bent by 2a: part a's heading + a for equal
    masses). One body: its own pose, unchanged. What the controller steers along the
    path and the metrics measure.

    >>> object_pose([(0.0, 0.5, 0.0), (0.0, -0.5, 0.2)], [10.0, 10.0])
    (0.0, 0.0, 0.1)
    """
    if len(poses) == 1:
        return poses[0]
    total = math.fsum(masses)
    x = math.fsum(m * p[0] for p, m in zip(poses, masses)) / total
    y = math.fsum(m * p[1] for p, m in zip(poses, masses)) / total
    h0 = poses[0][2]
    turn = math.fsum(m * math.remainder(p[2] - h0, math.tau) for p, m in zip(poses, masses))
    return x, y, math.remainder(h0 + turn / total, math.tau)  # wrapped, as every angle


def object_masses(spec: ObjectSpec) -> tuple[float, ...]:
    """Each body's mass [kg], :data:`BODY_NAMES` order."""
    return tuple(rs.mass_kg for rs, _ in rigid_parts(spec))


def convex_hull(points: Sequence[Point]) -> Vertices:
    """Counter-clockwise convex hull (Andrew's monotone chain), collinear points dropped.

    >>> convex_hull([(0, 0), (2, 0), (1, 0), (2, 2), (0, 2), (1, 1)])
    ((0, 0), (2, 0), (2, 2), (0, 2))
    """
    pts = sorted(set(points))
    if len(pts) < 3:
        return tuple(pts)

    def half(seq: Sequence[Point]) -> list[Point]:
        h: list[Point] = []
        for p in seq:
            while len(h) >= 2 and _cross(h[-1][0] - h[-2][0], h[-1][1] - h[-2][1],
                                         p[0] - h[-2][0], p[1] - h[-2][1]) <= 0.0:
                h.pop()
            h.append(p)
        return h

    lower, upper = half(pts), half(pts[::-1])
    return tuple(lower[:-1] + upper[:-1])


def _on_boundary(p: Point, parts: Sequence[Vertices], tol_m: float) -> bool:
    """Whether ``p`` lies on an edge of one of the parts (within ``tol_m``)."""
    for v in parts:
        n = len(v)
        for k in range(n):
            (x0, y0), (x1, y1) = v[k], v[(k + 1) % n]
            ex, ey = x1 - x0, y1 - y0
            length2 = ex * ex + ey * ey
            t = ((p[0] - x0) * ex + (p[1] - y0) * ey) / length2
            if -1e-9 <= t <= 1 + 1e-9 and abs(_cross(ex, ey, p[0] - x0, p[1] - y0)) <= tol_m * math.sqrt(length2):
                return True
    return False


def solid_hull_faces(parts: Sequence[Vertices], hull: Vertices, samples: int = 16) -> tuple[int, ...]:
    """Faces of the hull (face k from vertex k to k + 1) that are the object's own sides:
    every sample along it lies on a part's edge. An L's hull face across the inside of its
    angle is not (a plate there would push on air); two parts side by side make one side.

    >>> l_parts = LShapeSpec(arm_a_m=1.0, arm_b_m=1.0, thickness_m=0.2, mass_kg=1.0).parts_m()
    >>> hull = convex_hull([p for part in l_parts for p in part])
    >>> len(hull), solid_hull_faces(l_parts, hull)
    (5, (0, 1, 3, 4))
    """
    scale = max(max(abs(x), abs(y)) for x, y in hull)
    out = []
    for k in range(len(hull)):
        (x0, y0), (x1, y1) = hull[k], hull[(k + 1) % len(hull)]
        pts = [(x0 + (x1 - x0) * (j + 0.5) / samples, y0 + (y1 - y0) * (j + 0.5) / samples)
               for j in range(samples)]
        if all(_on_boundary(p, parts, 1e-9 * max(scale, 1.0)) for p in pts):
            out.append(k)
    return tuple(out)


def tag_offsets_m(parts: Sequence[Vertices], inset_m: float) -> tuple[Point, Point]:
    """Two tracker tags as far apart as the footprint allows: its two most distant
    vertices, each moved ``inset_m`` toward the other (first the one with the larger
    (x, y), so the order is fixed).

    >>> tag_offsets_m([((-1.0, -0.5), (1.0, -0.5), (1.0, 0.5), (-1.0, 0.5))], 0.0)
    ((1.0, 0.5), (-1.0, -0.5))
    """
    pts = sorted({p for part in parts for p in part}, reverse=True)
    best, pair = -1.0, (pts[0], pts[-1])
    for i, p in enumerate(pts):
        for q in pts[i + 1:]:
            d = math.hypot(p[0] - q[0], p[1] - q[1])
            if d > best + 1e-12:
                best, pair = d, (p, q)
    (ax, ay), (bx, by) = pair
    ux, uy = (bx - ax) / best, (by - ay) / best
    k = min(inset_m, 0.25 * best)  # a tiny body keeps its tags apart
    return (ax + k * ux, ay + k * uy), (bx - k * ux, by - k * uy)


def distance_to_parts_m(p: Point, parts: Sequence[Vertices]) -> float:
    """Distance from ``p`` to the footprint (0 inside it).

    >>> distance_to_parts_m((3.0, 0.0), [((-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0))])
    2.0
    """
    best = math.inf
    for v in parts:
        if _inside(p, v, 0.0):
            return 0.0
        n = len(v)
        for k in range(n):
            (x0, y0), (x1, y1) = v[k], v[(k + 1) % n]
            ex, ey = x1 - x0, y1 - y0
            t = max(0.0, min(1.0, ((p[0] - x0) * ex + (p[1] - y0) * ey) / (ex * ex + ey * ey)))
            best = min(best, math.hypot(p[0] - x0 - t * ex, p[1] - y0 - t * ey))
    return best


def frame_from_body(body_pose: Pose, com_pose: Pose) -> Pose:
    """The object frame's world pose from a body's (truth or tracked: its centre of mass)
    and that body's ``com_pose`` in the object frame (:class:`BodyShape`): the inverse of
    ``body_pose = compose_pose(frame, com_pose)``.

    >>> f = (2.0, 1.0, 0.5)
    >>> com = (0.3222, 0.3222, 0.0)
    >>> all(abs(a - b) < 1e-12 for a, b in zip(frame_from_body(compose_pose(f, com), com), f))
    True
    """
    th = body_pose[2] - com_pose[2]
    c, s = math.cos(th), math.sin(th)
    return (body_pose[0] - (c * com_pose[0] - s * com_pose[1]),
            body_pose[1] - (s * com_pose[0] + c * com_pose[1]), th)
