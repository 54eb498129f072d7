import itertools
import math

import numpy as np
import pytest
from scipy.optimize import linprog

from control.cluster_n import NRobotCluster
from control.setpoints import (
    ConvexObject,
    InfeasiblePushError,
    PushDemand,
    SetpointParams,
    blocked_by,
    plan_setpoints,
    replan,
    torque_authority,
)

P = SetpointParams()
TRACTION = 82.4  # N: mu_traction 0.6 * 14 kg * g, the paper scenario's robot
REAR = 3  # ConvexObject.rectangle: the x = -length/2 face, pushed toward +x
TRAPEZOID = ConvexObject(((-0.5, -1.0), (0.6, -0.6), (0.6, 0.6), (-0.5, 1.0)))
HEXAGON = ConvexObject(tuple((math.cos(a), math.sin(a)) for a in np.arange(6) * math.pi / 3))


def greedy_authority(levers, force, fmax):
    """Independent closed form for one face pushed along its normal: sum f = F, so the most
    torque either way loads the longest levers on that side first."""
    out = []
    for sign in (1.0, -1.0):
        left, total = force, 0.0
        for r in sorted(levers, key=lambda r: -sign * r):
            f = min(fmax, left)
            total += sign * r * f
            left -= f
        out.append(total)
    return out


def lp_authority(obj, force, contacts, fmax):
    """Independent LP of max t: both allocations, sum f n = F x_hat, torques >= t either way."""
    n = len(contacts)
    g = obj.centroid_m()
    normals, levers = [], []
    for face, s in contacts:
        fc = obj.face(face)
        px, py = fc.point(s)
        normals.append(fc.normal)
        levers.append((px - g[0]) * fc.normal[1] - (py - g[1]) * fc.normal[0])
    nx, ny, r = (np.array(v) for v in (*zip(*normals), levers))
    z = np.zeros(n)
    a_eq = np.array([[*nx, *z, 0], [*ny, *z, 0], [*z, *nx, 0], [*z, *ny, 0]])
    a_ub = np.array([[*-r, *z, 1], [*z, *r, 1]])
    res = linprog(np.r_[np.zeros(2 * n), -1.0], A_ub=a_ub, b_ub=[0, 0], A_eq=a_eq,
                  b_eq=[force, 0, force, 0], bounds=[(0, fmax)] * (2 * n) + [(None, None)])
    return -res.fun if res.status == 0 else -math.inf


def assert_within_margins(obj, plan, params=P):
    for c in plan.contacts:
        length = obj.face(c.face).length_m
        assert params.margin_m - 1e-9 <= c.s_m <= length - params.margin_m + 1e-9
    for a, b in itertools.pairwise(plan.contacts):
        if a.face == b.face:
            assert b.s_m - a.s_m >= params.spacing_m - 1e-7


@pytest.mark.parametrize("force", [60.0, 98.0])
def test_two_robots_on_one_face_are_symmetric_with_equal_authority(force):
    box = ConvexObject.rectangle(0.6, 1.6, pushable=(REAR,))
    plan = plan_setpoints(box, PushDemand(force), [TRACTION] * 2)
    (x0, y0), (x1, y1) = (c.point_m for c in plan.contacts)
    assert x0 == x1 == pytest.approx(-0.3)
    assert y0 == pytest.approx(-y1, abs=1e-6)
    assert y0 == pytest.approx(0.8 - P.margin_m, abs=1e-6)  # as far apart as the corners allow
    assert plan.torque_ccw_nm == pytest.approx(plan.torque_cw_nm, rel=1e-6)
    arm = 0.8 - P.margin_m  # closed form: one robot alone, or both with the second maxed
    expected = force * arm if force <= TRACTION else (2 * TRACTION - force) * arm
    assert plan.torque_authority_nm == pytest.approx(expected, rel=1e-6)
    # the paper's cluster set point follows: robot 0 at +y, theta_c = 0, d = half the spacing
    np.testing.assert_allclose(plan.c_d, [-0.3 - P.standoff_m, 0, 0, arm, 0, 0], atol=1e-6)
    np.testing.assert_allclose(NRobotCluster(2).inverse(plan.c_d), plan.robot_poses, atol=1e-9)
    assert sum(plan.forces_straight_n) == pytest.approx(force)
    assert plan.peak_load_frac == pytest.approx(force / 2 / TRACTION, rel=1e-6)


