"""The plant node: steps the world at a fixed rate, publishes what sensors see."""

from __future__ import annotations

import math
from typing import Any

from pymunk._chipmunk import lib as _lib

from plant_sim.marine import MarineWorld, boat_start_poses
from plant_sim.world import WatchdogChange, World
from testbed import keys
from testbed.messages import (
    BodyState,
    Odometry,
    PlateForce,
    RunEvent,
    TruthState,
    WheelCommand,
    WheelTorqueCommand,
    WrenchCommand,
)
from testbed.node import Node, Out, Timer, period_ns
from testbed.scenario import Scenario, robot_start_poses


class PlantNode(Node):
    """Ground truth at ``truth_rate_hz``, plates and odometry at their rates.

    The bases' own watchdogs are on (a base stops when its robot agent stops
    talking); each trip and re-arm is a ``base_watchdog`` run event.
    ``plant.kind`` picks the world: ``ground`` (:class:`World`) or ``marine``
    (:class:`MarineWorld`: boats' fender loads go out as plate forces, no odometry,
    the thrusters' watchdog as the bases'; a boat's robot agent sends WrenchCommand on
    the robot's wheels key, which goes through :meth:`MarineWorld.set_wrench`).
    """

    name = "plant"

    def __init__(self, sc: Scenario, box_pose: tuple[float, float, float],
                 robot_poses: list[tuple[float, float, float]] | None = None) -> None:
        """``robot_poses`` overrides the scenario's placement (any number of robots)."""
        super().__init__()
        self.robot_poses = robot_poses
        self.sc = sc
        self.run = sc.run.run_id
        self.box_pose = box_pose
        self.every_truth = round(sc.plant.rate_hz / sc.plant.truth_rate_hz)
        self.every_plate = round(sc.plant.rate_hz / sc.plant.plate_rate_hz)
        self.every_odom = round(sc.plant.rate_hz / sc.plant.odom_rate_hz)
        self.reset()

    def reset(self) -> None:
        """Rebuild the space from scratch: pymunk caches impulses otherwise."""
        sc = self.sc
        self.world: World | MarineWorld
        if sc.plant.kind == "marine":
            poses = self.robot_poses or boat_start_poses(sc.marine, sc.robots, self.box_pose)
            self.world = MarineWorld(sc.marine, sc.plant, self.box_pose, poses, sc.run.seed,
                                     thruster_watchdog=True)
        else:
            poses = self.robot_poses or robot_start_poses(sc, self.box_pose)
            self.world = World(sc.box, sc.robot, sc.plant, self.box_pose, poses,
                               base_watchdog=True, obj=sc.object)
        self.steps = 0

    def subscriptions(self) -> list[str]:
        return [keys.wheels(self.run, rs.robot_id) for rs in self.world.robots]

    def timers(self) -> list[Timer]:
        return [Timer("step", period_ns(self.sc.plant.rate_hz))]

    def on_message(self, key: str, msg: Any, now_ns: int) -> list[Out]:
        if (isinstance(msg, WheelCommand) and isinstance(self.world, World)
                and 1 <= msg.robot_id <= len(self.world.robots)):
            self.world.set_wheels(msg.robot_id, msg.left_mps, msg.right_mps)
            return self._watchdog_events(now_ns)
        if (isinstance(msg, WheelTorqueCommand) and isinstance(self.world, World)
                and 1 <= msg.robot_id <= len(self.world.robots)):  # robot.command = "torque"
            self.world.set_wheel_torques(msg.robot_id, msg.left_nm, msg.right_nm)
            return self._watchdog_events(now_ns)
        if (isinstance(msg, WrenchCommand) and isinstance(self.world, MarineWorld)
                and 1 <= msg.robot_id <= len(self.world.robots)):  # a boat's computer
            self.world.set_wrench(msg.robot_id, (msg.surge_n, msg.sway_n, msg.yaw_nm))
            return self._watchdog_events(now_ns)
        return []

    def _watchdog_events(self, now_ns: int) -> list[Out]:
        out: list[Out] = []
        for c in self.world.take_watchdog_changes():
            k = keys.events(self.run, self.name)
            detail = _detail(c, "thrust" if isinstance(self.world, MarineWorld) else "wheel")
            out.append((k, RunEvent(now_ns, self.next_seq(k), "base_watchdog", detail)))
        return out

    def on_timer(self, name: str, now_ns: int) -> list[Out]:
        w = self.world
        w.step()
        self.steps += 1
        out = self._watchdog_events(now_ns)
        if self.steps % self.every_truth == 0:
            bodies = tuple(_state(n, b) for n, b in w.bodies())
            k = keys.truth(self.run)
            out.append((k, TruthState(now_ns, self.next_seq(k), bodies)))
        if isinstance(w, MarineWorld):
            if self.steps % self.every_plate == 0:
                for b in w.robots:
                    k = keys.plate(self.run, b.robot_id)
                    force_n, contact = w.plate_force(b)
                    out.append((k, PlateForce(now_ns, self.next_seq(k), b.robot_id, force_n,
                                              w.plate_angle_rad(b), contact)))
            return out
        for rs in w.robots:
            if self.steps % self.every_plate == 0:
                k = keys.plate(self.run, rs.robot_id)
                force_n, contact = w.plate_force(rs)
                out.append((k, PlateForce(now_ns, self.next_seq(k), rs.robot_id, force_n,
                                          w.plate_angle_rad(rs), contact)))
            if self.steps % self.every_odom == 0:
                k = keys.plant_odom(self.run, rs.robot_id)
                out.append((k, Odometry(now_ns, self.next_seq(k), rs.robot_id, rs.odom[0],
                                        rs.odom[1], rs.odom[2], rs.odom_v_mps, rs.odom_omega_radps)))
        return out


def _detail(c: WatchdogChange, command: str = "wheel") -> str:
    """``robot_1 stopped: no wheel command for 2.00 s`` / ``robot_1 resumed``."""
    if not c.stopped:
        return f"robot_{c.robot_id} resumed"
    since = "" if c.commanded else " since start"
    return f"robot_{c.robot_id} stopped: no {command} command for {c.quiet_s:.2f} s{since}"


def _state(name: str, b: Any) -> BodyState:
    # chipmunk's getters, as pymunk's properties call them, without their per-call wrapping
    c = b._body
    p, v = _lib.cpBodyGetPosition(c), _lib.cpBodyGetVelocity(c)
    # angles wrap to (-pi, pi] everywhere (pymunk's accumulates whole turns)
    return BodyState(name, p.x, p.y, math.remainder(_lib.cpBodyGetAngle(c), 2 * math.pi),
                     v.x, v.y, _lib.cpBodyGetAngularVelocity(c))


def build(sc: Scenario, box_pose: tuple[float, float, float], robot_id: int | None) -> Node:
    return PlantNode(sc, box_pose)
