"""Where the robots start: ``[placement]`` of a scenario, for any object and N robots.

* ``"optimised"``: on the contacts :func:`control.setpoints.plan_setpoints` chooses (torque
  authority both ways, traction, corner margins; its module docstring has the problem).
  The object it plans on is the convex hull of the footprint at hinge angle 0 in the
  object frame, pushable only on the hull's faces that are the object's own sides
  (:func:`testbed.shapes.solid_hull_faces`: not the gap across an L's inside corner) and
  face the push. Asked for: the object's kinetic floor friction (sum of mu_k m g over its
  parts) along ``direction_rad`` in {O}, and eq. (3a)'s turning torque at the path's
  tightest arc plus ``torque_margin_nm``; each robot's traction is the plant's,
  mu_traction (m + m_plate) g. If the torque asked is beyond reach, the best plan is used
  (the start is still the steadiest push the optimiser found). Each robot starts on its
  contact backed off by the plate standoff plus 1 cm, as the paper's start.
* ``"explicit"``: the ``[[robot_start]]`` poses, in the object frame or the world's.
* ``"scattered"``: seeded by the trial's seed: each robot's centre ``min_m`` to ``max_m``
  from the object's footprint, ``clearance_m`` between robots' bounding circles, inside
  the walls, heading uniform; for the approach task (issue 13, item 4).

The plan is a pure function of the scenario's object, robot and placement tables and
the path, cached per process (the plant and, later, the controller ask for the same one).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from control.formation import Formation, formation_from_poses, to_push_frame
from control.geometry import wrap_angle
from control.setpoints import (
    ConvexObject,
    InfeasiblePushError,
    PushDemand,
    SetpointParams,
    SetpointPlan,
    blocked_by,
    demand_for_path,
    plan_setpoints,
    replan,
)
from testbed.config import ConfigError
from testbed.impair import stable_seed
from testbed.scenario import MarineConfig, PathConfig, PlacementConfig, RobotConfig, Scenario
from testbed.shapes import (
    ObjectSpec,
    Pose,
    body_shapes,
    compose_pose,
    convex_hull,
    distance_to_parts_m,
    object_masses,
    object_parts_m,
    object_pose,
    rigid_parts,
    solid_hull_faces,
)

START_GAP_M = 0.01  # plate to face at the start: "nearly touching", as the paper's placement


def standoff_m(robot: RobotConfig) -> float:
    """Face to robot centre with the plate flat on the face [m]."""
    return robot.length_m / 2 + robot.plate_gap_m + robot.plate_depth_m


def traction_n(robot: RobotConfig, gravity_mps2: float) -> float:
    """The most one robot's wheels push with: the plant's traction limit [N]."""
    return robot.mu_traction * (robot.mass_kg + robot.plate_mass_kg) * gravity_mps2


def pushable_object(spec: ObjectSpec, direction_rad: float) -> ConvexObject:
    """The footprint's convex hull in {O}, pushable on its solid faces that face the push."""
    parts = object_parts_m(spec)
    hull = convex_hull([p for part in parts for p in part])
    ex, ey = math.cos(direction_rad), math.sin(direction_rad)
    obj = ConvexObject(hull)
    faces = tuple(k for k in solid_hull_faces(parts, hull)
                  if obj.face(k).normal[0] * ex + obj.face(k).normal[1] * ey >= -1e-9)
    if not faces:
        raise ConfigError(f"placement.direction_rad: no side of the object faces a push along "
                          f"{direction_rad!r} rad")
    return ConvexObject(hull, faces)


def max_curvature_1pm(path: PathConfig) -> float:
    """The tightest arc of the path [1/m] (0 for lines and polylines)."""
    return max((1.0 / sg.radius_m for sg in path.segments if sg.kind == "arc"), default=0.0)