def test_two_robots_choose_the_rear_face_among_all():
    plan = plan_setpoints(ConvexObject.rectangle(0.6, 1.6), PushDemand(98.0), [TRACTION] * 2)
    assert [c.face for c in plan.contacts] == [REAR, REAR]


@pytest.mark.parametrize("force", [60.0, 98.0])
def test_three_robots_long_box_middle_at_centre_outer_spread(force):
    # 98 N > one robot's traction: the middle robot's lever enters the authority, so the
    # max-min puts it at 0; at 60 N the straight-push tie-break does (equal loads)
    box = ConvexObject.rectangle(0.6, 3.0, pushable=(REAR,))
    plan = plan_setpoints(box, PushDemand(force), [TRACTION] * 3)
    ys = [c.point_m[1] for c in plan.contacts]
    outer = 1.5 - P.margin_m
    assert ys[0] == pytest.approx(outer, abs=1e-5) and ys[2] == pytest.approx(-outer, abs=1e-5)
    assert abs(ys[1]) < 0.01
    assert plan.peak_load_frac == pytest.approx(force / 3 / TRACTION, rel=1e-4)
    assert_within_margins(box, plan)
    assert plan.torque_ccw_nm == pytest.approx(plan.torque_cw_nm, rel=1e-4)


def test_losing_one_of_four_robots_replans_for_three():
    box = ConvexObject.rectangle(1.2, 2.0)
    demand = PushDemand(150.0, torque_nm=20.0)
    traction = [TRACTION] * 4
    full = plan_setpoints(box, demand, traction)
    assert full.robots == (0, 1, 2, 3) and full.torque_authority_nm >= 20.0
    three = replan(box, demand, traction, surviving=[0, 1, 3])
    assert three.robots == (0, 1, 3) and [c.robot for c in three.contacts] == [0, 1, 3]
    assert three.torque_authority_nm >= 20.0
    assert sum(three.forces_straight_n) == pytest.approx(150.0, rel=1e-6)
    assert max(three.forces_ccw_n + three.forces_cw_n) <= TRACTION + 1e-6
    assert three.c_d is not None and len(three.c_d) == 9
    assert_within_margins(box, three)
    # two left: 164.8 N of traction still gives 150 N, but only ~11.5 N m of authority
    with pytest.raises(InfeasiblePushError, match="below the 20.0 N m") as err:
        replan(box, demand, traction, surviving=[1, 3])
    best = err.value.best_plan
    assert best is not None and best.robots == (1, 3)
    assert best.torque_authority_nm == pytest.approx((2 * TRACTION - 150.0) * (1.0 - P.margin_m),
                                                     rel=1e-5)


@pytest.mark.parametrize("obj, n", [(HEXAGON, 3), (TRAPEZOID, 3),
                                    (ConvexObject.rectangle(1.0, 1.4), 4)])
def test_no_contact_within_the_corner_margin(obj, n):
    params = SetpointParams(corner_margin_m=0.3)
    plan = plan_setpoints(obj, PushDemand(100.0), [TRACTION] * n, params)
    assert_within_margins(obj, plan, params)
    assert min(c.s_m for c in plan.contacts) >= 0.3 - 1e-9


def test_corner_margin_below_half_the_plate_is_rejected():
    with pytest.raises(ValueError, match="corner_margin_m: expected >= half the plate width"):
        SetpointParams(plate_width_m=0.45, corner_margin_m=0.2)


def test_force_beyond_total_traction_is_a_clear_error():
    box = ConvexObject.rectangle(0.6, 1.6)
    with pytest.raises(InfeasiblePushError, match=r"push force 200.0 N exceeds the total "
                                                  r"traction of robots \[0, 1\] \(164.8 N\)"):
        plan_setpoints(box, PushDemand(200.0), [TRACTION] * 2)
    # enough traction, but the only pushable face pushes sideways
    side_only = ConvexObject.rectangle(0.6, 1.6, pushable=(0,))
    with pytest.raises(InfeasiblePushError, match="no placement of 2 robots on faces"):
        plan_setpoints(side_only, PushDemand(50.0), [TRACTION] * 2)


