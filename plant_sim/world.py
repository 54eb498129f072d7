"""The pymunk world: floor friction, the box, Pioneer-class robots, hinged plates.

Top-down 2-D, no gravity in the plane; gravity only sets normal loads for
friction. One :class:`World` is built from scratch by its constructor (an
exact re-simulation needs a fresh space: pymunk caches contact impulses).

Model, and why:

* The pushed object (the ``[box]`` rectangle, or the scenario's ``[object]``: a
  convex polygon, an L, a hinged pair) and its floor friction, one limit surface
  per body, are built by :mod:`plant_sim.objects`:
  Coulomb friction on an ellipsoidal limit surface, imposed by a PivotJoint
  and a GearJoint to the static body with ``max_bias = 0`` (velocity only)
  whose ``max_force`` caps are re-set at the drive rate: mu_s*m*g while the
  box sticks, mu_k*m*g once it slides (speed above ``v_stick``), the torque
  limits the same times the footprint's mean lever arm; force and torque
  are coupled, so a push off the centre both turns and slides the box, as a
  real one does.
* Robots: the wheels' own speed loop ramps wheel surface speeds toward their
  set points at the acceleration limit (updated at ``drive_rate_hz``); the
  set points are held to the hardware's turn-rate and wheel-speed limits. The
  base is the one place of both (the robot agent sends bounded set points and
  leaves the ramp to it, as ARIA leaves it to ARCOS). The
  tyres are a kinematic "ground" body moving at the wheel speeds, tied to the
  robot by a PivotJoint and a GearJoint with ``max_bias = 0``: the solver
  drives the robot's velocity to the wheels' with at most mu_traction*m*g of
  force (a friction circle: longitudinal and lateral share it, so there is no
  side slip below it) and the matching skid-steer torque. Beyond it the
  wheels slip and the odometry, which counts wheel turns, runs ahead of the
  body. Doing this in the solver, not in Python, keeps stepping near bare
  pymunk speed.
* A force plate on a hinge at each robot's front, limited travel and a weak
  centring spring; it senses the contact impulse with the box along its own
  normal, sampled when the plant publishes it. The robot's body and other robots collide too, so a robot that
  slides off the end of the box hits it with its corner.
* Each base's motor controller has its own watchdog (ARCOS on a Pioneer):
  with no wheel command for ``base_watchdog_s`` of plant time (counted from
  the start too) it zeroes its set points and ramps the wheels down at
  ``base_decel_mps2``, keeping the arc it was on; the next command re-arms
  it. A dead on-board computer then leaves a stopped robot, not a runaway.
  Off unless asked for (``base_watchdog=True``, as the plant node does), so
  a bare World is a bench base with its watchdog disabled.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pymunk
from pymunk._chipmunk import ffi as _ffi  # chipmunk itself, for the plate reading's walk
from pymunk._chipmunk import lib as _lib

from plant_sim.objects import build_object, spec_from_box
from testbed.scenario import BoxConfig, PlantConfig, RobotConfig
from testbed.shapes import BODY_NAMES, ObjectSpec

BOX, ROBOT, PLATE, WALL = 1, 2, 3, 4


def mean_lever_arm_m(length_m: float, width_m: float, n: int = 200) -> float:
    """Mean distance from the centre of a uniformly loaded rectangle.

    >>> round(mean_lever_arm_m(1.0, 1.0), 3)   # a unit square: 0.3826
    0.383
    """
    xs = (np.arange(n) + 0.5) / n - 0.5
    gx, gy = np.meshgrid(xs * length_m, xs * width_m)
    return float(np.mean(np.hypot(gx, gy)))


@dataclass
class RobotState:
    """One robot's drive and sensing state (not physics)."""

    robot_id: int
    body: pymunk.Body
    plate: pymunk.Body
    ground: pymunk.Body
    left_set_mps: float = 0.0
    right_set_mps: float = 0.0
    left_mps: float = 0.0
    right_mps: float = 0.0
    odom: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    odom_v_mps: float = 0.0
    odom_omega_radps: float = 0.0
    last_command_step: int = 0  # the world's step count at the last wheel command
    commanded: bool = False  # any command yet
    base_stopped: bool = False  # the base's watchdog has tripped and not been re-armed


