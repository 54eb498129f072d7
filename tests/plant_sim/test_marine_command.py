"""The marine plant takes WrenchCommand on a boat's wheels key: allocation, the driver
core's checks in front of it, and the thrusters' own watchdog."""

from __future__ import annotations

import math

import msgpack
import pytest

from plant_sim.marine import MarineWorld
from plant_sim.node import PlantNode
from testbed import keys
from testbed.core import SIM_EPOCH
from testbed.messages import MAX_BYTES, TruthState, WrenchCommand
from testbed.scenario import load_scenario
from tests.harness import NodeHarness

# three boats on open water, 3 m apart and far from the barge; calm (the default weather)
POSES = [(-10.0, 3.0 * i, 0.0) for i in range(3)]


def plant() -> NodeHarness:
    sc = load_scenario("deploy/scenarios/marine.toml", [
        "marine.env.current_mps.mean=0.0", "marine.env.current_mps.sigma=0.0",
        "marine.env.wind_mps.mean=0.0", "marine.env.wind_mps.sigma=0.0",
        "marine.env.wave_amplitude_m.mean=0.0", "marine.env.wave_amplitude_m.sigma=0.0"])
    return NodeHarness(PlantNode(sc, (0.0, 0.0, 0.0), robot_poses=POSES))


def world(h: NodeHarness) -> MarineWorld:
    w = h.node.world
    assert isinstance(w, MarineWorld)
    return w


def wrench(h: NodeHarness, robot_id: int, tau: tuple[float, float, float],
           until_s: float) -> None:
    """``tau`` at 50 Hz, as a boat's agent forwards it."""
    k = keys.wheels(h.run_id, robot_id)
    h.every(0.02, lambda now: [(k, WrenchCommand(now, h.seq(k), robot_id, *tau))],
            start_s=h.t_s, until_s=until_s)


def body(h: NodeHarness, name: str) -> tuple[float, float, float, float, float]:
    """(x, heading, surge, sway, yaw rate) of a body in the last truth."""
    b = next(b for b in h.out(keys.truth(h.run_id))[-1].bodies if b.name == name)
    c, s = math.cos(b.heading_rad), math.sin(b.heading_rad)
    return b.x_m, b.heading_rad, c * b.vx_mps + s * b.vy_mps, -s * b.vx_mps + c * b.vy_mps, b.omega_radps


def test_a_wrench_command_makes_its_boat_surge_and_nothing_else():
    h = plant()
    assert h.node.subscriptions() == [keys.wheels(h.run_id, i) for i in (1, 2, 3)]
    wrench(h, 1, (2.0, 0.0, 0.0), until_s=3.0)
    wrench(h, 2, (0.0, 0.0, 0.0), until_s=3.0)
    h.advance(3.0)
    # the allocation: both stern propellers at 1 N, the bow thruster idle
    assert world(h).robots[0].thrust_n == pytest.approx([1.0, 1.0, 0.0], abs=1e-9)
    x, heading, u, v, r = body(h, "robot_1")
    # 2 N on 25.8 kg (with added mass) for ~2.75 s after a 0.5 s ramp, less the drag
    assert 0.15 < u < 2.0 * 2.75 / 25.8 and x > -10.0 + 0.2
    assert abs(v) < 1e-6 and abs(r) < 1e-6 and abs(heading) < 1e-6
    for other in ("robot_2", "robot_3", "box"):
        assert body(h, other)[2] == pytest.approx(0.0, abs=1e-9)
    assert h.rejected == dict.fromkeys(h.rejected, 0)


def test_bad_wrench_commands_are_dropped_and_counted_before_the_plant():
    h = plant()
    h.advance(0.1)
    k, now = keys.wheels(h.run_id, 1), h.now_ns
    h.send(k, WrenchCommand(now, h.seq(k), 1, 2.0, 0.0, 0.0), sender="controller")  # not its key
    h.send(k, WrenchCommand(now, h.seq(k), 2, 2.0, 0.0, 0.0))  # robot 2's on robot 1's key
    body_ = [now, h.seq(k), 1, 1e7, 0.0, 0.0]  # 1e7 N: outside the field's range
    assert h.core.check(k, msgpack.packb(["tb.WrenchCommand", 1, body_]), "robot_1",
                        SIM_EPOCH, now) is None
    big = msgpack.packb(["tb.WrenchCommand", 1, [now, h.seq(k), 1, 2.0, 0.0, 0.0, "x" * 300]])
    assert len(big) > MAX_BYTES["tb.WrenchCommand"]
    assert h.core.check(k, big, "robot_1", SIM_EPOCH, now) is None
    h.advance(0.5)
    assert {r: n for r, n in h.rejected.items() if n} == {
        "sender": 1, "origin": 1, "malformed": 1, "oversized": 1}
    assert world(h).robots[0].set_n == [0.0, 0.0, 0.0] and body(h, "robot_1")[2] == 0.0


def test_the_thrusters_watchdog_zeroes_thrust_when_commands_stop():
    h = plant()
    wrench(h, 1, (1.0, 0.0, 0.05), until_s=1.0)  # the last at 0.98 s
    h.advance(1.0)
    rs = world(h).robots[0]
    assert rs.set_n != [0.0, 0.0, 0.0] and not rs.stopped
    limit = h.node.sc.marine.thruster_watchdog_s
    h.advance(limit + 0.5)
    assert rs.stopped and rs.set_n == [0.0, 0.0, 0.0] and rs.thrust_n == [0.0, 0.0, 0.0]
    stops = [(t * 1e-9, d) for t, kind, d in h.events() if kind == "base_watchdog"
             and d.startswith("robot_1 stopped")]
    assert stops and stops[0][1] == f"robot_1 stopped: no thrust command for {limit:.2f} s"
    assert 0.98 + limit - 0.01 < stops[0][0] < 0.98 + limit + 0.01
    wrench(h, 1, (1.0, 0.0, 0.0), until_s=h.t_s + 0.1)  # a fresh command re-arms it
    h.advance(0.2)
    assert not rs.stopped and any(d == "robot_1 resumed" for _, _, d in h.events())
    assert isinstance(h.out(keys.truth(h.run_id))[-1], TruthState)