def test_optimum_is_at_least_a_grid_search_on_one_face():
    box = ConvexObject.rectangle(0.6, 3.0, pushable=(REAR,))
    force = 98.0
    plan = plan_setpoints(box, PushDemand(force), [TRACTION] * 3)
    grid = np.linspace(P.margin_m, 3.0 - P.margin_m, 21)
    best = -math.inf
    for s in itertools.combinations(grid, 3):
        if min(np.diff(s)) >= P.spacing_m:
            levers = [-(1.5 - si) for si in s]  # r = -y, y = 1.5 - s on the rear face
            best = max(best, min(greedy_authority(levers, force, TRACTION)))
    assert plan.torque_authority_nm >= best - 1e-6


def test_optimum_is_at_least_a_grid_search_over_faces_and_positions():
    force, n = 120.0, 2
    plan = plan_setpoints(TRAPEZOID, PushDemand(force), [TRACTION] * n)
    best = -math.inf
    for faces in itertools.combinations_with_replacement((0, 2, 3), n):
        grids = [np.linspace(P.margin_m, TRAPEZOID.face(f).length_m - P.margin_m, 5)
                 for f in faces]
        for s in itertools.product(*grids):
            if faces[0] == faces[1] and s[1] - s[0] < P.spacing_m:
                continue
            best = max(best, lp_authority(TRAPEZOID, force, list(zip(faces, s)), TRACTION))
    assert best > 0
    assert plan.torque_authority_nm >= best - 1e-6


def test_torque_authority_lp_matches_the_closed_form_on_one_face():
    box = ConvexObject.rectangle(0.6, 1.6)
    for s, force in (((0.3, 1.0), 60.0), ((0.225, 0.8, 1.375), 130.0), ((0.5,), 40.0)):
        levers = [-(0.8 - si) for si in s]
        got = torque_authority(box, PushDemand(force), [(REAR, si) for si in s],
                               [TRACTION] * len(s))
        np.testing.assert_allclose(got, greedy_authority(levers, force, TRACTION), atol=1e-9)


def test_mean_lever_arm_matches_numeric_integration():
    for obj in (TRAPEZOID, HEXAGON, ConvexObject(((0, 0), (2, 0), (0, 1)))):
        xs, ys = np.array(obj.vertices_m).T
        gx, gy = obj.centroid_m()
        h = 2e-3
        px, py = np.meshgrid(np.arange(xs.min(), xs.max(), h) + h / 2,
                             np.arange(ys.min(), ys.max(), h) + h / 2)
        inside = np.ones(px.shape, bool)
        for k in range(obj.n_faces):
            f = obj.face(k)
            inside &= (px - f.start_m[0]) * f.normal[0] + (py - f.start_m[1]) * f.normal[1] >= 0
        numeric = np.hypot(px - gx, py - gy)[inside].mean()
        assert obj.mean_lever_arm_m() == pytest.approx(numeric, rel=2e-3)


def test_bad_polygons_are_clear_errors():
    with pytest.raises(ValueError, match="counter-clockwise"):
        ConvexObject(((0, 0), (0, 1), (1, 1), (1, 0)))  # clockwise
    with pytest.raises(ValueError, match="convex"):
        ConvexObject(((0, 0), (2, 0), (1, 0.2), (2, 2), (0, 2)))  # a notch
    with pytest.raises(ValueError, match="pushable"):
        ConvexObject.rectangle(1, 1, pushable=(4,))