class _PlateImpulse:
    """Sum of a plate's contact impulses with the box along the plate's normal (its
    local +x) [N s], and whether it touches the box, walking chipmunk's arbiters of
    the plate directly: pymunk's ``each_arbiter`` builds an Arbiter and two Shape
    look-ups per contact, most of the cost of a plate reading. The same chipmunk
    calls in the same order (shapes, collision types, total impulse), so the same
    floats as ``sum(|J . n|)`` over ``plate.each_arbiter``."""

    def __init__(self) -> None:
        self._a, self._b = _ffi.new("cpShape *[1]"), _ffi.new("cpShape *[1]")
        self._nx = self._ny = self._total = 0.0
        self._contact = False
        self._callback = _ffi.callback("void(cpBody *, cpArbiter *, void *)", self._each)

    def _each(self, _body: Any, arb: Any, _data: Any) -> None:
        _lib.cpArbiterGetShapes(arb, self._a, self._b)
        if (_lib.cpShapeGetCollisionType(self._a[0]) == BOX
                or _lib.cpShapeGetCollisionType(self._b[0]) == BOX):
            j = _lib.cpArbiterTotalImpulse(arb)
            self._total += abs(j.x * self._nx + j.y * self._ny)
            self._contact = True

    def __call__(self, plate: pymunk.Body) -> tuple[float, bool]:
        body = plate._body
        n = _lib.cpBodyGetRotation(body)  # plate.rotation_vector without its Vec2d
        self._nx, self._ny, self._total, self._contact = n.x, n.y, 0.0, False
        _lib.cpBodyEachArbiter(body, self._callback, _ffi.NULL)
        return self._total, self._contact


@dataclass(frozen=True, slots=True)
class WatchdogChange:
    """A base's watchdog tripped (``stopped``) or a command re-armed it."""

    robot_id: int
    stopped: bool
    quiet_s: float  # plant time without a command when it tripped; 0.0 on resume
    commanded: bool  # False: it tripped with no command since the start


def motor_torque_nm(cmd_nm: float, speed_mps: float, torque_max_nm: float,
                    no_load_mps: float) -> float:
    """A torque-controlled motor on a wheel (one side of a base), surface speed ``speed_mps``:
    the command within +-tau_max, and while it drives the motion on, at most
    tau_max (1 - |v| / v_0) (back EMF: a DC motor's torque falls linearly to 0 at its
    no-load speed v_0); braking is not limited by speed.

    >>> motor_torque_nm(4.0, 0.35, 4.0, 0.7), motor_torque_nm(-4.0, 0.35, 4.0, 0.7)
    (2.0, -4.0)
    >>> motor_torque_nm(9.0, 0.8, 4.0, 0.7)   # beyond no-load speed: no forward torque
    0.0
    """
    tau = max(-torque_max_nm, min(torque_max_nm, cmd_nm))
    if tau * speed_mps > 0.0:
        cap = torque_max_nm * max(0.0, 1.0 - abs(speed_mps) / no_load_mps)
        tau = math.copysign(min(abs(tau), cap), tau)
    return tau


