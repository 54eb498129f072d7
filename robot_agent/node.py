"""One robot's on-board computer: force sensor model, command limits, watchdog.

Velocity mode (the paper): (v, omega) commands from the controller.
On-board mode (the paper's future work): holonomic set points run through
the robot-level law here, with the robot's own odometry heading.

What it sends the base are set points, as ARIA does: bounded by the
controller's limits (``controller.robot``; the same function the law uses,
so a corrupted or forged command cannot drive faster than the controller
would) and zeroed by the watchdog when commands stop for ``watchdog_s``.
The base's motor controller (the plant, as ARCOS on a Pioneer) ramps them at
``robot.accel_max_mps2`` and holds them to the hardware's limits.

Torque mode (``robot.command = "torque"``, the dynamic controller): WheelTorqueCommand
from the controller, clipped to ``robot.wheel_torque_max_nm`` per side and passed on
at the wheel rate. The base obeys the kind of command it got last: a VelocityCommand
(the controller's holds and re-engaging) goes out as speed set points, and so do
the zeros of the watchdog: zero torque would let a robot coast on, the speed loop
stops it, as the base does when its own watchdog trips. A torque command to a base
in speed mode (``robot.command = "speed"``) is ignored.

Boats (``plant.kind = "marine"``, :class:`BoatAgentNode`): WrenchCommand from the
controller (surge, sway [N], yaw [N m] at the hull origin), scaled into what the boat's
thrusters can give (``marine.boat.thrusters``, through the plant's own allocation,
:class:`control.vessel_level.Thrusters`) and passed on at the wheel rate on the same
key as a base's set points; zero after ``watchdog_s`` without a fresh command. A boat
has no wheels: the ground robots' commands are refused and counted.
"""

from __future__ import annotations

import math
from typing import Any

from control.robot_level import robot_level, saturate
from control.vessel_level import Thrusters
from testbed import keys
from testbed.config import replace_path
from testbed.impair import stable_seed
from testbed.messages import (
    ForceReading,
    HolonomicCommand,
    Odometry,
    PlateForce,
    RunEvent,
    VelocityCommand,
    WheelCommand,
    WheelTorqueCommand,
    WrenchCommand,
)
from testbed.node import Node, Out, Timer, period_ns
from testbed.scenario import Scenario


class ForceSensor:
    """Bias, Gaussian noise, first-order low-pass, quantisation, saturation."""

    def __init__(self, sc: Scenario, robot_id: int) -> None:
        cfg = sc.robot_agent.sensor
        self.cfg = cfg
        self.rng = stable_seed(sc.run.seed, f"force-sensor-{robot_id}")
        self.bias_n = cfg.bias_n + cfg.bias_spread_n * float(self.rng.standard_normal())
        self.filtered_n: float | None = None
        self.last_ns: int | None = None

    def sample(self, true_n: float, now_ns: int) -> None:
        raw = true_n + self.bias_n + self.cfg.noise_n * float(self.rng.standard_normal())
        if self.filtered_n is None or self.last_ns is None:
            self.filtered_n = raw
        else:
            dt = max(0.0, (now_ns - self.last_ns) * 1e-9)
            alpha = 1.0 - math.exp(-2.0 * math.pi * self.cfg.lpf_hz * dt)
            self.filtered_n += alpha * (raw - self.filtered_n)
        self.last_ns = now_ns

    def reading_n(self) -> float | None:
        if self.filtered_n is None:
            return None
        q = self.cfg.quantum_n
        v = round(self.filtered_n / q) * q if q > 0 else self.filtered_n
        return max(-self.cfg.max_n, min(self.cfg.max_n, v))


