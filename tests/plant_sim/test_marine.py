"""The marine world: pymunk against the pure model, fenders, thrusters, weather (issue 16)."""

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from plant_sim.marine import MarineWorld, SlowSignal, boat_start_poses
from plant_sim.node import PlantNode
from plant_sim.vessel import Hull, rhs, steady_surge_mps, thrust_wrench
from testbed.messages import BodyState, Odometry, PlateForce, RunEvent, TruthState
from testbed.scenario import (
    BargeConfig,
    BoatConfig,
    DisturbanceConfig,
    EnvironmentConfig,
    MarineConfig,
    PlantConfig,
    ThrusterConfig,
    load_scenario,
    parse_scenario,
)
from tracker_service.node import TrackerNode

PLANT = PlantConfig(rate_hz=240.0)
FAR = (100.0, 100.0, 0.0)  # a barge out of the way
HYDRO = ("x_udot", "y_vdot", "n_rdot", "x_u", "x_uu", "x_uuu", "y_v", "y_vv", "y_rv", "y_r",
         "y_vr", "y_rr", "n_v", "n_vv", "n_rv", "n_r", "n_vr", "n_rr")


def run(w, seconds, each=None):
    for _ in range(round(seconds / w.dt_s)):
        if each:
            each(w)
        w.step()


def const(mean):
    return DisturbanceConfig(mean=mean)


def co_state(w, rs):
    """(x, y, psi, u, v, r) of a boat's CO, as the pure model writes its state."""
    b, xg = rs.body, rs.hull.cfg.xg_m
    c, s = math.cos(b.angle), math.sin(b.angle)
    return [b.position.x - xg * c, b.position.y - xg * s, b.angle, *w.nu(b, rs.hull.cfg)]


def test_the_pymunk_boat_follows_the_pure_model():
    fast = tuple(replace(t, slew_nps=1e6) for t in BoatConfig().thrusters)  # a step input
    env = EnvironmentConfig(current_mps=const(0.04), current_dir_rad=const(0.5))
    cfg = MarineConfig(boat=BoatConfig(thrusters=fast), env=env)
    w = MarineWorld(cfg, PLANT, FAR, [(0.0, 0.0, 0.3)], seed=1)
    rs = w.robots[0]
    f = [0.8, 0.6, 0.2]
    w.set_thrust(1, f)
    x0 = co_state(w, rs)
    run(w, 30.0)
    tau = thrust_wrench(f, fast)
    cur = (0.04 * math.cos(0.5), 0.04 * math.sin(0.5))
    sol = solve_ivp(lambda t, x: rhs(Hull(cfg.boat), x, tau, cur), (0.0, 30.0), x0,
                    rtol=1e-10, atol=1e-12)
    got, want = co_state(w, rs), sol.y[:, -1]
    assert math.hypot(want[0] - x0[0], want[1] - x0[1]) > 5.0  # it went somewhere, turning
    assert abs(want[2] - x0[2]) > 1.0
    # first order in dt: 1.5 mm after 6.3 m at 240 Hz, 0.75 mm at 480 Hz
    assert math.hypot(got[0] - want[0], got[1] - want[1]) < 0.005
    assert got[2:] == pytest.approx(want[2:], abs=2e-4)