def test_unequal_traction_finds_the_interior_optimum():
    # robot 0 (60 N) at the +y margin, robot 1 (100 N) at -a: T_ccw = 98 a, T_cw = 60 * 0.575 -
    # 38 a; equal at a = 34.5 / 136, off any grid and away from the margin
    box = ConvexObject.rectangle(0.6, 1.6, pushable=(REAR,))
    plan = plan_setpoints(box, PushDemand(98.0), [60.0, 100.0])
    a = 60.0 * (0.8 - P.margin_m) / 136.0
    assert plan.contacts[0].point_m[1] == pytest.approx(0.8 - P.margin_m, abs=1e-6)
    assert plan.contacts[1].point_m[1] == pytest.approx(-a, abs=5e-3)
    assert plan.torque_authority_nm == pytest.approx(98.0 * a, rel=2 * P.tie_tol)
    # one robot: a plan with no cluster (and no authority: its torque has one sign only)
    one = plan_setpoints(box, PushDemand(50.0), [TRACTION])
    assert one.c_d is None and one.torque_authority_nm == pytest.approx(0.0, abs=1e-9)


# ---- blocked stretches (issue 13: re-plan around a lost robot's body) ------------------

LONG = ConvexObject.rectangle(0.6, 2.4, pushable=(0, 2, 3))  # four_lose_one.toml's box
LONG_DEMAND = PushDemand(156.96, 5.0)
LONG_TRACTION = [85.347] * 4
BODY = (0.497, P.standoff_m)  # robot width and plate front to centre: blocked_by's geometry


def clear_of(plan, blocked, params=P):
    """Every plate centre at least e from every blocked stretch on its face."""
    e = params.blocked_margin_m
    for c in plan.contacts:
        for f, lo, hi in blocked:
            if f == c.face:
                assert c.s_m <= lo - e + 1e-8 or c.s_m >= hi + e - 1e-8, (c, (f, lo, hi))


def grid_best_on_rear(obj, force, n, blocked, fmax=TRACTION, points=25):
    """Independent max-min authority over a grid of the rear face's free positions (the free
    intervals' ends included), with the closed form for one face (lever r = s - L/2)."""
    half = obj.face(REAR).length_m / 2
    e = P.blocked_margin_m
    grid = set(np.linspace(P.margin_m, 2 * half - P.margin_m, points).tolist())
    grid |= {v for _, lo, hi in blocked for v in (lo - e, hi + e)}
    grid = sorted(s for s in grid if P.margin_m <= s <= 2 * half - P.margin_m
                  and all(s <= lo - e + 1e-12 or s >= hi + e - 1e-12 for _, lo, hi in blocked))
    best = -math.inf
    for s in itertools.combinations(grid, n):
        if n == 1 or min(np.diff(s)) >= P.spacing_m - 1e-12:
            best = max(best, min(greedy_authority([si - half for si in s], force, fmax)))
    return best


@pytest.mark.parametrize("lost", [0, 1])  # the +y corner robot, a middle one
def test_replan_for_three_keeps_clear_of_the_lost_robots_body(lost):
    full = plan_setpoints(LONG, LONG_DEMAND, LONG_TRACTION)
    assert [round(c.s_m, 3) for c in full.contacts] == [0.225, 0.772, 1.628, 2.175]
    body = full.robot_poses[3 * lost:3 * lost + 3]
    blocked = blocked_by(LONG, [body], *BODY)
    s_body = full.contacts[lost].s_m
    assert blocked == (pytest.approx((REAR, max(s_body - 0.2485, 0.0), s_body + 0.2485)),)
    survivors = [i for i in range(4) if i != lost]
    free = replan(LONG, LONG_DEMAND, LONG_TRACTION, survivors)
    plan = replan(LONG, LONG_DEMAND, LONG_TRACTION, survivors, blocked=blocked)
    assert plan.robots == tuple(survivors)
    clear_of(plan, blocked)
    assert_within_margins(LONG, plan)
    # the unblocked re-plan puts the middle robot at the centre, inside the body's reach
    assert [round(c.s_m, 3) for c in free.contacts] == [0.225, 1.2, 2.175]
    with pytest.raises(AssertionError):
        clear_of(free, blocked)
    # the reported authority is the exact LP's at the plan's contacts ...
    contacts = [(c.face, c.s_m) for c in plan.contacts]
    assert plan.torque_authority_nm == pytest.approx(
        lp_authority(LONG, LONG_DEMAND.force_n, contacts, 85.347), rel=1e-9)
    # ... the best the free positions allow (to the straight-push tie-break's tie_tol), and
    # less than without the body
    best = grid_best_on_rear(LONG, LONG_DEMAND.force_n, 3, blocked, fmax=85.347)
    assert plan.torque_authority_nm >= (1 - P.tie_tol) * best - 1e-6
    assert plan.torque_authority_nm < free.torque_authority_nm - 5.0
    # the closed form of the clockwise authority the body leaves: the two robots on the
    # -lever side at their least levers (r = s - 1.2), the first at full traction: corner
    # lost, packed from the body's edge (r = -0.428, 0.119); middle lost, the corner robot
    # (r = -0.975) and the next one spacing past the body (r = 0.119)
    r1 = {0: -0.428, 1: -0.975}[lost]
    expected = -(r1 * 85.347 + 0.119 * (156.96 - 85.347))
    assert expected * (1 - P.tie_tol) - 1e-6 <= plan.torque_authority_nm <= expected + 1e-6
    assert best <= expected + 1e-6