class RobotAgentNode(Node):
    def __init__(self, sc: Scenario, robot_id: int) -> None:
        super().__init__()
        if robot_id not in sc.robot_ids:
            raise ValueError(f"--robot-id {robot_id}: expected one of {sc.robot_ids}")
        self.name = f"robot_{robot_id}"
        self.sc, self.id, self.run = sc, robot_id, sc.run.run_id
        self.cfg = sc.robot_agent
        self.sensor = ForceSensor(sc, robot_id)
        self.odom: Odometry | None = None
        self.target = (0.0, 0.0)  # (v, omega) or (vx, vy) in on-board mode
        self.holonomic = False
        self.torque = (0.0, 0.0)  # (left, right) [N m] in torque mode
        self.torque_base = sc.robot.command == "torque"  # the base takes torques
        self.torque_mode = False  # the last command was a torque one
        self.last_cmd_ns: int | None = None
        self._cmd_key = keys.cmd(self.run, robot_id)
        # the keys it publishes on, built once (a key costs a validated f-string per message)
        self._wheels_key = keys.wheels(self.run, robot_id)
        self._force_key, self._odom_key = keys.force(self.run, robot_id), keys.odom(self.run, robot_id)
        # the controller's limits: it executes nothing faster than the law would command (the
        # hardware's limits are the base's, applied in the plant)
        self.limits = sc.controller.robot

    def on_param(self, key: str, value: Any) -> bool:
        """Live: ``robot_agent.sensor.noise_n``, ``.bias_n`` (this robot's spread kept), ..."""
        parts = key.split(".")
        if parts[:2] != ["robot_agent", "sensor"] or parts[2:] == ["rate_hz"]:
            return False
        old = self.sensor.cfg
        self.sensor.cfg = replace_path(old, parts[2:], value, key)
        self.sensor.bias_n += self.sensor.cfg.bias_n - old.bias_n
        return True

    def max_age_s(self, key: str) -> float | None:
        """Commands older than ``robot_agent.max_command_age_s`` are dropped by the driver."""
        return self.cfg.max_command_age_s if key == self._cmd_key else None

    def subscriptions(self) -> list[str]:
        return [keys.plate(self.run, self.id), keys.plant_odom(self.run, self.id),
                keys.cmd(self.run, self.id)]

    def timers(self) -> list[Timer]:
        return [Timer("wheels", period_ns(self.cfg.wheel_rate_hz)),
                Timer("force", period_ns(self.cfg.sensor.rate_hz)),
                Timer("odom", period_ns(self.cfg.odom_rate_hz))]

    def on_message(self, key: str, msg: Any, now_ns: int) -> list[Out]:
        if isinstance(msg, PlateForce) and msg.robot_id == self.id:
            self.sensor.sample(msg.force_n, now_ns)
        elif isinstance(msg, Odometry) and msg.robot_id == self.id:
            self.odom = msg
        elif (isinstance(msg, WheelTorqueCommand) and msg.robot_id == self.id
              and self.torque_base):
            tmax = self.sc.robot.wheel_torque_max_nm
            self.torque = (max(-tmax, min(tmax, msg.left_nm)), max(-tmax, min(tmax, msg.right_nm)))
            self.torque_mode, self.last_cmd_ns = True, now_ns
        elif isinstance(msg, VelocityCommand) and msg.robot_id == self.id:
            self.target, self.holonomic, self.last_cmd_ns = (msg.v_mps, msg.omega_radps), False, now_ns
            self.torque_mode = False
        elif isinstance(msg, HolonomicCommand) and msg.robot_id == self.id:
            self.target = (msg.vx_world_mps, msg.vy_world_mps)
            self.holonomic, self.last_cmd_ns, self.torque_mode = True, now_ns, False
        return []

    def _stale(self, now_ns: int) -> bool:
        return self.last_cmd_ns is None or now_ns - self.last_cmd_ns > self.cfg.watchdog_s * 1e9

    def _setpoint(self, now_ns: int) -> tuple[float, float]:
        if self._stale(now_ns):
            return 0.0, 0.0
        if self.holonomic:
            heading = self.odom.heading_rad if self.odom else 0.0
            return robot_level(self.target[0], self.target[1], heading, self.cfg.onboard)
        return self.target

    def on_timer(self, name: str, now_ns: int) -> list[Out]:
        if name == "wheels" and self.torque_mode and not self._stale(now_ns):
            k = self._wheels_key
            return [(k, WheelTorqueCommand(now_ns, self.next_seq(k), self.id, *self.torque))]
        if name == "wheels":
            # on board: after the robot-level law; no ramp here: the base ramps (one ramp)
            v, w = saturate(*self._setpoint(now_ns), self.limits)
            half = 0.5 * self.sc.robot.track_m * w
            k = self._wheels_key
            return [(k, WheelCommand(now_ns, self.next_seq(k), self.id, v - half, v + half))]
        if name == "force":
            f = self.sensor.reading_n()
            if f is None:
                return []
            k = self._force_key
            return [(k, ForceReading(now_ns, self.next_seq(k), self.id, f))]
        if name == "odom" and self.odom is not None:
            o = self.odom
            k = self._odom_key
            return [(k, Odometry(now_ns, self.next_seq(k), self.id, o.x_m, o.y_m, o.heading_rad,
                                 o.v_mps, o.omega_radps))]
        return []


