"""A boat's robot agent (plant.kind = "marine"): WrenchCommand in, saturated to the
thrusters' reach, forwarded to the plant; its watchdog; what it refuses."""

from __future__ import annotations

import math

import msgpack
import pytest

from control.vessel_level import Thrusters
from plant_sim.node import PlantNode
from robot_agent.node import BoatAgentNode, RobotAgentNode, build
from testbed import keys
from testbed.core import SIM_EPOCH
from testbed.messages import ForceReading, PlateForce, VelocityCommand, WheelCommand, WrenchCommand
from testbed.scenario import load_scenario
from tests.harness import NodeHarness

CALM = ["marine.env.current_mps.mean=0.0", "marine.env.current_mps.sigma=0.0",
        "marine.env.wind_mps.mean=0.0", "marine.env.wind_mps.sigma=0.0",
        "marine.env.wave_amplitude_m.mean=0.0", "marine.env.wave_amplitude_m.sigma=0.0"]
SC = load_scenario("deploy/scenarios/marine.toml", CALM)


def agent() -> NodeHarness:
    node = build(SC, (0.0, 0.0, 0.0), 1)
    assert isinstance(node, BoatAgentNode)
    return NodeHarness(node)


def commands(h: NodeHarness, tau: tuple[float, float, float], until_s: float,
             robot_id: int = 1) -> None:
    """The controller's WrenchCommand at 10 Hz."""
    k = keys.cmd(h.run_id, robot_id)
    h.every(0.1, lambda now: [(k, WrenchCommand(now, h.seq(k), robot_id, *tau))],
            start_s=h.t_s + 0.005, until_s=until_s)


def forwarded(h: NodeHarness) -> list[tuple[float, WrenchCommand]]:
    out = h.timed(keys.wheels(h.run_id, 1))
    assert all(isinstance(m, WrenchCommand) for _, m in out)
    return [(t * 1e-9, m) for t, m in out]


def test_it_forwards_the_wrench_scaled_to_the_thrusters_reach_then_the_watchdog_zeroes_it():
    h = agent()
    assert h.node.subscriptions() == [keys.plate(h.run_id, 1), keys.cmd(h.run_id, 1)]
    h.advance(0.3)
    assert {(m.surge_n, m.sway_n, m.yaw_nm) for _, m in forwarded(h)} == {(0.0, 0.0, 0.0)}
    commands(h, (1.0, 0.1, 0.02), until_s=1.0)  # within reach: passed on as it is
    h.advance(0.7)
    commands(h, (6.0, 0.0, 0.3), until_s=2.0)  # beyond it (the last at 1.905 s)
    h.advance(3.0)
    out = forwarded(h)
    within = [m for t, m in out if 0.35 < t < 1.0]
    assert within and all((m.surge_n, m.sway_n, m.yaw_nm) == pytest.approx((1.0, 0.1, 0.02))
                          for m in within)
    beyond = [m for t, m in out if 1.1 < t < 1.905 + h.node.cfg.watchdog_s - 0.02]
    tau, s = Thrusters(SC.marine.boat.thrusters).saturate((6.0, 0.0, 0.3))
    # the port propeller, 0.07 m off the centre line, takes f = (X + N / 0.07) / 2: at 1 N
    assert s == pytest.approx(2.0 / (6.0 + 0.3 / 0.07))
    assert beyond and all((m.surge_n, m.sway_n, m.yaw_nm) == pytest.approx(tau) for m in beyond)
    assert tau == pytest.approx((6.0 * s, 0.0, 0.3 * s))  # the direction is kept
    t_last = max(t for t, m in out if m.surge_n != 0.0)
    assert 1.905 + h.node.cfg.watchdog_s - 0.02 < t_last <= 1.905 + h.node.cfg.watchdog_s
    assert all((m.surge_n, m.sway_n, m.yaw_nm) == (0.0, 0.0, 0.0) for t, m in out if t > t_last)
    assert (h.node.commands, h.node.clipped) == (17, 10)
    assert h.node.cfg.wheel_rate_hz == pytest.approx(len(out) / h.t_s, rel=0.02)