def test_a_blocked_stretch_changes_nothing_where_it_cannot_matter():
    box = ConvexObject.rectangle(0.6, 1.6, pushable=(REAR,))
    base = plan_setpoints(box, PushDemand(60.0), [TRACTION] * 2)
    # on a face nobody may push: the same search, bit for bit
    same = plan_setpoints(box, PushDemand(60.0), [TRACTION] * 2, blocked=[(1, 0.2, 0.9)])
    assert same.contacts == base.contacts and same.robot_poses.tobytes() == base.robot_poses.tobytes()
    assert (same.torque_ccw_nm, same.torque_cw_nm) == (base.torque_ccw_nm, base.torque_cw_nm)
    # a body between the two plates at the corner margins: the same optimum
    mid = plan_setpoints(box, PushDemand(60.0), [TRACTION] * 2, blocked=[(REAR, 0.7, 0.9)])
    np.testing.assert_allclose([c.s_m for c in mid.contacts], [c.s_m for c in base.contacts],
                               atol=1e-7)
    assert mid.torque_authority_nm == pytest.approx(base.torque_authority_nm, rel=1e-9)
    # replan with no stretch is today's replan
    a = replan(LONG, LONG_DEMAND, LONG_TRACTION, [0, 2, 3])
    b = replan(LONG, LONG_DEMAND, LONG_TRACTION, [0, 2, 3], blocked=())
    assert a.contacts == b.contacts and a.c_d is not None and b.c_d is not None
    assert a.c_d.tobytes() == b.c_d.tobytes()


def test_blocked_plan_is_at_least_a_grid_search_over_the_free_positions():
    box = ConvexObject.rectangle(0.6, 3.0, pushable=(REAR,))
    for blocked in ([(REAR, 1.3, 1.7)], [(REAR, 0.0, 0.5), (REAR, 2.1, 2.4)]):
        plan = plan_setpoints(box, PushDemand(98.0), [TRACTION] * 3, blocked=blocked)
        clear_of(plan, blocked)
        assert_within_margins(box, plan)
        best = grid_best_on_rear(box, 98.0, 3, blocked)
        assert plan.torque_authority_nm >= (1 - P.tie_tol) * best - 1e-6


def test_whole_face_blocked_is_infeasible_and_names_the_face():
    box = ConvexObject.rectangle(0.6, 1.6, pushable=(REAR,))
    # one body at the middle of the paper's face leaves one place near each corner
    one_each = plan_setpoints(box, PushDemand(60.0), [TRACTION] * 2, blocked=[(REAR, 0.55, 1.05)])
    assert [c.s_m for c in one_each.contacts] == pytest.approx([0.225, 1.375], abs=1e-7)
    with pytest.raises(InfeasiblePushError, match="no placement of 3 robots on faces"):
        plan_setpoints(box, PushDemand(60.0), [TRACTION] * 3, blocked=[(REAR, 0.55, 1.05)])
    with pytest.raises(InfeasiblePushError,
                       match=r"face 3 is blocked along its whole length \(0.300-1.300 m\)"):
        replan(box, PushDemand(60.0), [TRACTION] * 3, [0, 2], blocked=[(REAR, 0.3, 1.3)])