class _TorqueDrive:
    """One robot's torque-mode state and joints (built on its first torque command).

    The motors' wrench is applied in the robot body's velocity update, every physics
    step (chipmunk clears forces after each one) at the body's current speed and
    heading: X = (tau_L + tau_R) / rho along the heading at the centre, within
    +-mu_traction m g, and N = (tau_R - tau_L) b / (2 rho) within that times b / 2,
    the speed loop's traction and skid-steer limits.
    """

    def __init__(self, world: World, rs: RobotState) -> None:
        r = world.robot_cfg
        self.left_nm = self.right_nm = 0.0
        self.step = -1  # the world's step at the last torque command
        self.active = False
        # the speed loop's joints: the ground body's pivot and gear to this robot
        self.speed_joints = [c for c in rs.ground.constraints if c.b is rs.body]
        self.traction_n = r.mu_traction * (r.mass_kg + r.plate_mass_kg) * world.cfg.gravity_mps2
        self.speed_limits = [c.max_force for c in self.speed_joints]
        long = 1e3  # the groove is re-centred on the robot at every drive update
        self.groove = pymunk.GrooveJoint(rs.ground, rs.body, (-long, 0.0), (long, 0.0), (0.0, 0.0))
        self.yaw = pymunk.GearJoint(world.space.static_body, rs.body, 0.0, 1.0)
        for j in (self.groove, self.yaw):
            j.max_bias, j.max_force = 0.0, 0.0
        world.space.add(self.groove, self.yaw)
        self._skid_nm = r.skid_torque_nm
        self._rho, self._b, self._tmax = r.wheel_radius_m, r.track_m, r.wheel_torque_max_nm
        self._v0 = r.motor_no_load_mps or r.v_max_mps
        rs.body.velocity_func = self._update_velocity

    def use(self, on: bool) -> None:
        """Torque mode's joints on (speed loop's off), or back."""
        if on == self.active:
            return
        self.active = on
        for j, limit in zip(self.speed_joints, self.speed_limits):
            j.max_force = 0.0 if on else limit
        self.groove.max_force = self.traction_n if on else 0.0
        self.yaw.max_force = self._skid_nm if on else 0.0

    def wrench(self, body: pymunk.Body) -> tuple[float, float]:
        """(X [N], N [N m]) the motors give at the body's current motion."""
        v = body.velocity.dot(body.rotation_vector)
        half = 0.5 * self._b * body.angular_velocity
        tl = motor_torque_nm(self.left_nm, v - half, self._tmax, self._v0)
        tr = motor_torque_nm(self.right_nm, v + half, self._tmax, self._v0)
        x = max(-self.traction_n, min(self.traction_n, (tl + tr) / self._rho))
        n_lim = self.traction_n * 0.5 * self._b
        return x, max(-n_lim, min(n_lim, (tr - tl) * self._b / (2.0 * self._rho)))

    def _update_velocity(self, body: pymunk.Body, gravity: tuple[float, float], damping: float,
                         dt: float) -> None:
        if self.active:
            x, n = self.wrench(body)
            body.apply_force_at_local_point((x, 0.0), (0.0, 0.0))
            body.torque += n
        pymunk.Body.update_velocity(body, gravity, damping, dt)