@dataclass(frozen=True, slots=True)
class PushProblem:
    """What :func:`control.setpoints.plan_setpoints` is asked for a scenario: the object in
    {O}, the demand, each robot's traction [N] (robot id k + 1 at index k) and the
    geometry; :func:`control.setpoints.replan` takes the same four and the survivors."""

    obj: ConvexObject
    demand: PushDemand
    traction_n: tuple[float, ...]
    params: SetpointParams


@lru_cache(maxsize=32)
def _problem(spec: ObjectSpec, robot: RobotConfig, robots: int, placement: PlacementConfig,
             kappa_1pm: float, gravity_mps2: float) -> PushProblem:
    obj = pushable_object(spec, placement.direction_rad)
    parts = [rs for rs, _ in rigid_parts(spec)]
    mass = math.fsum(rs.mass_kg for rs in parts)
    mu_k = math.fsum(rs.mu_kinetic * rs.mass_kg for rs in parts) / mass
    demand = demand_for_path(obj, mass, mu_k, kappa_1pm, torque_margin_nm=placement.torque_margin_nm,
                             gravity_mps2=gravity_mps2, direction_rad=placement.direction_rad)
    margin = placement.corner_margin_m
    if margin and margin < robot.plate_width_m / 2:
        raise ConfigError(f"placement.corner_margin_m: expected 0 or at least half the plate "
                          f"width ({robot.plate_width_m / 2} m), got {margin!r}")
    params = SetpointParams(plate_width_m=robot.plate_width_m, robot_width_m=robot.width_m,
                            standoff_m=standoff_m(robot) + START_GAP_M,
                            corner_margin_m=margin or None)
    return PushProblem(obj, demand, (traction_n(robot, gravity_mps2),) * robots, params)


def push_problem(sc: Scenario) -> PushProblem:
    """The scenario's set-point problem (module docstring), cached."""
    return _problem(sc.object_spec, sc.robot, sc.robots, sc.placement, max_curvature_1pm(sc.path),
                    sc.plant.gravity_mps2)


@lru_cache(maxsize=32)
def _plan(pp: PushProblem) -> SetpointPlan:
    try:
        return plan_setpoints(pp.obj, pp.demand, pp.traction_n, pp.params)
    except InfeasiblePushError as exc:
        if exc.best_plan is not None:
            return exc.best_plan
        raise ConfigError(f"placement: {exc}") from None


def plan_for(sc: Scenario) -> SetpointPlan:
    """The optimiser's contacts and robot poses in {O} for the scenario (robot id k + 1 is
    ``plan.robots[j] == k``'s pose ``plan.robot_poses[3 j: 3 j + 3]``)."""
    return _plan(push_problem(sc))


def formation_for(sc: Scenario) -> Formation:
    """Where the controller's cluster pushes (:class:`control.formation.Formation`), robot
    ids in order: the paper's two on the rear face at ``controller.c_d`` ({P} = {O}, the
    laws exactly as before); the optimiser's contacts (``"optimised"``, and
    ``"scattered"`` once the robots have reached them); the ``[[robot_start]]`` poses in
    {O} (``"explicit"``), each plate pushing along its robot's heading. {P}'s origin is
    the object's mass centre (both parts', for a hinged object)."""
    mode, n = sc.placement.mode, sc.robots
    if sc.plant.kind == "marine":  # the boats' start, abreast on the stern, fenders along +x
        return _formation(sc, boat_offsets(sc.marine, n), [0.0] * n)
    if mode == "paper":
        return Formation((0.0,) * n)
    direction = sc.placement.direction_rad
    if mode == "explicit":
        if sc.placement.frame != "object":
            raise ConfigError("placement.frame: the controller's formation is the start in the "
                              f"object frame; expected \"object\", got {sc.placement.frame!r}")
        local = [(p.x_m, p.y_m, p.heading_rad) for p in sc.robot_start]
        normals = [wrap_angle(h - direction) for _, _, h in local]
    else:
        planned = contact_poses(sc)
        local = [pose for pose, _ in planned]
        normals = [wrap_angle(n - direction) for _, n in planned]
    return _formation(sc, local, normals)


