"""Pushed objects for the ground plant: specs, mass properties, floor friction (issue 13, item 3).

The paper pushes one rectangle; its future work names "more complex objects
(e.g., angled objects, objects with hinged joints, etc.)". This module builds
any of them into a pymunk space, so :class:`plant_sim.world.World` builds its
object with one call (:func:`build_object`) instead of its own box code.

**Specs** (frozen, validated on construction; ranges in field metadata, so the
scenario loader names the dotted key; they and the pure footprint geometry live in
:mod:`testbed.shapes`, which the tracker, the view and the scenario loader share, and
are re-exported here): :class:`RectangleSpec` (any size),
:class:`PolygonSpec` (convex, counter-clockwise vertices), :class:`LShapeSpec`
(an angled, non-convex object: two arms at ``angle_rad``, pi/2 being an L)
and :class:`HingedSpec` (two rigid parts on a pin). pymunk collides convex
shapes only, so a non-convex object is a union of convex parts, several
``Poly`` shapes on one body; its mass properties come from the parts at a
uniform areal density.

**Floor friction on a limit surface.** With a uniform pressure p = m g / A
over the footprint, the friction wrench of a sliding object lies on a convex
limit surface in (f_x, f_y, tau) (Goyal, Ruina & Papadopoulos, "Planar
sliding with dry friction", Wear 143, 1991). Its extremes are the pure
translation force ``f_max = mu m g`` and the pure rotation torque about the
centre of friction c (the centroid of the pressure, here the area centroid)::

    tau_max = mu m g * (1/A) integral_A |r - c| dA = mu m g * arm

(``arm`` = the footprint's mean distance from c, integrated exactly per edge by
:func:`mean_distance_m`). Between them the surface is approximated by the
ellipsoid (Lee & Cutkosky, "Fixture planning with friction", ASME J. Eng. Ind.
113, 1991; Howe & Cutkosky, "Practical force-motion models for sliding
manipulation", IJRR 15(6), 1996)::

    (f / f_max)^2 + (tau / tau_max)^2 = 1,

with the sliding twist (v, omega) normal to it: f = a^2 v / s, tau = b^2 omega / s,
s = sqrt(a^2 v^2 + b^2 omega^2), a = mu_k m g, b = a * arm (:func:`sliding_wrench`).
The plant imposes it as world.py always has: a PivotJoint at c and a
GearJoint to the static body with ``max_bias = 0`` (they act on velocity
only) whose ``max_force`` caps are set at the drive rate from the body's
twist and last step's holding wrench (:func:`friction_caps`): the static
ellipse while it sticks, the kinetic ellipse scaled along the holding wrench
when it breaks free, the twist's point on the kinetic ellipse while it
slides. A hinged object has one such limit surface per part.

For the paper's box (0.6 x 1.6 m, 20 kg, mu_s 0.5, mu_k 0.4) the force limits
are world.py's to the bit; its torque limits differ by -9.0e-6 relative, the
error of world.py's 200 x 200 midpoint grid for the mean lever arm (the
closed form here is exact).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import pymunk
from pymunk._chipmunk import lib as _lib  # chipmunk itself: the caps' reads and writes

from testbed.scenario import BoxConfig, box_spec
from testbed.shapes import (
    HingedSpec,
    LShapeSpec,
    MassProperties,
    ObjectSpec,
    Point,
    PolygonSpec,
    RectangleSpec,
    RigidSpec,
    Vertices,
    check_convex_ccw,
    compose_pose,
    distance_integral_m3,
    mass_properties,
    polar_moment_m4,
    polygon_area_m2,
    polygon_centroid_m,
    rectangle_mean_distance_m,
)

__all__ = [
    "OBJECT_COLLISION_TYPE", "HINGED_GROUP", "LimitSurface", "sliding_wrench", "friction_caps",
    "spec_from_box", "FloorFriction", "BuiltObject", "build_object",
    # re-exported from testbed.shapes
    "HingedSpec", "LShapeSpec", "MassProperties", "ObjectSpec", "Point", "PolygonSpec",
    "RectangleSpec", "RigidSpec", "Vertices", "check_convex_ccw", "distance_integral_m3",
    "mass_properties", "polar_moment_m4", "polygon_area_m2", "polygon_centroid_m",
    "rectangle_mean_distance_m",
]

OBJECT_COLLISION_TYPE = 1  # world.py's BOX: the plates sense contacts with this type
HINGED_GROUP = 1_000_000  # shape-filter group of a hinged object's parts (robots use their ids)


# -- the limit surface (pure) ------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class LimitSurface:
    """The ellipsoid's semi-axes, static and kinetic: force [N], torque about the centre of
    friction [N m], and the mean lever arm [m] that relates them (tau = f * arm)."""

    force_static_n: float
    force_kinetic_n: float
    torque_static_nm: float
    torque_kinetic_nm: float
    arm_m: float

    @classmethod
    def uniform(cls, mass_kg: float, mu_static: float, mu_kinetic: float, gravity_mps2: float,
                arm_m: float) -> LimitSurface:
        """f_max = mu m g, tau_max = f_max * arm (uniform pressure), static and kinetic.

        >>> ls = LimitSurface.uniform(20.0, 0.5, 0.4, 9.81, rectangle_mean_distance_m(0.6, 1.6))
        >>> round(ls.force_kinetic_n, 2), round(ls.torque_kinetic_nm, 3)
        (78.48, 35.097)
        """
        f_s, f_k = mu_static * mass_kg * gravity_mps2, mu_kinetic * mass_kg * gravity_mps2
        return cls(f_s, f_k, f_s * arm_m, f_k * arm_m, arm_m)

    def with_arm(self, arm_m: float) -> LimitSurface:
        """The same forces with another lever arm (e.g. a legacy numerical value).

        >>> LimitSurface(10.0, 8.0, 5.0, 4.0, 0.5).with_arm(0.25)
        LimitSurface(force_static_n=10.0, force_kinetic_n=8.0, torque_static_nm=2.5, torque_kinetic_nm=2.0, arm_m=0.25)
        """
        f_s, f_k = self.force_static_n, self.force_kinetic_n
        return LimitSurface(f_s, f_k, f_s * arm_m, f_k * arm_m, arm_m)


def sliding_wrench(ls: LimitSurface, vx_mps: float, vy_mps: float,
                   omega_radps: float) -> tuple[float, float, float]:
    """The kinetic friction wrench on a sliding body, at its centre of friction, in the
    world frame: (f, tau) = -(a^2 v, b^2 omega) / s, s = sqrt(a^2 |v|^2 + b^2 omega^2)
    (the twist is normal to the ellipsoid f^2/a^2 + tau^2/b^2 = 1). Zero twist: zero.

    >>> ls = LimitSurface(98.1, 78.48, 43.87, 35.1, 0.447)
    >>> sliding_wrench(ls, 0.1, 0.0, 0.0)          # pure translation: f = mu_k m g
    (-78.48, -0.0, -0.0)
    >>> fx, fy, tau = sliding_wrench(ls, 0.1, 0.0, 0.5)     # turning costs force
    >>> round(fx, 2), round(tau, 2), round((fx / 78.48) ** 2 + (tau / 35.1) ** 2, 12)
    (-32.04, -32.04, 1.0)
    """
    a, b = ls.force_kinetic_n, ls.torque_kinetic_nm
    s = math.sqrt(a * a * (vx_mps * vx_mps + vy_mps * vy_mps) + (b * omega_radps) ** 2)
    if s == 0.0:
        return 0.0, 0.0, 0.0
    return -a * a * vx_mps / s, -a * a * vy_mps / s, -b * b * omega_radps / s


def friction_caps(ls: LimitSurface, speed_mps: float, omega_radps: float, hold_force_n: float,
                  hold_torque_nm: float, v_stick_mps: float) -> tuple[float, float]:
    """The caps (max force [N], max torque [N m]) of the floor-friction pivot and gear for
    the coming step, from the centre of friction's speed |v|, the spin omega and last
    step's holding wrench magnitudes (the joints' impulses / dt).

    Sliding (|v| or |omega| arm above ``v_stick_mps``): the twist's point on the kinetic
    ellipse, a^2 |v| / s and b^2 |omega| / s. Sticking: the static limits, unless the
    holding wrench left the static ellipse, (f/a_s)^2 + (tau/b_s)^2 > 1: then the box
    breaks free and the caps are that wrench scaled onto the kinetic ellipse.

    >>> ls = LimitSurface(98.1, 78.48, 43.87, 35.1, 0.447)
    >>> friction_caps(ls, 0.0, 0.0, 50.0, 0.0, 0.002)       # holds: static caps
    (98.1, 43.87)
    >>> [round(x, 2) for x in friction_caps(ls, 0.0, 0.0, 99.0, 0.0, 0.002)]   # breaks free
    [78.48, 0.0]
    >>> [round(x, 2) for x in friction_caps(ls, 0.1, 0.5, 0.0, 0.0, 0.002)]   # sliding
    [32.04, 32.04]
    """
    v, w = speed_mps, abs(omega_radps)
    a, b = ls.force_kinetic_n, ls.torque_kinetic_nm
    if v > v_stick_mps or w * ls.arm_m > v_stick_mps:
        s = math.sqrt((a * v) ** 2 + (b * w) ** 2)
        return a * a * v / s, b * b * w / s
    a_s, b_s = ls.force_static_n, ls.torque_static_nm
    if (hold_force_n / a_s) ** 2 + (hold_torque_nm / b_s) ** 2 > 1.0 + 1e-9:
        k = 1.0 / math.sqrt((hold_force_n / a) ** 2 + (hold_torque_nm / b) ** 2)
        return k * hold_force_n, k * hold_torque_nm
    return a_s, b_s


def spec_from_box(box: BoxConfig) -> RectangleSpec:
    """The scenario's ``[box]`` as a spec (:func:`testbed.scenario.box_spec`: casters set
    both floor coefficients)."""
    return box_spec(box)


# -- building into a space -------------------------------------------------------------
class FloorFriction:
    """One body's floor friction: a PivotJoint at its centre of mass (= centre of friction
    at uniform pressure) and a GearJoint to the static body, velocity-only (max_bias = 0),
    their caps set by :meth:`update` from :func:`friction_caps`. ``limits`` may be
    replaced; the caps follow at the next :meth:`update`."""

    def __init__(self, space: pymunk.Space, body: pymunk.Body, limits: LimitSurface,
                 v_stick_mps: float) -> None:
        self.body, self.limits, self.v_stick_mps = body, limits, v_stick_mps
        self.pivot = pymunk.PivotJoint(space.static_body, body, (0, 0), (0, 0))
        self.gear = pymunk.GearJoint(space.static_body, body, 0.0, 1.0)
        for j in (self.pivot, self.gear):
            j.max_bias = 0.0
        self.pivot.max_force, self.gear.max_force = limits.force_static_n, limits.torque_static_nm
        space.add(self.pivot, self.gear)

    def update(self, dt_s: float) -> None:
        """Caps for the coming step, from the twist now and the last step's impulses.

        The chipmunk calls pymunk's properties make, made directly (a few microseconds
        at the drive rate); the speed as ``Vec2d.length`` computes it."""
        body, pivot, gear = self.body._body, self.pivot._constraint, self.gear._constraint
        v = _lib.cpBodyGetVelocity(body)
        f, tau = friction_caps(
            self.limits, math.sqrt(v.x**2 + v.y**2), _lib.cpBodyGetAngularVelocity(body),
            _lib.cpConstraintGetImpulse(pivot) / dt_s, _lib.cpConstraintGetImpulse(gear) / dt_s,
            self.v_stick_mps)
        _lib.cpConstraintSetMaxForce(pivot, f)
        _lib.cpConstraintSetMaxForce(gear, tau)


@dataclass(eq=False)
class BuiltObject:
    """An object in a space: one body per rigid part (the first carries the object's
    frame), its shapes, one :class:`FloorFriction` per body and, if hinged, the pin and
    its optional limit and friction joints. ``centroids_m``: each body's centre of mass
    in its part's spec frame (the body's local origin)."""

    spec: ObjectSpec
    bodies: tuple[pymunk.Body, ...]
    shapes: tuple[pymunk.Poly, ...]
    frictions: tuple[FloorFriction, ...]
    centroids_m: tuple[Point, ...]
    hinge: pymunk.PivotJoint | None = None
    limit: pymunk.RotaryLimitJoint | None = None
    hinge_friction: pymunk.GearJoint | None = None
    mass_properties: tuple[MassProperties, ...] = field(default=())

    @property
    def body(self) -> pymunk.Body:
        return self.bodies[0]

    def update_friction(self, dt_s: float) -> None:
        """Every part's friction caps for the coming step (call at the drive rate)."""
        for f in self.frictions:
            f.update(dt_s)

    def frame_pose(self) -> tuple[float, float, float]:
        """The object frame's pose in the world (x, y [m], angle [rad])."""
        b, (cx, cy) = self.bodies[0], self.centroids_m[0]
        c, s = math.cos(b.angle), math.sin(b.angle)
        return b.position.x - (c * cx - s * cy), b.position.y - (s * cx + c * cy), b.angle

    def hinge_angle_rad(self) -> float:
        """angle_b - angle_a (0 for a rigid object)."""
        return self.bodies[1].angle - self.bodies[0].angle if len(self.bodies) > 1 else 0.0