def test_fender_force_measured_is_the_force_the_barge_gets():
    # no water on either hull: the barge moves by the fender alone, the pair by thrust alone
    bare = {k: 0.0 for k in HYDRO}
    cfg = MarineConfig(boat=BoatConfig(**bare), barge=BargeConfig(**bare))
    poses = boat_start_poses(cfg, 1, (0.0, 0.0, 0.0))
    # off-centre and turned a little: the contact is not head-on
    poses = [(poses[0][0], 0.3, 0.1)]
    w = MarineWorld(cfg, PLANT, (0.0, 0.0, 0.0), poses, seed=1)
    rs = w.robots[0]
    impulse = np.zeros(2)
    thrust_impulse = np.zeros(2)
    readings = []

    def each(w):
        w.set_thrust(1, [0.6, 0.6, 0.0])

    for _ in range(round(8.0 / w.dt_s)):
        each(w)
        c, s = rs.body.rotation_vector
        w.step()
        tx, ty, _ = thrust_wrench(rs.thrust_n, w.thrusters)  # what that step applied
        thrust_impulse += np.array([c * tx - s * ty, s * tx + c * ty]) * w.dt_s
        impulse += np.array(rs.fender_world_n) * w.dt_s
        if rs.fender_contact:
            fx, fy = rs.fender_world_n
            readings.append((w.plate_force(rs)[0], fx * c + fy * s, math.hypot(fx, fy)))
    m_barge, m_boat = cfg.barge.mass_kg, cfg.boat.mass_kg
    p_barge = m_barge * np.array(w.barge.velocity)
    p_boat = m_boat * np.array(rs.body.velocity)
    assert len(readings) > 100 and impulse[0] > 1.0  # it pushed, for a while
    assert p_barge == pytest.approx(impulse, rel=1e-9, abs=1e-12)  # measured = applied
    assert p_barge + p_boat == pytest.approx(thrust_impulse, rel=1e-9)  # and the boat felt -F
    r = np.array(readings)
    assert r[:, 0] == pytest.approx(r[:, 1])  # the reading: along the boat's axis
    assert np.all(r[:, 0] <= r[:, 2] + 1e-12)
    assert np.all(r[:, 0] > 0.9 * r[:, 2])  # nearly all of it, at 0.1 rad


def test_thrusters_saturate_slew_and_one_way_ones_never_pull():
    ts = (ThrusterConfig(-0.5, 0.07, 0.0, 1.0, 0.0, 2.0), ThrusterConfig(-0.5, -0.07, 0.0, 1.0, 0.0, 2.0),
          ThrusterConfig(0.45, 0.0, math.pi / 2, 0.5, -0.5, 2.0))
    w = MarineWorld(MarineConfig(boat=BoatConfig(thrusters=ts)), PLANT, FAR, [(0, 0, 0)], seed=1)
    rs = w.robots[0]
    w.set_thrust(1, [5.0, -5.0, -5.0])
    run(w, 0.1)
    assert rs.thrust_n == pytest.approx([0.2, 0.0, -0.2])
    run(w, 2.0)
    assert rs.thrust_n == pytest.approx([1.0, 0.0, -0.5])
    with pytest.raises(ValueError, match="expected 3 set points"):
        w.set_thrust(1, [1.0])
    with pytest.raises(ValueError, match="finite"):
        w.set_thrust(1, [float("nan"), 0.0, 0.0])


def test_thruster_watchdog_stops_a_silent_boat_and_a_command_rearms_it():
    cfg = MarineConfig(thruster_watchdog_s=1.0)
    w = MarineWorld(cfg, PLANT, FAR, [(0, 0, 0)], seed=1, thruster_watchdog=True)
    rs = w.robots[0]
    w.set_thrust(1, [1.0, 1.0, 0.0])
    run(w, 0.9)
    assert w.take_watchdog_changes() == [] and rs.thrust_n[0] == pytest.approx(1.0)
    run(w, 0.2)
    (c,) = w.take_watchdog_changes()
    assert c.stopped and c.commanded and c.quiet_s == pytest.approx(1.0)
    run(w, 0.6)
    assert rs.thrust_n == pytest.approx([0.0, 0.0, 0.0])  # ramped down at the slew rate
    w.set_thrust(1, [0.5, 0.5, 0.0])
    (c,) = w.take_watchdog_changes()
    assert not c.stopped


WEATHER = EnvironmentConfig(
    current_mps=DisturbanceConfig(0.03, 0.01, 5.0, 20.0),
    current_dir_rad=DisturbanceConfig(-1.0, 0.3, 5.0, 20.0),
    wind_mps=DisturbanceConfig(2.0, 0.8, 2.0, 10.0),
    wind_dir_rad=DisturbanceConfig(0.5, 0.3, 2.0, 10.0),
    wave_amplitude_m=DisturbanceConfig(0.01, 0.003, 5.0, 20.0),
    wave_dir_rad=DisturbanceConfig(2.0, 0.2, 5.0, 20.0))