class World:
    """Box, robots and plates in a fresh pymunk space, stepped at fixed dt."""

    def __init__(self, box: BoxConfig, robot: RobotConfig, plant: PlantConfig,
                 box_pose: tuple[float, float, float],
                 robot_poses: list[tuple[float, float, float]], base_watchdog: bool = False,
                 obj: ObjectSpec | None = None) -> None:
        """``base_watchdog``: the bases stop on their own when commands stop (see above);
        ``robot.base_watchdog_s <= 0`` also turns it off (ARCOS: a watchdog of 0 disables).
        ``obj``: the pushed object (the scenario's ``[object]``) with its frame at
        ``box_pose``; None: the ``[box]`` rectangle, built exactly as before objects came."""
        self.box_cfg, self.robot_cfg, self.cfg = box, robot, plant
        self.dt_s = 1.0 / plant.rate_hz
        self.time_s = 0.0
        self.space = pymunk.Space()
        self.space.gravity = (0.0, 0.0)
        self.space.iterations = plant.iterations
        g = plant.gravity_mps2
        # -- the box and its floor friction (plant_sim.objects)
        self.obj = build_object(self.space, spec_from_box(box) if obj is None else obj, box_pose,
                                gravity_mps2=g, v_stick_mps=plant.v_stick_mps, collision_type=BOX)
        self.box = self.obj.body
        fr = self.obj.frictions[0]
        if obj is None:
            # world.py's 200 x 200 grid arm, 9.0e-6 below the exact one: the paper's logs unchanged
            fr.limits = fr.limits.with_arm(mean_lever_arm_m(box.length_m, box.width_m))
        ls = fr.limits  # a hinged object's part a; every part's are in self.obj.frictions
        self.box_force_static_n, self.box_force_kinetic_n = ls.force_static_n, ls.force_kinetic_n
        self.box_torque_static_nm, self.box_torque_kinetic_nm = ls.torque_static_nm, ls.torque_kinetic_nm
        self.box_arm_m = ls.arm_m
        # -- robots with plates
        self.robots: list[RobotState] = []
        for i, pose in enumerate(robot_poses, start=1):
            self.robots.append(self._add_robot(i, pose))
        self.drive_every = max(1, round(plant.rate_hz / plant.drive_rate_hz))
        self.steps = 0
        # in whole plant steps: float time sums drift, and trips must replay exactly
        self.watchdog_steps: int | None = None
        if base_watchdog and robot.base_watchdog_s > 0:
            if robot.base_decel_mps2 <= 0:
                raise ValueError(f"robot.base_decel_mps2: expected > 0, got {robot.base_decel_mps2}")
            self.watchdog_steps = max(1, math.ceil(robot.base_watchdog_s * plant.rate_hz - 1e-9))
        self._watchdog_changes: list[WatchdogChange] = []
        if plant.walls:
            self._add_walls(plant.walls)
        self._set_box_limits()

    def _add_robot(self, robot_id: int, pose: tuple[float, float, float]) -> RobotState:
        r = self.robot_cfg
        body = pymunk.Body(r.mass_kg, pymunk.moment_for_box(r.mass_kg, (r.length_m, r.width_m)))
        body.position = pose[:2]
        body.angle = pose[2]
        shape = pymunk.Poly.create_box(body, (r.length_m, r.width_m))
        shape.collision_type = ROBOT
        shape.friction = 0.5
        shape.filter = pymunk.ShapeFilter(group=robot_id)
        # plate: its centre one half-depth ahead of the hinge at the robot's front
        hinge_local = (r.length_m / 2 + r.plate_gap_m, 0.0)
        plate = pymunk.Body(r.plate_mass_kg,
                            pymunk.moment_for_box(r.plate_mass_kg, (r.plate_depth_m, r.plate_width_m)))
        c, s = math.cos(pose[2]), math.sin(pose[2])
        px = hinge_local[0] + r.plate_depth_m / 2
        plate.position = (pose[0] + c * px, pose[1] + s * px)
        plate.angle = pose[2]
        pshape = pymunk.Poly.create_box(plate, (r.plate_depth_m, r.plate_width_m))
        pshape.collision_type = PLATE
        pshape.friction = self.box_cfg.contact_friction
        pshape.filter = pymunk.ShapeFilter(group=robot_id)
        hinge = pymunk.PivotJoint(body, plate, hinge_local, (-r.plate_depth_m / 2, 0.0))
        limit = pymunk.RotaryLimitJoint(body, plate, -r.plate_travel_rad, r.plate_travel_rad)
        spring = pymunk.DampedRotarySpring(body, plate, 0.0, 2.0, 0.5)
        ground = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        ground.position = body.position
        m = r.mass_kg + r.plate_mass_kg
        traction = pymunk.PivotJoint(ground, body, (0, 0), (0, 0))
        traction.max_force = r.mu_traction * m * self.cfg.gravity_mps2
        steer = pymunk.GearJoint(ground, body, 0.0, 1.0)
        steer.max_force = traction.max_force * r.track_m / 2  # skid-steer torque limit
        for j in (traction, steer):
            j.max_bias = 0.0
        self.space.add(body, shape, plate, pshape, hinge, limit, spring, ground, traction, steer)
        rs = RobotState(robot_id, body, plate, ground)
        rs.odom = [pose[0], pose[1], pose[2]]
        return rs

    def _add_walls(self, walls: tuple[float, ...]) -> None:
        x0, y0, x1, y1 = walls
        pts = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
        for a, b in zip(pts, pts[1:] + pts[:1]):
            seg = pymunk.Segment(self.space.static_body, a, b, 0.05)
            seg.collision_type = WALL
            seg.friction = 0.5
            self.space.add(seg)

    def plate_force(self, rs: RobotState) -> tuple[float, bool]:
        """Force along the plate's normal from its contact with the box, last step [N]."""
        walk = self.__dict__.get("_plate_walk")
        if walk is None:
            walk = self.__dict__["_plate_walk"] = _PlateImpulse()
        impulse, contact = walk(rs.plate)
        return impulse / self.dt_s, contact

    def body_force(self, rs: RobotState) -> float:
        """Force on the box from the robot's body (not its plate), last step [N]: what the
        plate cannot sense. Truth for analysis (a body corner reaches the face when the
        robot turns past about 0.2 rad with the hinge 2 cm ahead of the bumper)."""
        total = 0.0

        def each(arb: pymunk.Arbiter) -> None:
            nonlocal total
            if any(sh.collision_type == BOX for sh in arb.shapes):
                total += arb.total_impulse.length

        rs.body.each_arbiter(each)
        return total / self.dt_s

    # -- stepping --------------------------------------------------------
    def _set_box_limits(self) -> None:
        """Friction caps for the coming step, on the limit surface
        (:func:`plant_sim.objects.friction_caps`)."""
        self.obj.update_friction(self.dt_s)

    def set_wheels(self, robot_id: int, left_mps: float, right_mps: float) -> None:
        """A wheel command from the robot's computer: new set points; re-arms its watchdog.

        The hardware's limits are applied here and nowhere else (the robot agent bounds by
        the controller's): the turn rate to ``omega_max_radps`` (keeping the mean speed),
        then each wheel to ``v_max_mps``; :meth:`_drive` ramps at ``accel_max_mps2``.
        """
        rs = self.robots[robot_id - 1]
        r = self.robot_cfg
        if abs(right_mps - left_mps) > r.omega_max_radps * r.track_m:
            v, half = 0.5 * (left_mps + right_mps), 0.5 * r.track_m * r.omega_max_radps
            half = math.copysign(half, right_mps - left_mps)
            left_mps, right_mps = v - half, v + half
        vmax = r.v_max_mps
        rs.left_set_mps = max(-vmax, min(vmax, left_mps))
        rs.right_set_mps = max(-vmax, min(vmax, right_mps))
        rs.last_command_step, rs.commanded = self.steps, True
        td = self.__dict__.get("_torque_drives", {}).get(rs.robot_id)
        if td is not None:  # the last command is a speed one, even within one step
            td.step = -1
        if rs.base_stopped:
            rs.base_stopped = False
            self._watchdog_changes.append(WatchdogChange(robot_id, False, 0.0, True))

    def take_watchdog_changes(self) -> list[WatchdogChange]:
        """Trips and re-arms since the last call, in order."""
        out, self._watchdog_changes = self._watchdog_changes, []
        return out

    def _watch_bases(self, limit_steps: int) -> None:
        for rs in self.robots:
            quiet = self.steps - rs.last_command_step
            if not rs.base_stopped and quiet >= limit_steps:
                rs.base_stopped = True
                rs.left_set_mps = rs.right_set_mps = 0.0
                self._watchdog_changes.append(
                    WatchdogChange(rs.robot_id, True, quiet * self.dt_s, rs.commanded))

    def _drive(self, rs: RobotState, dt: float) -> None:
        """Ramp the wheels and move the ground body for the next ``dt`` seconds."""
        r = self.robot_cfg
        if r.command == "torque" and self._torque_drive(rs):
            pass  # torque mode: the wheels turn with the body; its motors push it (below)
        elif rs.base_stopped:
            # both wheels scale down together, the faster at base_decel: the robot stops on
            # its arc instead of spinning on one wheel once the slower one reaches zero
            fastest = max(abs(rs.left_mps), abs(rs.right_mps))
            k = max(0.0, 1.0 - r.base_decel_mps2 * dt / fastest) if fastest > 0.0 else 0.0
            rs.left_mps *= k
            rs.right_mps *= k
        else:
            dv = r.accel_max_mps2 * dt
            rs.left_mps += max(-dv, min(dv, rs.left_set_mps - rs.left_mps))
            rs.right_mps += max(-dv, min(dv, rs.right_set_mps - rs.right_mps))
        v_w = 0.5 * (rs.left_mps + rs.right_mps)
        w_w = (rs.right_mps - rs.left_mps) / r.track_m
        # the heading at mid-interval: the wheels push along where the robot will point
        # (chipmunk's getters and setters that pymunk's properties wrap, called directly)
        th = _lib.cpBodyGetAngle(rs.body._body) + 0.5 * w_w * dt
        ground = rs.ground._body
        _lib.cpBodySetVelocity(ground, (v_w * math.cos(th), v_w * math.sin(th)))
        _lib.cpBodySetAngularVelocity(ground, w_w)
        # odometry counts wheel turns: it drifts with scale error and gyro-like bias
        v_o = v_w * (1.0 + r.odom_scale_error)
        w_o = w_w * (1.0 + r.odom_scale_error) + r.odom_omega_bias_radps
        tho = rs.odom[2] + 0.5 * w_o * dt
        rs.odom[0] += v_o * math.cos(tho) * dt
        rs.odom[1] += v_o * math.sin(tho) * dt
        rs.odom[2] = math.remainder(rs.odom[2] + w_o * dt, 2 * math.pi)
        rs.odom_v_mps, rs.odom_omega_radps = v_o, w_o

    # -- torque mode (robot.command = "torque") ------------------------------
    def set_wheel_torques(self, robot_id: int, left_nm: float, right_nm: float) -> None:
        """A torque command (per side, N m) from the robot's computer: clipped to the
        motors' ``robot.wheel_torque_max_nm``, held until the next; re-arms the watchdog.
        A speed-driven base (``robot.command = "speed"``) has no torque input: ignored."""
        if self.robot_cfg.command != "torque":
            return
        rs = self.robots[robot_id - 1]
        tmax = self.robot_cfg.wheel_torque_max_nm
        td = self._torque_state(rs)
        td.left_nm, td.right_nm = max(-tmax, min(tmax, left_nm)), max(-tmax, min(tmax, right_nm))
        rs.last_command_step, rs.commanded = self.steps, True
        td.step = self.steps
        if rs.base_stopped:
            rs.base_stopped = False
            self._watchdog_changes.append(WatchdogChange(robot_id, False, 0.0, True))

    def _torque_state(self, rs: RobotState) -> _TorqueDrive:
        drives: dict[int, _TorqueDrive] = self.__dict__.setdefault("_torque_drives", {})
        td = drives.get(rs.robot_id)
        if td is None:
            td = drives[rs.robot_id] = _TorqueDrive(self, rs)
        return td

    def _torque_drive(self, rs: RobotState) -> bool:
        """Torque mode's part of :meth:`_drive`: True while the motors drive the robot.

        Then the ground body is put on the robot, moving with its own along-heading speed
        and turn rate, and tied to it by a groove along the heading: the tyres stop side
        slip (up to mu_traction m g) and leave the motors' force X alone; a Coulomb yaw
        friction (``robot.skid_torque_nm``) stands for skid steering. The wheel speeds,
        and so the odometry, are the body's. False in speed mode, and once the watchdog
        has tripped, or while the last command was a speed one (:meth:`set_wheels`, what
        the robot agent sends when its own watchdog trips): the speed loop's joints
        come back and ramp the wheels from the body's speed to the set points.
        """
        if self.robot_cfg.command != "torque":
            return False
        td = self._torque_state(rs)
        torque = not rs.base_stopped and td.step == rs.last_command_step
        td.use(torque)
        if not torque:
            td.left_nm = td.right_nm = 0.0
            return False
        b = rs.body
        rot = b.rotation_vector
        v = b.velocity.dot(rot)
        half = 0.5 * self.robot_cfg.track_m * b.angular_velocity
        rs.left_mps, rs.right_mps = v - half, v + half
        rs.ground.position, rs.ground.angle = b.position, b.angle
        return True

    def step(self) -> None:
        if self.steps % self.drive_every == 0:
            self._set_box_limits()
            if self.watchdog_steps is not None:  # checked in the base's own control cycle
                self._watch_bases(self.watchdog_steps)
            dt = self.dt_s * self.drive_every
            for rs in self.robots:
                self._drive(rs, dt)
        self._step_space()
        self.steps += 1
        self.time_s += self.dt_s

    def _step_space(self) -> None:
        """``space.step(dt_s)``, without pymunk's Python bookkeeping around chipmunk's step
        when there is none to do (nothing to add, remove, check or call back; this world
        has no collision handlers, so nothing can be scheduled during the step): the
        same chipmunk call, a few microseconds less on each of ~240 steps per second."""
        sp = self.space
        if (sp.threaded or sp._handlers or sp._bodies_to_check or sp._add_later
                or sp._remove_later or sp._post_step_callbacks):
            sp.step(self.dt_s)
            return
        sp._locked = True
        try:
            _lib.cpSpaceStep(sp._space, self.dt_s)
            sp._removed_shapes.clear()
        finally:
            sp._locked = False

    # -- reading -----------------------------------------------------------
    def plate_angle_rad(self, rs: RobotState) -> float:
        angle = _lib.cpBodyGetAngle  # what pymunk's Body.angle returns, without its wrapper
        return math.remainder(angle(rs.plate._body) - angle(rs.body._body), 2 * math.pi)

    def lateral_speed_mps(self, robot_id: int) -> float:
        b = self.robots[robot_id - 1].body
        return float(b.velocity.dot(b.rotation_vector.perpendicular()))

    def bodies(self) -> list[tuple[str, pymunk.Body]]:
        """Every body by its truth name: the object's (``box``, and ``box_b`` for a hinged
        object's part b: :data:`testbed.shapes.BODY_NAMES`), then ``robot_<id>``."""
        named: list[tuple[str, pymunk.Body]] | None = self.__dict__.get("_named")
        if named is None:  # built once: the bodies stay for the world's life
            named = self.__dict__["_named"] = (
                [*zip(BODY_NAMES, self.obj.bodies)]
                + [(f"robot_{rs.robot_id}", rs.body) for rs in self.robots])
        return list(named)