def boat_offsets(cfg: MarineConfig, n: int) -> list[Pose]:
    """The boats' start in the barge's frame (origin at its CG): abreast behind its stern,
    fenders 1 cm off it, ``boat_spacing_m`` apart, robot 1 on the right; each pose is a
    boat's CG (the marine world's body origin and the tracker's point).

    >>> [tuple(round(v, 4) for v in p) for p in boat_offsets(MarineConfig(), 2)]
    [(-1.8315, -0.2, 0.0), (-1.8315, 0.2, 0.0)]
    """
    b, s = cfg.boat, cfg.barge
    # the stern lies L/2 behind the barge's CO, which lies xg behind its CG
    x_co = -(s.length_m / 2 + s.xg_m + b.fender.depth_m + b.length_m / 2 + 0.01)
    return [(x_co + b.xg_m, (i - (n - 1) / 2) * cfg.boat_spacing_m, 0.0) for i in range(n)]


def replanned_contacts(sc: Scenario, robots: Sequence[int],
                       lost_poses_obj: Sequence[Pose] = ()) -> list[tuple[Pose, float]]:
    """:func:`contact_poses` of the plan :func:`control.setpoints.replan` gives the robots
    ``robots`` (ids, in order): the start's problem for a robot set that lost members,
    kept clear of the stretches of the faces the lost robots' bodies block
    (:func:`control.setpoints.blocked_by` of their last poses in {O}, with their width and
    plate standoff: a body whose plate front is within two approach radii of a face, the
    room the task's approach keeps from an obstacle, :func:`control.task.task_start`). A torque
    demand beyond their reach takes the best plan; no plan at all raises
    :class:`control.setpoints.InfeasiblePushError`."""
    pp = push_problem(sc)
    blocked = blocked_by(pp.obj, lost_poses_obj, sc.robot.width_m, standoff_m(sc.robot),
                         within_m=2.0 * sc.controller.task.approach.robot_radius_m)
    try:
        plan = replan(pp.obj, pp.demand, pp.traction_n, [i - 1 for i in robots], pp.params,
                      blocked=blocked)
    except InfeasiblePushError as exc:
        if exc.best_plan is None:
            raise
        plan = exc.best_plan
    return contact_poses(sc, plan, robots)


def formation_of(sc: Scenario, planned: Sequence[tuple[Pose, float]]) -> Formation:
    """The formation of planned contacts (:func:`contact_poses`, :func:`replanned_contacts`)."""
    return _formation(sc, [pose for pose, _ in planned],
                      [wrap_angle(n - sc.placement.direction_rad) for _, n in planned])


def object_com_m(sc: Scenario) -> tuple[float, float]:
    """The object's mass centre in {O} at hinge angle 0 [m]: what the controller steers
    (:func:`testbed.shapes.object_pose`), the origin of its push frame {P}."""
    x, y, _ = object_pose([b.com_pose for b in body_shapes(sc.object_spec)],
                          object_masses(sc.object_spec))
    return x, y


def origin_pose(sc: Scenario, com_world: Pose) -> Pose:
    """{O}'s pose in the world from the object's mass-centre pose (what the controller
    estimates; :func:`object_com_m`, at hinge angle 0)."""
    cx, cy = object_com_m(sc)
    return compose_pose(com_world, (-cx, -cy, 0.0))


def _formation(sc: Scenario, local: list[Pose], normals: list[float]) -> Formation:
    direction = sc.placement.direction_rad
    cx, cy = object_com_m(sc)
    poses_p = [v for x, y, h in local for v in to_push_frame(x - cx, y - cy, h, direction)]
    try:
        return formation_from_poses(np.array(poses_p), tuple(normals), direction)
    except ValueError as exc:
        raise ConfigError(f"placement: {exc}") from None


