"""Approach paths for N robots to their standoff poses, and the law that follows them.

**Free space.** A robot is a disk of radius r (``robot_radius_m``). Its centre must stay
outside the object grown by r + ``clearance_m`` (the Minkowski sum of the convex polygon
and a disk, whose corners are circular arcs), and at least s = 2 r +
``separation_margin_m`` from every other robot's centre. Both are replaced by convex
polygons that *contain* them (:func:`inflate_polygon`, :func:`disk_polygon`: the arcs'
tangent lines at steps of at most ``arc_step_rad``), so a path outside the polygons is
outside the true shapes.

**One robot (visibility graph).** Among polygonal obstacles the shortest path from a to b
is a polyline whose inner vertices are obstacle vertices (Lozano-Perez & Wesley, CACM
1979). :func:`plan_path` links a, b and every obstacle vertex that lies in free space by
the straight segments that do not enter any obstacle's interior and runs Dijkstra
(``scipy.sparse.csgraph``) over their lengths.

**N robots (prioritised, by events).** :func:`plan_approach` plans the robots one at a
time, shortest path first (Erdmann & Lozano-Perez, Algorithmica 1987, with the time
dimension replaced by events). Robot k treats as disks of radius s the starts of the
robots planned after it (they may still be waiting there) and the goals of those planned
before it (they may already be parked there). If k's path comes within s of an earlier
robot j's path anywhere, k *waits at its start until j has arrived* (``wait_for``);
otherwise the two may drive at the same time. This is safe whatever the robots' actual
speeds: two robots moving at once have corridors at least s apart; a robot that moves
while another waits or is parked avoids that robot's disk by construction; and waiting
goes only to earlier robots, so nobody waits forever. ``depart_s`` and ``arrive_s`` are
the nominal timetable at ``v_max_mps`` (for display: the task machine releases robots
on arrival events, not on the clock).

**Tracking (pure pursuit, then heading alignment).** :func:`track` projects the robot on
its polyline, takes the carrot point a look-ahead L further along it and steers on the
arc through it (Coulter, CMU-RI-TR-92-01):

    alpha = wrap(atan2(y_c - y, x_c - x) - theta),  l = |p_c - p|
    v = clip(k_v d_end, v_min, v_max) cos(alpha),   omega = v 2 sin(alpha) / l

with (v, omega) scaled together down to ``omega_max_radps`` (the curvature is kept),
a turn on the spot omega = k_h alpha when |alpha| > ``turn_in_place_rad``, and, once
within ``pos_tol_m`` of the final point, v = 0 and omega = k_h wrap(theta_f - theta)
until the heading is within ``heading_tol_rad`` (``arrived``). ``reverse`` drives the
same law backwards (a pusher backing off a face keeps facing it).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, fields

import numpy as np
from numpy.typing import NDArray
from scipy.sparse.csgraph import dijkstra

from control.geometry import Array, wrap_angle

Point = tuple[float, float]
Polygon = tuple[Point, ...]

_EPS_M = 1e-7  # obstacles shrunk by this for the crossing test: touching is not entering


class NoPathError(ValueError):
    """The goal cannot be reached through free space (or a start or goal is not in it)."""


@dataclass(frozen=True, slots=True)
class ApproachParams:
    """Robot size, clearances and the tracking law's gains and limits.

    r = ``robot_radius_m`` [m] (half the Pioneer 3-AT's 0.497 m width: side by side on a
    face the robots' centres are 0.547 m apart); the object is grown by r +
    ``clearance_m`` (the clearance absorbs the tracker's corner cutting); robots keep
    2 r + ``separation_margin_m`` apart. Tracking: look-ahead ``lookahead_m`` [m],
    speed gain ``k_v_per_s`` on the distance to the end, heading gain
    ``k_heading_per_s``, limits ``v_max_mps``, ``omega_max_radps``.
    """

    robot_radius_m: float = field(default=0.25, metadata={"gt": 0.0})
    clearance_m: float = field(default=0.10, metadata={"ge": 0.0})
    separation_margin_m: float = field(default=0.08, metadata={"ge": 0.0})
    arc_step_rad: float = field(default=math.pi / 8, metadata={"gt": 0.0, "le": math.pi / 2})
    disk_sides: int = field(default=16, metadata={"ge": 4})
    v_max_mps: float = field(default=0.4, metadata={"gt": 0.0})
    v_min_mps: float = field(default=0.04, metadata={"gt": 0.0})
    omega_max_radps: float = field(default=1.2, metadata={"gt": 0.0})
    lookahead_m: float = field(default=0.25, metadata={"gt": 0.0})
    k_v_per_s: float = field(default=1.0, metadata={"gt": 0.0})
    k_heading_per_s: float = field(default=2.0, metadata={"gt": 0.0})
    turn_in_place_rad: float = field(default=0.8, metadata={"gt": 0.0, "le": math.pi / 2})
    pos_tol_m: float = field(default=0.03, metadata={"gt": 0.0})
    heading_tol_rad: float = field(default=0.02, metadata={"gt": 0.0})

    def __post_init__(self) -> None:
        for f in fields(self):
            val, lim = getattr(self, f.name), f.metadata
            if (("gt" in lim and not val > lim["gt"]) or ("ge" in lim and not val >= lim["ge"])
                    or ("le" in lim and not val <= lim["le"])):
                bound = " and ".join(f"{op} {lim[k]}" for k, op in
                                     (("gt", ">"), ("ge", ">="), ("le", "<=")) if k in lim)
                raise ValueError(f"{f.name}: expected a value {bound}, got {val!r}")
        if self.v_min_mps > self.v_max_mps:
            raise ValueError(f"v_min_mps: expected a value <= v_max_mps ({self.v_max_mps}), "
                             f"got {self.v_min_mps!r}")

    @property
    def inflation_m(self) -> float:
        """How far the object is grown: r + clearance."""
        return self.robot_radius_m + self.clearance_m

    @property
    def separation_m(self) -> float:
        """Least distance between two robots' centres in a plan: 2 r + margin."""
        return 2.0 * self.robot_radius_m + self.separation_margin_m


# ---- geometry --------------------------------------------------------------------------


def inflate_polygon(vertices: Sequence[Point], delta_m: float, arc_step_rad: float) -> Polygon:
    """A convex polygon containing the CCW convex polygon ``vertices`` grown by ``delta_m``.

    Each corner's arc (exterior angle phi) is cut into k = ceil(phi / arc_step) steps
    beta = phi / k; the new vertices are where neighbouring tangent lines meet, at angles
    a0 + (j + 1/2) beta from the corner, distance delta / cos(beta / 2) (j = 0..k-1).
    With one step per right angle this is the mitred, offset rectangle:

    >>> inflate_polygon(((-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)), 0.1, math.pi / 2)
    ((-0.6, -0.6), (0.6, -0.6), (0.6, 0.6), (-0.6, 0.6))
    """
    v = [(float(x), float(y)) for x, y in vertices]
    if delta_m <= 0.0:
        return tuple(v)
    n = len(v)
    out: list[Point] = []
    for k in range(n):
        (xa, ya), (xb, yb), (xc, yc) = v[k - 1], v[k], v[(k + 1) % n]
        a0 = math.atan2(-(xb - xa), yb - ya)  # outward normal of the edge into the corner
        a1 = math.atan2(-(xc - xb), yc - yb)  # ... and of the edge out of it
        phi = (a1 - a0) % (2.0 * math.pi)
        steps = max(1, math.ceil(phi / arc_step_rad - 1e-9))
        beta = phi / steps
        rho = delta_m / math.cos(0.5 * beta)
        for j in range(steps):
            a = a0 + (j + 0.5) * beta
            out.append((round(xb + rho * math.cos(a), 12), round(yb + rho * math.sin(a), 12)))
    return tuple(out)


def disk_polygon(centre: Point, radius_m: float, sides: int) -> Polygon:
    """The regular ``sides``-gon circumscribing the disk (centre, radius): vertices at
    angles (j + 1/2) 2 pi / n, distance radius / cos(pi / n), CCW.

    >>> [(round(x, 3) + 0.0, round(y, 3) + 0.0) for x, y in disk_polygon((1.0, 0.0), 1.0, 4)]
    [(2.0, 1.0), (0.0, 1.0), (0.0, -1.0), (2.0, -1.0)]
    """
    rho = radius_m / math.cos(math.pi / sides)
    return tuple((centre[0] + rho * math.cos((j + 0.5) * 2.0 * math.pi / sides),
                  centre[1] + rho * math.sin((j + 0.5) * 2.0 * math.pi / sides))
                 for j in range(sides))


def _halfplanes(poly: Sequence[Point]) -> tuple[Array, Array]:
    """Outward unit normals M and offsets c of a CCW convex polygon: inside is M x <= c."""
    p = np.asarray(poly, dtype=float)
    d = np.roll(p, -1, axis=0) - p
    m = np.column_stack((d[:, 1], -d[:, 0])) / np.hypot(d[:, 0], d[:, 1])[:, None]
    return m, np.einsum("ij,ij->i", m, p)


def signed_distance_m(point: Point, poly: Sequence[Point]) -> float:
    """Signed distance from ``point`` to a CCW convex polygon (< 0 inside).

    Outside it is the distance to the nearest edge segment; inside, minus the distance to
    the nearest edge line.

    >>> sq = ((0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0))
    >>> signed_distance_m((2.0, 2.0), sq), signed_distance_m((0.5, 0.25), sq)
    (1.4142135623730951, -0.25)
    """
    m, c = _halfplanes(poly)
    x = np.asarray(point, dtype=float)
    depth = m @ x - c
    if float(depth.max()) <= 0.0:
        return float(depth.max())
    a = np.asarray(poly, dtype=float)
    return float(_point_segment(x[None, :], a, np.roll(a, -1, axis=0)).min())


def ray_exit_m(point: Point, direction: Point, poly: Sequence[Point]) -> float:
    """How far from ``point`` along the unit ``direction`` the ray leaves a CCW convex
    polygon (0 if the point is already outside or on it).

    For p + t u inside every half-plane m.x <= c: t_exit = min over m.u > 0 of
    (c - m.p) / (m.u).

    >>> ray_exit_m((0.5, 0.5), (-1.0, 0.0), ((0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)))
    0.5
    """
    m, c = _halfplanes(poly)
    p, u = np.asarray(point, dtype=float), np.asarray(direction, dtype=float)
    slack = c - m @ p
    if float(slack.min()) <= 0.0:
        return 0.0
    mu = m @ u
    ahead = mu > 1e-12
    return float((slack[ahead] / mu[ahead]).min()) if ahead.any() else math.inf


def _point_segment(p: Array, a: Array, b: Array) -> Array:
    """Distances from points p to segments ab (broadcast over the leading axes)."""
    ab = b - a
    den = np.maximum(np.einsum("...i,...i->...", ab, ab), 1e-300)
    t = np.clip(np.einsum("...i,...i->...", p - a, ab) / den, 0.0, 1.0)
    q = a + t[..., None] * ab
    return np.asarray(np.hypot(*np.moveaxis(p - q, -1, 0)), dtype=float)


def polyline_distance_m(a: Sequence[Point], b: Sequence[Point]) -> float:
    """Least distance between two polylines (0 where they cross).

    Per segment pair: 0 if they properly intersect, else the least of the four
    end-point-to-segment distances.

    >>> polyline_distance_m([(0, 0), (2, 0)], [(1, 1), (1, 3)]), polyline_distance_m([(0, 0), (2, 0)], [(1, -1), (1, 1)])
    (1.0, 0.0)
    """
    pa, pb = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if len(pa) == 1:
        pa = np.vstack((pa, pa))
    if len(pb) == 1:
        pb = np.vstack((pb, pb))
    a1, b1 = pa[:-1, None, :], pa[1:, None, :]
    a2, b2 = pb[None, :-1, :], pb[None, 1:, :]
    d = np.minimum(np.minimum(_point_segment(a1, a2, b2), _point_segment(b1, a2, b2)),
                   np.minimum(_point_segment(a2, a1, b1), _point_segment(b2, a1, b1)))

    def cross(o: Array, p: Array, q: Array) -> Array:
        return np.asarray((p[..., 0] - o[..., 0]) * (q[..., 1] - o[..., 1])
                          - (p[..., 1] - o[..., 1]) * (q[..., 0] - o[..., 0]), dtype=float)
    hit = ((cross(a1, b1, a2) * cross(a1, b1, b2) < 0.0)
           & (cross(a2, b2, a1) * cross(a2, b2, b1) < 0.0))
    return float(np.where(hit, 0.0, d).min())


def _crosses(a: Array, b: Array, m: Array, c: Array) -> NDArray[np.bool_]:
    """Which segments a_i b_i enter the interior of {x : M x <= c} (shrunk by _EPS_M):
    Cyrus-Beck clipping of the parameter t in [0, 1]."""
    d = b - a
    num = (c - _EPS_M)[None, :] - a @ m.T
    den = d @ m.T
    pos, neg = den > 1e-12, den < -1e-12
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # masked below
        t = num / den
    hi = np.minimum(np.min(np.where(pos, t, np.inf), axis=1), 1.0)
    lo = np.maximum(np.max(np.where(neg, t, -np.inf), axis=1), 0.0)
    outside_parallel = np.any(~pos & ~neg & (num < 0.0), axis=1)
    return np.asarray((hi - lo > 1e-9) & ~outside_parallel)


def _inside(points: Array, m: Array, c: Array) -> NDArray[np.bool_]:
    return np.asarray(np.all(points @ m.T < (c - _EPS_M)[None, :], axis=1))


def plan_path(start: Point, goal: Point, obstacles: Sequence[Sequence[Point]]) -> Polygon:
    """The shortest path from ``start`` to ``goal`` around convex CCW polygons: the
    visibility graph (module docstring) searched with Dijkstra. Returns the polyline,
    start and goal included.

    Around the top of the square [-1, 1]^2: sqrt(5) + 2 + sqrt(4.25) m.

    >>> sq = ((-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0))
    >>> plan_path((-3.0, 0.0), (3.0, 0.5), [sq])
    ((-3.0, 0.0), (-1.0, 1.0), (1.0, 1.0), (3.0, 0.5))
    """
    hp = [_halfplanes(o) for o in obstacles]
    s, g = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
    for name, q in (("start", s), ("goal", g)):
        for k, (m, c) in enumerate(hp):
            if _inside(q[None, :], m, c)[0]:
                raise NoPathError(f"the {name} {tuple(q.round(3).tolist())} lies inside "
                                  f"obstacle {k}")
    verts = [np.asarray(o, dtype=float) for o in obstacles]
    cand = np.vstack([s[None, :], g[None, :], *verts]) if verts else np.vstack((s, g))
    keep = np.ones(len(cand), dtype=bool)
    for m, c in hp:
        keep[2:] &= ~_inside(cand[2:], m, c)
    nodes = cand[keep]
    n = len(nodes)
    i, j = np.triu_indices(n, 1)
    ok = np.ones(len(i), dtype=bool)
    lo_pair, hi_pair = np.minimum(nodes[i], nodes[j]), np.maximum(nodes[i], nodes[j])
    for v, (m, c) in zip(verts, hp):
        # only the segments still free whose bounding box meets the obstacle's
        near = ok & np.all(lo_pair < v.max(axis=0), axis=1) & np.all(hi_pair > v.min(axis=0), axis=1)
        idx = np.flatnonzero(near)
        ok[idx] = ~_crosses(nodes[i[idx]], nodes[j[idx]], m, c)
    w = np.zeros((n, n))
    length = np.hypot(*(nodes[j] - nodes[i]).T)
    ok &= length > 0.0
    w[i[ok], j[ok]] = length[ok]
    w = w + w.T
    dist, pred = dijkstra(w, directed=False, indices=0, return_predecessors=True)
    if not math.isfinite(float(dist[1])):
        raise NoPathError(f"no path from {tuple(s.round(3).tolist())} to "
                          f"{tuple(g.round(3).tolist())} through free space")
    chain = [1]
    while chain[-1] != 0:
        chain.append(int(pred[chain[-1]]))
    return tuple((float(nodes[k][0]), float(nodes[k][1])) for k in reversed(chain))


def path_length_m(path: Sequence[Point]) -> float:
    """Sum of the polyline's segment lengths.

    >>> path_length_m([(0.0, 0.0), (3.0, 4.0), (3.0, 5.0)])
    6.0
    """
    return math.fsum(math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in zip(path, path[1:]))


# ---- N robots ------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class ApproachPlan:
    """Per robot (in the order the starts were given): ``paths`` (start..goal polylines),
    ``wait_for`` (robots that must have arrived before it leaves its start),
    ``length_m``, and the nominal ``depart_s``/``arrive_s`` at v_max; ``order`` = the
    planning priority (first = planned first)."""

    order: tuple[int, ...]
    paths: tuple[Polygon, ...]
    wait_for: tuple[tuple[int, ...], ...]
    length_m: tuple[float, ...]
    depart_s: tuple[float, ...]
    arrive_s: tuple[float, ...]


def _disk_avoiding(centre: Point, radius_m: float, sides: int, own: Sequence[Point]) -> Polygon:
    """The disk obstacle around another robot, shrunk (if need be) so that this robot's
    own start and goal lie outside it: robots already closer than s must still plan."""
    d = min(math.hypot(q[0] - centre[0], q[1] - centre[1]) for q in own)
    r = min(radius_m, 0.99 * d * math.cos(math.pi / sides))
    return disk_polygon(centre, max(r, 1e-6), sides)


def plan_approach(starts: Sequence[Point], goals: Sequence[Point],
                  object_vertices: Sequence[Point], p: ApproachParams,
                  fixed: Sequence[Point] = ()) -> ApproachPlan:
    """Collision-free paths for N robots from ``starts`` to ``goals`` (one frame, e.g. {O})
    around the object (CCW convex ``object_vertices``) and each other; ``fixed`` = robots
    that stay where they are meanwhile. Prioritised planning by events (module docstring).

    Two robots behind a box whose paths cross: robot 1 goes round robot 0's goal and
    leaves once robot 0 has arrived:

    >>> box = ((-0.3, -0.8), (0.3, -0.8), (0.3, 0.8), (-0.3, 0.8))
    >>> plan = plan_approach([(-3.0, -1.0), (-3.0, 1.2)], [(-0.8, 0.3), (-0.8, -0.3)], box, ApproachParams())
    >>> plan.order, plan.wait_for, [round(x, 2) for x in plan.length_m], len(plan.paths[1])
    ((0, 1), ((), (0,)), [2.56, 2.68], 4)
    >>> [round(t, 2) for t in plan.depart_s + plan.arrive_s]
    [0.0, 6.39, 6.39, 13.09]
    """
    if len(starts) != len(goals):
        raise ValueError(f"goals: expected one per start ({len(starts)}), got {len(goals)}")
    obj = inflate_polygon(object_vertices, p.inflation_m, p.arc_step_rad)
    for name, pts in (("starts", starts), ("goals", goals)):
        for k, q in enumerate(pts):
            if signed_distance_m(q, obj) < -_EPS_M:
                raise NoPathError(f"{name}[{k}] {tuple(round(v, 3) for v in q)} lies inside the "
                                  f"object grown by {p.inflation_m:.3f} m")
    solo = [path_length_m(plan_path(s, g, [obj])) for s, g in zip(starts, goals)]
    order = tuple(sorted(range(len(starts)), key=lambda k: (solo[k], k)))
    paths: dict[int, Polygon] = {}
    waits: dict[int, tuple[int, ...]] = {}
    for rank, k in enumerate(order):
        own = (starts[k], goals[k])
        obstacles = [obj]
        obstacles += [_disk_avoiding(starts[m], p.separation_m, p.disk_sides, own)
                      for m in order[rank + 1:]]
        obstacles += [_disk_avoiding(goals[j], p.separation_m, p.disk_sides, own)
                      for j in order[:rank]]
        obstacles += [_disk_avoiding(f, p.separation_m, p.disk_sides, own) for f in fixed]
        try:
            paths[k] = plan_path(starts[k], goals[k], obstacles)
        except NoPathError as e:
            raise NoPathError(f"robot {k}: {e}") from None
        waits[k] = tuple(sorted(j for j in order[:rank]
                                if polyline_distance_m(paths[k], paths[j]) < p.separation_m))
    n = len(starts)
    lengths = [path_length_m(paths[k]) for k in range(n)]
    depart, arrive = [0.0] * n, [0.0] * n
    for k in order:  # waits point only to earlier robots: their times are known
        depart[k] = max((arrive[j] for j in waits[k]), default=0.0)
        arrive[k] = depart[k] + lengths[k] / p.v_max_mps
    return ApproachPlan(order, tuple(paths[k] for k in range(n)),
                        tuple(waits[k] for k in range(n)), tuple(lengths), tuple(depart),
                        tuple(arrive))


# ---- tracking --------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Track:
    """A unicycle command and whether the robot is at the final pose."""

    v_mps: float
    omega_radps: float
    arrived: bool


def _carrot(path: Sequence[Point], x: float, y: float, lookahead_m: float) -> Point:
    """The point ``lookahead_m`` along ``path`` beyond the robot's closest point on it
    (ties to the later segment, so a corner is passed, not revisited)."""
    best, s_best, cum = math.inf, 0.0, 0.0
    seglen = []
    for (x0, y0), (x1, y1) in zip(path, path[1:]):
        dx, dy = x1 - x0, y1 - y0
        ln = math.hypot(dx, dy)
        seglen.append(ln)
        t = 0.0 if ln == 0.0 else max(0.0, min(1.0, ((x - x0) * dx + (y - y0) * dy) / ln ** 2))
        d = math.hypot(x0 + t * dx - x, y0 + t * dy - y)
        if d <= best + 1e-12:
            best, s_best = d, cum + t * ln
        cum += ln
    s = s_best + lookahead_m
    for (x0, y0), (x1, y1), ln in zip(path, path[1:], seglen):
        if s <= ln and ln > 0.0:
            return x0 + s / ln * (x1 - x0), y0 + s / ln * (y1 - y0)
        s -= ln
    return path[-1]


def track(pose: tuple[float, float, float], path: Sequence[Point], heading_rad: float,
          p: ApproachParams, reverse: bool = False) -> Track:
    """Pure pursuit along ``path`` (same frame as ``pose``), then turn to ``heading_rad``
    at its end (module docstring for the law).

    >>> p = ApproachParams()
    >>> t = track((0.0, 0.0, 0.0), [(0.0, 0.0), (2.0, 0.0)], 0.0, p)   # aligned, far: full speed
    >>> round(t.v_mps, 3), round(t.omega_radps, 3), t.arrived
    (0.4, 0.0, False)
    >>> t = track((0.0, 0.0, 0.0), [(0.0, 0.0), (0.0, 1.0)], 0.0, p)   # 90 deg off: turn on the spot
    >>> round(t.v_mps, 3), round(t.omega_radps, 3)
    (0.0, 1.2)
    >>> t = track((2.0, 0.01, 0.3), [(0.0, 0.0), (2.0, 0.0)], 0.0, p)  # there: align
    >>> round(t.v_mps, 3), round(t.omega_radps, 3), t.arrived
    (0.0, -0.6, False)
    >>> track((0.0, 0.0, 0.0), [(0.0, 0.0), (-1.0, 0.0)], 0.0, p, reverse=True).v_mps   # backs off
    -0.4
    """
    x, y, th = pose
    gx, gy = path[-1]
    d_end = math.hypot(gx - x, gy - y)
    w_max = p.omega_max_radps
    drive = wrap_angle(th + math.pi) if reverse else th
    cx, cy = _carrot(path, x, y, p.lookahead_m)
    ell = math.hypot(cx - x, cy - y)
    if ell < 1e-9:
        cx, cy, ell = gx, gy, d_end
    alpha = wrap_angle(math.atan2(cy - y, cx - x) - drive)
    # within three tolerances of the end, an end behind the robot counts as reached (it
    # has passed it): from a noisy estimate its direction is noise, and turning to it spins
    if d_end <= p.pos_tol_m or (d_end <= 3.0 * p.pos_tol_m and abs(alpha) > math.pi / 2):
        err = wrap_angle(heading_rad - th)
        if abs(err) <= p.heading_tol_rad:
            return Track(0.0, 0.0, True)
        return Track(0.0, max(-w_max, min(w_max, p.k_heading_per_s * err)), False)
    if abs(alpha) > p.turn_in_place_rad:
        return Track(0.0, max(-w_max, min(w_max, p.k_heading_per_s * alpha)), False)
    v = max(p.v_min_mps, min(p.v_max_mps, p.k_v_per_s * d_end)) * math.cos(alpha)
    w = v * 2.0 * math.sin(alpha) / ell
    if abs(w) > w_max:  # slow down on the same arc
        v, w = v * w_max / abs(w), math.copysign(w_max, w)
    return Track(-v if reverse else v, w, False)