def _add_rigid(space: pymunk.Space, spec: RigidSpec, frame_pose: tuple[float, float, float],
               collision_type: int, group: int) -> tuple[pymunk.Body, list[pymunk.Poly], MassProperties]:
    props = spec.mass_properties()
    body = pymunk.Body(spec.mass_kg, props.moment_kgm2)
    cx, cy = props.centroid_m
    if cx == 0.0 and cy == 0.0:
        body.position = (frame_pose[0], frame_pose[1])
    else:
        x, y, _ = compose_pose(frame_pose, (cx, cy, 0.0))
        body.position = (x, y)
    body.angle = frame_pose[2]
    if isinstance(spec, RectangleSpec):  # pymunk's own box: world.py's vertices and order
        shapes = [pymunk.Poly.create_box(body, (spec.length_m, spec.width_m))]
    else:
        shapes = [pymunk.Poly(body, [(x - cx, y - cy) for x, y in part]) for part in spec.parts_m()]
    for sh in shapes:
        sh.collision_type = collision_type
        sh.friction = spec.contact_friction
        if group:
            sh.filter = pymunk.ShapeFilter(group=group)
    space.add(body, *shapes)
    return body, shapes, props


def build_object(space: pymunk.Space, spec: ObjectSpec, pose: tuple[float, float, float], *,
                 gravity_mps2: float, v_stick_mps: float,
                 collision_type: int = OBJECT_COLLISION_TYPE) -> BuiltObject:
    """Add ``spec`` to ``space`` with its frame at ``pose`` (x, y [m], angle [rad]), each
    body followed by its floor friction, then the hinge joints; all at rest. Same spec
    and pose into equal spaces: the same bodies, shapes and joints in the same order."""
    rigid_parts: list[tuple[RigidSpec, tuple[float, float, float]]]
    if isinstance(spec, HingedSpec):
        rigid_parts = [(spec.part_a, pose), (spec.part_b, compose_pose(pose, spec.offset_b))]
        group = HINGED_GROUP
    else:
        rigid_parts, group = [(spec, pose)], 0
    bodies, shapes, frictions, cents, props = [], [], [], [], []
    for part, frame in rigid_parts:
        body, sh, mp = _add_rigid(space, part, frame, collision_type, group)
        ls = LimitSurface.uniform(part.mass_kg, part.mu_static, part.mu_kinetic, gravity_mps2,
                                  mp.arm_m)
        frictions.append(FloorFriction(space, body, ls, v_stick_mps))
        bodies.append(body)
        shapes.extend(sh)
        cents.append(mp.centroid_m)
        props.append(mp)
    out = BuiltObject(spec, tuple(bodies), tuple(shapes), tuple(frictions), tuple(cents),
                      mass_properties=tuple(props))
    if isinstance(spec, HingedSpec):
        a, b = bodies
        pin = compose_pose(pose, (*spec.hinge_m, 0.0))[:2]
        out.hinge = pymunk.PivotJoint(a, b, pin)
        space.add(out.hinge)
        if spec.limit_rad is not None:
            out.limit = pymunk.RotaryLimitJoint(a, b, *spec.limit_rad)
            space.add(out.limit)
        if spec.hinge_friction_nm > 0.0:
            out.hinge_friction = pymunk.GearJoint(a, b, 0.0, 1.0)
            out.hinge_friction.max_bias = 0.0
            out.hinge_friction.max_force = spec.hinge_friction_nm
            space.add(out.hinge_friction)
    return out