def _scattered(sc: Scenario, box_pose: Pose) -> list[Pose]:
    pl, r = sc.placement, sc.robot
    parts = [tuple((x, y) for x, y, _ in (compose_pose(box_pose, (px, py, 0.0)) for px, py in part))
             for part in object_parts_m(sc.object_spec)]
    radius = math.hypot(standoff_m(r), r.width_m / 2)  # the robot with its plate, any heading
    xs = [x for part in parts for x, _ in part]
    ys = [y for part in parts for _, y in part]
    lo_x, hi_x, lo_y, hi_y = min(xs) - pl.max_m, max(xs) + pl.max_m, min(ys) - pl.max_m, max(ys) + pl.max_m
    if sc.plant.walls:
        x0, y0, x1, y1 = sc.plant.walls
        m = radius + 0.1
        lo_x, hi_x, lo_y, hi_y = max(lo_x, x0 + m), min(hi_x, x1 - m), max(lo_y, y0 + m), min(hi_y, y1 - m)
    rng = stable_seed(sc.run.seed, "placement")
    poses: list[Pose] = []
    for rid in sc.robot_ids:
        for _ in range(20_000):
            x, y = float(rng.uniform(lo_x, hi_x)), float(rng.uniform(lo_y, hi_y))
            d = distance_to_parts_m((x, y), parts)
            if not (pl.min_m <= d <= pl.max_m and d >= radius + pl.clearance_m):
                continue  # (and never on the object, whatever min_m)
            if all(math.hypot(x - p[0], y - p[1]) >= 2 * radius + pl.clearance_m for p in poses):
                poses.append((x, y, float(rng.uniform(-math.pi, math.pi))))
                break
        else:
            raise ConfigError(f"placement: no room to scatter robot_{rid} {pl.min_m}-{pl.max_m} m "
                              f"from the object, {pl.clearance_m} m from the others"
                              + (" within plant.walls" if sc.plant.walls else ""))
    return poses


def contact_poses(sc: Scenario, plan: SetpointPlan | None = None,
                  ids: Sequence[int] | None = None) -> list[tuple[Pose, float]]:
    """Each robot's pose in {O} at its planned contact, plate just off the face, and its
    face's inward normal [rad in {O}], robot ids in order (``"optimised"``). Heading
    ``"normal"``: the plan's poses, square to the face; ``"push"``: heading along the
    push, the plate hinged flat on the face (hinge one plate depth plus the start gap off
    the contact, the robot's centre half its length plus the hinge gap behind it).
    ``plan``/``ids``: another plan (a re-plan) and the robot ids it places."""
    plan = plan_for(sc) if plan is None else plan
    pl, r = sc.placement, sc.robot
    ex, ey = math.cos(pl.direction_rad), math.sin(pl.direction_rad)
    by_id: dict[int, tuple[Pose, float]] = {}
    for j, k in enumerate(plan.robots):
        ct = plan.contacts[j]
        if pl.heading == "normal":
            x, y, h = (float(v) for v in plan.robot_poses[3 * j:3 * j + 3])
        else:
            nx, ny = math.cos(ct.normal_rad), math.sin(ct.normal_rad)
            back = r.plate_depth_m + START_GAP_M
            reach = r.length_m / 2 + r.plate_gap_m
            x = ct.point_m[0] - back * nx - reach * ex
            y = ct.point_m[1] - back * ny - reach * ey
            h = pl.direction_rad
        by_id[k + 1] = ((x, y, h), ct.normal_rad)
    return [by_id[i] for i in (sc.robot_ids if ids is None else ids)]


def start_poses(sc: Scenario, box_pose: Pose) -> list[Pose]:
    """World start poses of robots 1..N for the object frame at ``box_pose``."""
    mode = sc.placement.mode
    if mode == "optimised":
        return [compose_pose(box_pose, pose) for pose, _ in contact_poses(sc)]
    if mode == "explicit":
        given = [(p.x_m, p.y_m, p.heading_rad) for p in sc.robot_start]
        if sc.placement.frame == "world":
            return given
        return [compose_pose(box_pose, p) for p in given]
    if mode == "scattered":
        return _scattered(sc, box_pose)
    raise ConfigError(f"placement.mode: {mode!r} is placed by testbed.scenario.robot_start_poses")