def test_seeded_weather_is_the_same_for_a_seed_and_differs_between_seeds():
    cfg = MarineConfig(env=WEATHER)

    def final(seed):
        w = MarineWorld(cfg, PLANT, (0.0, 0.0, 0.0), boat_start_poses(cfg, 2, (0, 0, 0)), seed)
        run(w, 5.0, lambda w: [w.set_thrust(i, [0.5, 0.5, 0.1]) for i in (1, 2)])
        return [tuple(b.position) + (b.angle,) for _, b in w.bodies()]

    a, b, c = final(3), final(3), final(4)
    assert a == b  # bit for bit
    assert a != c
    s = SlowSignal(DisturbanceConfig(0.2, 0.05, 10.0, 100.0), 7, "x")
    v = np.array([s(t) for t in np.linspace(0.0, 2e5, 40001)])
    assert v.mean() == pytest.approx(0.2, abs=0.005)
    assert v.std() == pytest.approx(0.05, rel=0.05)


def test_wave_drift_and_wind_drive_a_lone_barge_to_their_balance_with_drag():
    zeta = 0.01
    env = EnvironmentConfig(wave_amplitude_m=const(zeta), wave_dir_rad=const(0.0))
    cfg = MarineConfig(env=env)
    w = MarineWorld(cfg, PLANT, (0.0, 0.0, 0.0), [], seed=1)
    run(w, 150.0)
    b = cfg.barge
    drift = b.drift_reflection * 0.5 * 1000.0 * PLANT.gravity_mps2 * zeta ** 2 * b.beam_m
    assert w.barge.velocity.x == pytest.approx(steady_surge_mps(drift, b.x_u, b.x_uu), rel=0.01)
    assert abs(w.barge.velocity.y) < 1e-9
    # wind from astern pushes it ahead: X = rho_air/2 |w|^2 c_x A_F
    env = EnvironmentConfig(wind_mps=const(5.0), wind_dir_rad=const(0.0))
    w = MarineWorld(MarineConfig(env=env), PLANT, (0.0, 0.0, 0.0), [], seed=1)
    run(w, 1.0)
    m11 = b.mass_kg - b.x_udot
    a0 = 0.5 * 1.225 * 25.0 * b.wind_cx * b.frontal_area_m2 / m11
    assert w.barge.velocity.x == pytest.approx(a0 * 1.0, rel=0.05)


def test_the_plant_node_runs_the_marine_scenario():
    sc = load_scenario("deploy/scenarios/marine.toml")
    node = PlantNode(sc, (0.0, 0.0, 0.0))
    assert isinstance(node.world, MarineWorld)
    assert node.subscriptions() == [f"tb/marine/robot/{i}/wheels" for i in (1, 2, 3)]
    out = []
    for k in range(1, round(1.2 * sc.plant.rate_hz) + 1):
        out += node.on_timer("step", k * 4_166_667)
    msgs = [m for _, m in out]
    truth = [m for m in msgs if isinstance(m, TruthState)]
    assert {b.name for b in truth[-1].bodies} == {"box", "robot_1", "robot_2", "robot_3"}
    plates = [m for m in msgs if isinstance(m, PlateForce)]
    assert {p.robot_id for p in plates} == {1, 2, 3}
    assert not any(isinstance(m, Odometry) for m in msgs)
    events = [m.detail for m in msgs if isinstance(m, RunEvent)]
    assert "robot_1 stopped: no thrust command for 1.00 s since start" in events
    # the ground scenario still builds the ground world
    assert not isinstance(PlantNode(parse_scenario(""), (0.0, 0.0, 0.0)).world, MarineWorld)


def test_gps_bias_moves_the_pose_not_the_heading_and_is_slow():
    sc = load_scenario("deploy/scenarios/marine.toml",
                       ["tracker.sigma_m=0.0", "tracker.bias_sigma_m=1.2", "tracker.bias_tau_s=120",
                        "tracker.dropout=0.0"])
    tr = TrackerNode(sc)
    assert tr.tags["box"] == ((1.15, 0.0), (-1.15, 0.0))  # bow and stern antennas
    body = BodyState("robot_1", 3.0, 4.0, 0.7, 0.0, 0.0, 0.0)
    errs = []
    for k in range(50):
        tr.on_message("truth", TruthState(k * 100_000_000, k, (body,)), 0)
        (_, pose), = tr.on_timer("sample", k * 100_000_000)
        assert pose.heading_rad == pytest.approx(0.7, abs=1e-9)  # common to both antennas
        errs.append((pose.x_m - 3.0, pose.y_m - 4.0))
    e = np.array(errs)
    assert np.abs(e).max() > 0.05  # there is an error ...
    assert np.abs(np.diff(e, axis=0)).max() < 0.5  # ... and it moves slowly (phi = 0.9992)
