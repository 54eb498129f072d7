"""The boats' closed loop (offboard_controller.marine): the formation is the boats' start,
the boat-level law turns the cluster law's velocities into wrenches the thrusters can give,
and the node sends WrenchCommand to every boat once its filters run."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from control.estimator import ConstantVelocityModel
from control.vessel_level import Thrusters, VesselModel, velocity_to_wrench
from offboard_controller.marine import boat_wrench, body_velocity_co, sway_yields
from offboard_controller.node import ControllerNode
from testbed import keys
from testbed.config import ConfigError
from testbed.messages import ControllerStatus, ForceReading, TrackedPose, WrenchCommand
from testbed.nodes import check_builtin_controller
from testbed.placement import boat_offsets, formation_for
from testbed.scenario import VesselControlConfig, load_scenario

MARINE = "deploy/scenarios/marine.toml"
THRUSTERS = Thrusters(load_scenario(MARINE).marine.boat.thrusters)


@pytest.fixture(scope="module")
def sc():  # type: ignore[no-untyped-def]
    return load_scenario(MARINE)


def test_the_formation_is_the_boats_start_abreast_on_the_stern(sc) -> None:  # type: ignore[no-untyped-def]
    fm = formation_for(sc)
    assert fm.normals_rad == (0.0, 0.0, 0.0) and fm.direction_rad == 0.0
    offs = boat_offsets(sc.marine, 3)
    # fenders 1 cm off the stern: CG = stern - fender - half a hull + xg
    b = sc.marine.boat
    assert offs[0][0] == pytest.approx(-(1.2 + b.fender.depth_m + b.length_m / 2 + 0.01) + b.xg_m)
    assert [y for _, y, _ in offs] == pytest.approx([-0.4, 0.0, 0.4])
    assert fm.c_d is not None and len(fm.c_d) == 9
    x_c, y_c, theta_c, d = fm.c_d[:4]
    assert (x_c, y_c, theta_c, d) == pytest.approx((offs[0][0], 0.0, 0.0, 0.4))
    assert fm.pair == (2, 0)  # robot 3 (port, +y) and robot 1: the outer two


def test_the_builtin_controller_takes_boats_but_not_ground_only_settings(sc) -> None:  # type: ignore[no-untyped-def]
    check_builtin_controller(sc)
    c = sc.controller
    for key, ctl in [("controller.kind", replace(c, kind="dynamic")),
                     ("controller.contact.enabled", replace(c, contact=replace(c.contact, enabled=True))),
                     ("controller.task.enabled", replace(c, task=replace(c.task, enabled=True)))]:
        with pytest.raises(ConfigError, match=key):
            check_builtin_controller(replace(sc, controller=ctl))


def test_velocity_at_the_hull_origin_lies_behind_the_cg() -> None:
    # turning in place: the CG still, CO (xg behind) swings to starboard
    u, v, r = body_velocity_co((0.0, 0.0, 0.5), 0.3, 0.046)
    assert (u, r) == pytest.approx((0.0, 0.5)) and v == pytest.approx(-0.023)


def test_boat_wrench_is_the_velocity_law_at_co_plus_the_fender() -> None:
    m = VesselModel(23.8, 1.76, 0.046, x_udot=-2.0, y_vdot=-10.0, n_rdot=-1.0, x_u=-0.7,
                    y_v=-0.9, n_r=-1.9)
    ctl = VesselControlConfig(k_surge=0.5, k_sway=0.5, k_yaw=1.0)
    heading = 0.4
    c, s = math.cos(heading), math.sin(heading)
    # asked for 0.2 m/s along its heading, standing still, no yaw: M K e + nothing else
    x, y, n = boat_wrench((0.2 * c, 0.2 * s, 0.0), (0.0, 0.0, heading), (0.0, 0.0, 0.0), 0.0, m,
                          ctl)
    assert (x, y, n) == pytest.approx(velocity_to_wrench((0, 0, 0), (0.2, 0, 0), (0, 0, 0), m, ctl))
    assert x == pytest.approx(25.8 * 0.5 * 0.2) and abs(y) < 1e-12
    # the fender's reading is fed forward in surge only, and a negative reading is noise
    assert boat_wrench((0.2 * c, 0.2 * s, 0.0), (0.0, 0.0, heading), (0.0, 0.0, 0.0), 0.8, m,
                       ctl)[0] == pytest.approx(x + 0.8)
    assert boat_wrench((0.2 * c, 0.2 * s, 0.0), (0.0, 0.0, heading), (0.0, 0.0, 0.0), -0.3, m,
                       ctl)[0] == pytest.approx(x)
    # a yaw-rate command at the CG asks CO to sway: the reference moves to CO as nu does
    _, y_turn, n_turn = boat_wrench((0.0, 0.0, 0.2), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, m, ctl)
    assert n_turn > 0 and y_turn == pytest.approx(
        velocity_to_wrench((0, 0, 0), (0, -0.046 * 0.2, 0.2), (0, 0, 0), m, ctl)[1])


@settings(max_examples=60, deadline=None)
@given(st.floats(-1.0, 2.0), st.floats(-3.0, 3.0), st.floats(-0.2, 0.2))
def test_sway_yields_until_the_thrusters_reach_and_nothing_else_changes(x: float, y: float,
                                                                        n: float) -> None:
    ts = THRUSTERS
    out = sway_yields((x, y, n), ts)
    assert (out[0], out[2]) == (x, n)
    assert abs(out[1]) <= abs(y) and out[1] * y >= 0
    if ts.saturate((x, 0.0, n))[1] == 1.0:  # surge and yaw within reach: so is the result
        assert ts.saturate(out)[1] == pytest.approx(1.0)
        if ts.saturate((x, y, n))[1] == 1.0:
            assert out[1] == y


def _pose(t_ns: int, seq: int, body: str, x: float, y: float, h: float,
          half_m: float) -> TrackedPose:
    c, s = math.cos(h), math.sin(h)
    offs = ((half_m, 0.0), (-half_m, 0.0))
    tags = tuple((x + c * ox - s * oy, y + s * ox + c * oy) for ox, oy in offs)
    return TrackedPose(t_ns, seq, body, x, y, h, tags, offs)


def test_the_node_sends_each_boat_a_wrench_and_pushes_a_barge_at_rest(sc) -> None:  # type: ignore[no-untyped-def]
    node = ControllerNode(sc)
    barge = (2.0, -0.5, 0.0)  # on the first leg, 0.5 m to the right of the path
    boats = [(barge[0] + x, barge[1] + y, h) for x, y, h in boat_offsets(sc.marine, 3)]
    run, period = sc.run.run_id, round(1e9 / sc.controller.rate_hz)
    sent: list[tuple[str, object]] = []
    for k in range(1, 60):
        t = k * period
        node.on_message("", _pose(t - 1, k, "box", *barge, 1.1), t)
        for i, p in enumerate(boats, start=1):
            node.on_message("", _pose(t - 1, k, f"robot_{i}", *p, 0.55), t)
            node.on_message("", ForceReading(t - 1, k, i, 0.0), t)
        sent += node.on_timer("control", t)
    # once running, every boat's filter is the constant-velocity one and every command a wrench
    assert all(isinstance(node.est[f"robot_{i}"].model, ConstantVelocityModel) for i in (1, 2, 3))
    last = sent[-4:]
    wrenches = {m.robot_id: m for _, m in last if isinstance(m, WrenchCommand)}
    assert sorted(wrenches) == [1, 2, 3]
    assert [k for k, _ in last[:3]] == [keys.cmd(run, i) for i in (1, 2, 3)]
    status = last[-1][1]
    assert isinstance(status, ControllerStatus) and not status.holding and len(status.c) == 9
    # nothing measured on the fenders: the force law drives all three forward into the stern
    assert all(w.surge_n > 0.2 for w in wrenches.values())
    # to the right of the path: the law turns the barge left (T_obj > 0), the starboard
    # boat (robot 1, y < 0) pushes harder than the port one
    assert status.tau_d[2] > 0 and wrenches[1].surge_n > wrenches[3].surge_n
    assert np.isfinite([w.yaw_nm for w in wrenches.values()]).all()


# --- the floating object's terms (control.path (1a), (2e); offboard_controller.marine) ---

def test_the_floating_terms_are_off_by_default_and_change_nothing() -> None:
    from control.path import Path, PathParams, path_control
    arc = Path.chain(0, 0, 0, [("line", 2.0, 0.0), ("arc", 4.0, math.pi / 2)])
    for x, y, h in [(1.0, 0.3, 0.1), (2.5, -0.2, 0.4), (3.0, 0.5, -0.2)]:
        base = path_control(arc, x, y, h, PathParams(), 1.0)
        same = path_control(arc, x, y, h, PathParams(), 1.0, (0.1, -0.05, 0.3), 7.0)
        assert base.tau.tolist() == same.tau.tolist() and base.theta_d_rad == same.theta_d_rad


def test_yaw_damping_resists_only_the_turn_the_path_does_not_ask() -> None:
    from control.path import Path, PathParams, path_control
    arc = Path.chain(0, 0, 0, [("arc", 8.0, math.pi / 2)])
    x, y = arc.point_at(2.0)
    h = arc.heading_at(2.0)
    p0 = PathParams(k_h=3.0, f_obj_n=1.44, preview_m=0.0, friction_n=0.0, t_max_nm=10.0)
    p = replace(p0, k_omega=30.0)
    v = (0.15 * math.cos(h), 0.15 * math.sin(h))
    t0 = float(path_control(arc, x, y, h, p0, 2.0).tau[2])
    # turning with the arc (omega = kappa v): no damping torque
    ride = path_control(arc, x, y, h, p, 2.0, (*v, 0.15 / 8.0))
    assert float(ride.tau[2]) == pytest.approx(t0, abs=1e-12)
    # spinning 0.05 rad/s faster than the arc: -30 * 0.05 N m
    spin = path_control(arc, x, y, h, p, 2.0, (*v, 0.15 / 8.0 + 0.05))
    assert float(spin.tau[2]) == pytest.approx(t0 - 1.5)


def test_integral_cross_track_removes_a_current_s_offset() -> None:
    """e_CT under a cross current u_c, the object's heading at theta_D: eq. (2) alone holds
    the offset atan(u_c / U) / k_CT; with (2e) e_CT goes to 0 and the integral holds the
    crab angle."""
    from control.path import PathParams, ct_integral_step, desired_heading_pi
    u, u_c, dt = 0.15, 0.03, 0.1

    def settle(p: PathParams) -> tuple[float, float]:
        e, i = 0.0, 0.0
        for _ in range(int(600 / dt)):
            theta = desired_heading_pi(0.0, e, i, p.k_ct, p.ki_ct)
            e += (u * math.sin(theta) + u_c) * dt  # the current pushes the object left (+e)
            i = ct_integral_step(i, e, dt, p)
        return e, i

    e_p, _ = settle(PathParams(k_ct=0.5))
    assert e_p == pytest.approx(math.asin(u_c / u) / 0.5, rel=0.02)  # ~0.4 m
    e_i, i = settle(PathParams(k_ct=0.5, ki_ct=0.01, ct_int_max_rad=0.3))
    assert abs(e_i) < 0.01 and 0.01 * i == pytest.approx(math.asin(u_c / u), rel=0.02)


@settings(max_examples=60, deadline=None)
@given(st.floats(0.0, 3.0), st.floats(-2.0, 2.0), st.floats(-0.1, 0.1))
def test_fender_shares_stay_in_reach_and_give_the_torque_first(f_x: float, t_z: float,
                                                               y0: float) -> None:
    """Every share is a push within the boat's reach; the torque is what was asked, or as
    much of it as the boats on the turning side can give at full reach, less what the
    push's weight takes: with no push asked, one boat on lever l gives w^2 l^2 / (1 + w^2 l^2)
    of it, w = 3 / max |y| (0.76 for l = 0.3 m, max |y| = 0.5 m: the worst case here)."""
    from offboard_controller.marine import fender_shares
    ys, f_max = [y0 - 0.4, y0, y0 + 0.4], 1.7
    f = fender_shares(f_x, t_z, ys, f_max, torque_priority=3.0)
    assert all(0.0 <= v <= f_max for v in f)
    torque = -sum(fi * yi for fi, yi in zip(f, ys))
    # the most torque of this sign: every boat whose push turns that way at full reach
    reach = f_max * sum(max(0.0, -math.copysign(1.0, t_z) * y) for y in ys)
    assert abs(torque) >= 0.75 * min(abs(t_z), reach) - 1e-3
    assert abs(torque) <= abs(t_z) + 0.02 and torque * t_z >= -1e-3  # lam: a few mN m
    unbounded = np.linalg.pinv(np.vstack([np.ones(3), -np.array(ys)])) @ [f_x, t_z]
    if unbounded.min() > 0.0 and unbounded.max() < f_max:  # within reach: both as asked
        assert sum(f) == pytest.approx(f_x, abs=0.02)
        assert torque == pytest.approx(t_z, abs=0.02)


def test_every_boat_keeps_its_least_share_unless_the_push_is_smaller() -> None:
    """share_min_n: a boat keeps its fender loaded (its friction holds it on the stern)
    while the others turn the barge; when the push is smaller than the boats' least
    shares, the floor drops to an equal share of it (the torque still raises one boat)."""
    from offboard_controller.marine import fender_shares
    f = fender_shares(1.44, 0.8, [-0.4, 0.0, 0.4], 1.7, torque_priority=3.0, f_min_n=0.2)
    assert min(f) == pytest.approx(0.2, abs=1e-6) and f[0] == pytest.approx(1.7, abs=1e-3)
    assert fender_shares(1.44, 0.8, [-0.4, 0.0, 0.4], 1.7,
                          torque_priority=3.0)[2] == pytest.approx(0.0, abs=1e-6)
    low = fender_shares(0.3, 0.8, [-0.4, 0.0, 0.4], 1.7, torque_priority=3.0, f_min_n=0.2)
    assert min(low) == pytest.approx(0.1, abs=1e-6)  # 0.3 N / 3: the push's own share


def test_a_torque_beyond_the_unbounded_shares_is_given_by_the_turning_side() -> None:
    """Cutting the min-norm shares afterwards (the former allocation) asked the starboard
    boat for 1.48 N and gave 0.59 of 0.8 N m with a 1.96 N push; the bounded shares put
    it at its reach alone: 0.68 N m."""
    from offboard_controller.marine import fender_shares
    f = fender_shares(1.44, 0.8, [-0.4, 0.0, 0.4], 1.7, torque_priority=3.0)
    assert f == pytest.approx([1.7, 0.0, 0.0], abs=1e-3)
    assert 0.4 * f[0] > 0.6


def test_square_headings_keep_the_boats_square_to_the_barge_on_an_arc(sc) -> None:  # type: ignore[no-untyped-def]
    from control.architecture import ArchitectureParams, TickOutput, architecture_tick
    from control.hybrid import HybridState
    from control.path import Path
    fm = formation_for(sc)
    arc = Path.chain(0, 0, 0, [("arc", 8.0, math.pi / 2)])
    boats = [(x, y, 0.0) for x, y, _ in boat_offsets(sc.marine, 3)]

    def tick(p: ArchitectureParams) -> TickOutput:
        return architecture_tick(fm.cluster(), arc, p, HybridState(), (0.0, 0.0, 0.0),
                                 (0.0, 0.0, 0.0), boats, np.ones(3), 0.1, fm)[1]

    cfg = ControllerNode(sc).cfg  # the gains spread over the three boats
    assert cfg.rigid_headings is False
    square, rigid = tick(cfg), tick(replace(cfg, rigid_headings=True))
    assert square.c_d[-3:].tolist() == pytest.approx([0.0, 0.0, 0.0])
    assert all(p < -0.1 for p in rigid.c_d[-3:])  # (2d): behind a left turn, turned out right


def test_sideslip_compensation_makes_eq_2_a_course_law() -> None:
    """(2f): an object on the path's line, heading along it but drifting at beta, is asked
    to turn by -beta (k_beta = 1), so its course, not its heading, comes onto theta_D."""
    from control.path import Path, PathParams, path_control
    line = Path.polyline([(0.0, 0.0), (10.0, 0.0)])
    p = PathParams(k_beta=1.0, beta_max_rad=0.6, beta_speed_mps=0.05, law="paper")
    beta = -0.3  # sliding right at 0.3 rad
    v = (0.15 * math.cos(beta), 0.15 * math.sin(beta), 0.0)
    out = path_control(line, 2.0, 0.0, 0.0, p, None, v)
    assert out.theta_d_rad == pytest.approx(0.3)
    assert path_control(line, 2.0, 0.0, 0.0, replace(p, k_beta=0.5), None, v).theta_d_rad \
        == pytest.approx(0.15)
    # at rest the velocity's direction means nothing: no compensation
    assert path_control(line, 2.0, 0.0, 0.0, p, None, (0.0, 0.0, 0.0)).theta_d_rad == 0.0


@settings(max_examples=40, deadline=None)
@given(st.floats(0.02, 0.3), st.floats(-0.5, 0.5).filter(lambda k: abs(k) > 1e-3))
def test_the_crab_angle_ff_balances_sway_drag_with_the_centripetal_force(u: float,
                                                                        kappa: float) -> None:
    """(2g): at v = U tan|beta_ff| the barge's sway drag is m U^2 |kappa|, and beta_ff
    points the heading into the turn (the body slides to the outside)."""
    from control.path import PathParams, crab_angle_ff
    p = PathParams(crab_mass_kg=242.0, crab_y_v=4.8, crab_y_vv=96.0, beta_max_rad=1.5)
    b = crab_angle_ff(kappa, u, p)
    v = u * math.tan(abs(b))
    assert 4.8 * v + 96.0 * v * v == pytest.approx(242.0 * u * u * abs(kappa), rel=1e-9)
    assert b * kappa < 0
    assert abs(crab_angle_ff(kappa, u, replace(p, beta_max_rad=0.1))) <= 0.1


@settings(max_examples=60, deadline=None)
@given(st.floats(-1e6, 1e6), st.floats(0.0, 3.0), st.floats(-5.0, 5.0),
       st.sampled_from([0.0, 1e-9, 1e-4, float("nan"), float("inf"), 1e308]))
def test_fender_shares_never_raise_when_the_boats_share_one_y(y: float, f_x: float, t_z: float,
                                                              spread: float) -> None:
    """A tracker outlier can put the estimated boats on one y (A A^T singular): the push
    alone is shared, nothing raises, nothing is negative or NaN."""
    from offboard_controller.marine import fender_shares
    f = fender_shares(f_x, t_z, [y, y + spread, y], 1.7, torque_priority=3.0)
    assert len(f) == 3 and all(math.isfinite(v) and v >= 0.0 for v in f)
    if not spread < 1e-3 or not math.isfinite(spread):
        return
    assert f == pytest.approx([f_x / 3] * 3)


def test_a_stalled_barge_is_held_by_the_node_s_own_supervisor(sc) -> None:  # type: ignore[no-untyped-def]
    """The marine tick hands the stall to ControllerNode._supervise_stall: a barge that does
    not move while the boats push gets the node's stall hold, its retry count and reason,
    and the hold's status reports path_done through the node (_done)."""
    from control.progress import StallParams
    node = ControllerNode(sc, StallParams(window_s=2.0, progress_m=0.15, retries=1,
                                          backoff_s=1.0))
    barge = (2.0, 0.0, 0.0)
    boats = [(barge[0] + x, barge[1] + y, h) for x, y, h in boat_offsets(sc.marine, 3)]
    period = round(1e9 / sc.controller.rate_hz)
    held: list[ControllerStatus] = []
    for k in range(1, 80):
        t = k * period
        node.on_message("", _pose(t - 1, k, "box", *barge, 1.1), t)
        for i, p in enumerate(boats, start=1):
            node.on_message("", _pose(t - 1, k, f"robot_{i}", *p, 0.55), t)
            node.on_message("", ForceReading(t - 1, k, i, 1.0), t)  # pushing, going nowhere
        held += [m for _, m in node.on_timer("control", t)
                 if isinstance(m, ControllerStatus) and m.holding]
    reasons = {s.hold_reason.split(" (")[0] for s in held
               if s.hold_reason.startswith("stalled")}
    assert node.stalls >= 1 and reasons, [s.hold_reason for s in held][-3:]
    assert all(s.path_done is False for s in held)
    from control.architecture import ArchitectureState
    # the law restarted, its progress kept
    assert isinstance(node.state, ArchitectureState) and node.state.progress_m is not None