class BoatAgentNode(RobotAgentNode):
    """One boat's computer (``plant.kind = "marine"``): its fender load cell as the force
    sensor, WrenchCommand in, the saturated wrench out to the plant, the same watchdog.

    ``refused`` counts commands it cannot execute, per reason (``not_a_boat_command``: a
    wheeled robot's command); ``clipped`` the wrench commands it had to scale down. The
    first refusal of each reason is a ``command_refused`` run event at once, and the
    counts a ``command_summary`` at stop.
    """

    def __init__(self, sc: Scenario, robot_id: int) -> None:
        super().__init__(sc, robot_id)
        self.thrusters = Thrusters(sc.marine.boat.thrusters)  # as the plant allocates
        self.wrench = (0.0, 0.0, 0.0)  # the last command, saturated [N, N, N m]
        self.refused: dict[str, int] = {}
        self.commands = 0
        self.clipped = 0

    def subscriptions(self) -> list[str]:
        return [keys.plate(self.run, self.id), self._cmd_key]  # a boat has no wheel odometry

    def timers(self) -> list[Timer]:
        return [Timer("thrust", period_ns(self.cfg.wheel_rate_hz)),
                Timer("force", period_ns(self.cfg.sensor.rate_hz))]

    def on_message(self, key: str, msg: Any, now_ns: int) -> list[Out]:
        if isinstance(msg, PlateForce) and msg.robot_id == self.id:
            self.sensor.sample(msg.force_n, now_ns)
        elif isinstance(msg, WrenchCommand) and msg.robot_id == self.id:
            self.wrench, scale = self.thrusters.saturate((msg.surge_n, msg.sway_n, msg.yaw_nm))
            self.commands += 1
            self.clipped += int(scale < 1.0)
            self.last_cmd_ns = now_ns
        elif isinstance(msg, (VelocityCommand, HolonomicCommand, WheelTorqueCommand)):
            return self._refuse("not_a_boat_command", f"{type(msg).__name__} on {key}: a boat "
                                "takes WrenchCommand", now_ns)
        return []

    def _refuse(self, reason: str, detail: str, now_ns: int) -> list[Out]:
        n = self.refused[reason] = self.refused.get(reason, 0) + 1
        if n > 1:
            return []
        k = keys.events(self.run, self.name)
        return [(k, RunEvent(now_ns, self.next_seq(k), "command_refused", f"{reason}: {detail}"))]

    def on_timer(self, name: str, now_ns: int) -> list[Out]:
        if name == "thrust":
            wrench = (0.0, 0.0, 0.0) if self._stale(now_ns) else self.wrench
            k = self._wheels_key
            return [(k, WrenchCommand(now_ns, self.next_seq(k), self.id, *wrench))]
        return super().on_timer(name, now_ns)

    def on_stop(self, now_ns: int) -> list[Out]:
        refused = ", ".join(f"{r} {n}" for r, n in sorted(self.refused.items())) or "none"
        k = keys.events(self.run, self.name)
        return [(k, RunEvent(now_ns, self.next_seq(k), "command_summary",
                             f"{self.commands} wrench commands, {self.clipped} scaled down "
                             f"to the thrusters' reach; refused: {refused}"))]


def build(sc: Scenario, box_pose: tuple[float, float, float], robot_id: int | None) -> Node:
    if robot_id is None:
        raise ValueError("robot_agent needs --robot-id")
    if sc.plant.kind == "marine":
        return BoatAgentNode(sc, robot_id)
    return RobotAgentNode(sc, robot_id)