def test_it_reads_the_fender_as_its_force_sensor():
    h = agent()
    k = keys.plate(h.run_id, 1)
    h.every(1 / 60, lambda now: [(k, PlateForce(now, h.seq(k), 1, 1.5, 0.0, True))])
    h.advance(2.0)
    readings = h.out(keys.force(h.run_id, 1))
    assert readings and isinstance(readings[-1], ForceReading)
    assert readings[-1].force_n == pytest.approx(1.5 + h.node.sensor.bias_n, abs=12.0)


def test_what_it_refuses_is_dropped_and_counted():
    h = agent()
    h.advance(2.0)
    k, now = keys.cmd(h.run_id, 1), h.now_ns
    h.send(k, VelocityCommand(now, h.seq(k), 1, 0.3, 0.0))  # a wheeled robot's command
    h.send(k, VelocityCommand(now, h.seq(k), 1, 0.3, 0.0))
    assert h.node.refused == {"not_a_boat_command": 2}
    assert [kind for _, kind, _ in h.events()] == ["command_refused"]  # the first, at once
    # the driver core's checks in front of it: another sender, another robot, out of range,
    # oversized, stale
    h.send(k, WrenchCommand(now, h.seq(k), 1, 1.0, 0.0, 0.0), sender="robot_2")
    h.send(k, WrenchCommand(now, h.seq(k), 2, 1.0, 0.0, 0.0))
    assert h.core.check(k, msgpack.packb(["tb.WrenchCommand", 1, [now, h.seq(k), 1, math.inf, 0.0,
                                                                   0.0]]),
                        "controller", SIM_EPOCH, now) is None
    assert h.core.check(k, msgpack.packb(["tb.WrenchCommand", 1, [now, h.seq(k), 1, 1.0, 0.0, 0.0,
                                                                   b"\0" * 300]]),
                        "controller", SIM_EPOCH, now) is None
    old = now - round((h.node.cfg.max_command_age_s + 0.1) * 1e9)
    h.send(k, WrenchCommand(old, h.seq(k), 1, 1.0, 0.0, 0.0))
    h.advance(0.5)
    assert {r: n for r, n in h.rejected.items() if n} == {
        "sender": 1, "origin": 1, "malformed": 1, "oversized": 1, "stale": 1}
    assert h.node.commands == 0
    assert all(m.surge_n == 0.0 for _, m in forwarded(h))
    h.stop()
    _, kind, detail = h.events()[-1]
    assert kind == "command_summary" and detail.endswith("refused: not_a_boat_command 2")


def test_a_wrench_command_to_robot_1_makes_its_boat_surge():
    """Controller -> agent -> plant, each behind its own driver core, on one clock."""
    a = agent()
    p = NodeHarness(PlantNode(SC, (0.0, 0.0, 0.0), robot_poses=[(-10.0, 3.0 * i, 0.0)
                                                                for i in range(3)]))
    commands(a, (2.0, 0.0, 0.0), until_s=4.0)
    sent = 0
    while a.t_s < 4.0:
        a.advance(0.02)
        out = a.timed(keys.wheels(a.run_id, 1))
        for t_ns, msg in out[sent:]:
            p.run_until(t_ns)
            p.send(keys.wheels(p.run_id, 1), msg)
        sent = len(out)
    p.run_until(a.now_ns)
    assert p.rejected == dict.fromkeys(p.rejected, 0)
    boats = {b.name: b for b in p.out(keys.truth(p.run_id))[-1].bodies}
    assert boats["robot_1"].vx_mps > 0.2 and abs(boats["robot_1"].vy_mps) < 1e-6
    assert boats["robot_2"].vx_mps == pytest.approx(0.0, abs=1e-9)  # no command: at rest
    assert p.node.world.robots[0].thrust_n == pytest.approx([1.0, 1.0, 0.0])


def test_a_ground_scenario_still_builds_the_wheeled_agent():
    sc = load_scenario("deploy/scenarios/paper.toml")
    node = build(sc, (0.0, 0.0, 0.0), 1)
    assert type(node) is RobotAgentNode
    h = NodeHarness(node)
    h.advance(0.1)
    assert all(isinstance(m, WheelCommand) for m in h.out(keys.wheels(h.run_id, 1)))