def test_bad_blocked_stretches_are_clear_errors():
    box = ConvexObject.rectangle(0.6, 1.6)
    for bad in ((4, 0.1, 0.2), (3, 0.5, 0.2), (3, math.nan, 0.2), (True, 0.1, 0.2), (3, 0.1)):
        with pytest.raises(ValueError, match=r"blocked\[0\]: expected \(face in 0..3"):
            plan_setpoints(box, PushDemand(60.0), [TRACTION] * 2, blocked=[bad])
    with pytest.raises(ValueError, match=r"poses_obj\[1\]: expected finite \(x_m, y_m, heading_rad\)"):
        blocked_by(box, [(0.0, 0.0, 0.0), (0.0, math.inf, 0.0)], *BODY)
    with pytest.raises(ValueError, match="standoff_m: expected a finite value >= 0"):
        blocked_by(box, [], 0.497, -0.1)


def test_blocked_by_projects_the_robots_footprint_on_the_face_it_touches():
    box = ConvexObject.rectangle(0.6, 1.6)
    w, d = BODY
    # square on the rear face at y = 0.4 (s = 0.4), plate front 1 cm off: its width
    assert blocked_by(box, [(-0.3 - d - 0.01, 0.4, 0.0)], w, d) == (
        pytest.approx((REAR, 0.4 - w / 2, 0.4 + w / 2)),)
    # 10 cm back, or turned away: on no face
    assert blocked_by(box, [(-0.3 - d - 0.1, 0.4, 0.0)], w, d) == ()
    assert blocked_by(box, [(-0.3 - d, 0.4, math.pi)], w, d) == ()
    # turned 30 deg with its plate's front on the face: the rectangle's corners' shadow
    h = math.radians(30.0)
    c = (-0.3 - d * math.cos(h), 0.1 - d * math.sin(h))
    corners = [(c[0] + a * math.cos(h) - b * math.sin(h), c[1] + a * math.sin(h) + b * math.cos(h))
               for a in (-d, d) for b in (-w / 2, w / 2)]
    s = [0.8 - y for _, y in corners]  # the rear face runs from y = 0.8 down
    assert blocked_by(box, [(*c, h)], w, d) == (pytest.approx((REAR, min(s), max(s))),)
    # square behind the rear face's -y end, its front 2 cm past the corner: the rear face's
    # end is blocked (clipped to the face), and the side's corner point
    got = blocked_by(box, [(-0.3 - d, -0.8 - 0.02, 0.0)], w, d)
    assert got == (pytest.approx((0, 0.0, 0.0)), pytest.approx((REAR, 1.62 - w / 2, 1.6)))
    # heading into the corner at 45 deg, front on it: both faces
    q = math.sqrt(0.5) * d
    got = blocked_by(box, [(-0.3 - q, -0.8 - q, math.pi / 4)], w, d)
    a = q + w / 2 * math.sqrt(0.5)
    assert got == (pytest.approx((0, 0.0, a - q)), pytest.approx((REAR, 1.6 + q - a, 1.6)))


def test_the_task_accepts_the_survivors_contacts_around_the_body():
    # the symptom (tests/control/test_task.py: a survivor's contact pose 0.43 m
    # from the body fails the approach plan) is gone when the re-plan knows the body
    from control.task import TaskInputs, TaskParams, mission_from_plan, task_start
    box = ConvexObject.rectangle(0.6, 2.4, pushable=(REAR,))
    demand, traction = PushDemand(98.0, 5.0), [TRACTION] * 4
    m4 = mission_from_plan(box, plan_setpoints(box, demand, traction))
    body = m4.contact_poses_obj[1]
    survivors = [0, 2, 3]
    here = tuple(m4.contact_poses_obj[i] for i in survivors)
    inp = TaskInputs(0.0, (0.0, 0.0, 0.0), here, (True,) * 3, (True,) * 3)
    for blocked, phase in (((), "FAILED"), (blocked_by(box, [body], *BODY), "APPROACH")):
        m3 = mission_from_plan(box, replan(box, demand, traction, survivors, blocked=blocked))
        st = task_start(m3, inp, TaskParams(), obstacles_world=[body[:2]])
        assert st.phase == phase, st.transition_reason
