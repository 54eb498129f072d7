import dataclasses
import math

import numpy as np
import pytest

from control.approach import inflate_polygon, signed_distance_m
from control.geometry import from_frame, to_frame, wrap_angle
from control.setpoints import ConvexObject, PushDemand, plan_setpoints, replan
from control.task import (
    Mission,
    TaskInputs,
    TaskParams,
    mission_from_plan,
    standoff_poses,
    task_start,
    task_step,
)

BOX = ConvexObject.rectangle(0.6, 1.6, pushable=(3,))
DEMAND = PushDemand(98.0, 5.0)
TRACTION = [82.4] * 3  # N: the paper scenario's robots
P = TaskParams()
AP = P.approach
MISSION = mission_from_plan(BOX, plan_setpoints(BOX, DEMAND, TRACTION))
STAND = standoff_poses(MISSION, P)
GROWN = inflate_polygon(BOX.vertices_m, AP.inflation_m, AP.arc_step_rad)
OBJ = (1.0, 2.0, 0.3)  # the box's world pose: every test goes through the frame change
FAR = ((-3.0, 1.5, 0.0), (-3.5, 0.0, 0.0), (-3.0, -1.5, 0.0))  # in {O}, behind the box
DT = 0.1


def world(poses_obj, obj=OBJ):
    return tuple(from_frame(*q, frame=obj) for q in poses_obj)


def inputs(t, poses_obj, contact=(False,) * 3, alive=(True,) * 3, done=False, obj=OBJ):
    return TaskInputs(t, obj, world(poses_obj, obj), tuple(contact), tuple(alive), done)


def run(st, t0, t1, poses_obj, p=P, **kw):
    """Step at DT from t0 to t1 (inclusive) with fixed inputs; the outputs and the events."""
    outs, events = [], []
    for k in range(round((t1 - t0) / DT) + 1):
        st, out = task_step(st, inputs(t0 + k * DT, poses_obj, **kw), p)
        outs.append((t0 + k * DT, out))
        events += out.events
    return st, outs, events


def engaging(t=0.0):
    """A mission whose robots are at their standoff poses: ENGAGE after a few ticks."""
    st = task_start(MISSION, inputs(t, FAR), P)
    st, outs, _ = run(st, t, t + 3 * DT, STAND)
    assert st.phase == "ENGAGE"
    return st, outs[-1][0] + DT


def transporting():
    st, t = engaging()
    st, outs, _ = run(st, t, t + P.contact_debounce_s + P.ramp_s + 2 * DT,
                      MISSION.contact_poses_obj, contact=(True,) * 3)
    assert st.phase == "TRANSPORT"
    return st, outs[-1][0] + DT


def test_the_standoff_pose_is_behind_the_contact_pose_and_outside_the_grown_box():
    for c, s in zip(MISSION.contact_poses_obj, STAND):
        assert s[2] == c[2] == 0.0 and s[1] == c[1]
        assert c[0] - s[0] == pytest.approx(P.approach_gap_m)
        assert signed_distance_m(s[:2], GROWN) > 0.0


def test_approach_done_starts_engage_and_not_before():
    st = task_start(MISSION, inputs(0.0, FAR), P)
    assert st.phase == "APPROACH" and st.transition_reason.startswith("mission start: 3 robots")
    off = [(x, y, th + 0.1) for x, y, th in STAND]  # there, but facing 0.1 rad off
    st, outs, _ = run(st, 0.0, 1.0, off)
    assert st.phase == "APPROACH"
    assert all(o.kind == "track" and o.command[0] == 0.0 and o.command[1] < 0.0
               for o in outs[-1][1].robots if o.mode == "approach")  # turning to the face
    st, outs, events = run(st, 1.1, 1.4, STAND)
    assert st.phase == "ENGAGE" and st.transition_reason == "all robots at their standoff poses"
    assert sorted(e for e in events if e.endswith("at its standoff pose")) == [
        f"robot_{i}: at its standoff pose" for i in range(3)]
    assert "APPROACH -> ENGAGE: all robots at their standoff poses" in events
    out = outs[-1][1]
    assert [o.kind for o in out.robots] == ["creep"] * 3 and out.force_scale == 0.0
    for o, c in zip(out.robots, world(MISSION.contact_poses_obj)):
        assert o.command == pytest.approx((P.creep_mps, 0.0), abs=1e-9)
        assert o.target_world == pytest.approx(c)  # it should stop at the contact pose


def test_a_robot_waits_at_its_start_until_the_robots_it_waits_for_arrive():
    # crossing paths (control.approach.plan_approach's example): robot 1 waits for robot 0
    m = Mission((0, 1), BOX.vertices_m, ((-0.65, 0.3, 0.0), (-0.65, -0.3, 0.0)))
    starts = ((-3.0, -1.0, 0.0), (-3.0, 1.2, 0.0))
    c2 = dict(contact=(False,) * 2, alive=(True,) * 2)
    st = task_start(m, inputs(0.0, starts, **c2), P)
    assert [r.mode for r in st.robots] == ["approach", "wait"] and st.robots[1].wait_for == (0,)
    stand = standoff_poses(m, P)
    st, outs, _ = run(st, 0.0, 1.0, (stand[0][:2] + (0.5,), starts[1]), **c2)  # 0 not aligned
    assert [r.mode for r in st.robots] == ["approach", "wait"]
    assert outs[-1][1].robots[1].kind == "hold" and outs[-1][1].robots[1].command == (0.0, 0.0)
    st, outs, events = run(st, 1.1, 1.2, (stand[0], starts[1]), **c2)
    assert "robot_1: leaves (robot_0 arrived)" in events
    assert [r.mode for r in st.robots] == ["arrived", "approach"]
    assert outs[-1][1].robots[1].kind == "track" and outs[-1][1].robots[1].command != (0.0, 0.0)


def test_contact_counts_once_it_has_read_true_for_the_debounce_time():
    st, t = engaging()
    flicker = {0: lambda k: True, 1: lambda k: k != 1, 2: lambda k: False}
    modes = []
    for k in range(8):
        st, _ = task_step(st, inputs(t + k * DT, MISSION.contact_poses_obj,
                                     contact=[flicker[i](k) for i in range(3)]), P)
        modes.append([r.mode for r in st.robots])
    # robot 0: true from k = 0, counts at k = 2 (0.2 s); robot 1: reset at k = 1, counts at k = 4
    assert [m[0] for m in modes[:3]] == ["creep", "creep", "contact"]
    assert [m[1] for m in modes[:5]] == ["creep"] * 4 + ["contact"]
    assert all(m[2] == "creep" for m in modes) and st.phase == "ENGAGE"


def test_the_force_ramp_reaches_one_in_the_ramp_time_then_transport():
    st, t = engaging()
    st, outs, events = run(st, t, t + 4.0, MISSION.contact_poses_obj, contact=(True,) * 3)
    t_ramp = next(tt for tt, o in outs if "all robots in contact: force ramp" in o.events)
    assert t_ramp == pytest.approx(t + P.contact_debounce_s)
    ramp = [(tt, o) for tt, o in outs if tt >= t_ramp - 1e-9]
    for tt, o in ramp:
        expect = min(1.0, (tt - t_ramp) / P.ramp_s)
        assert o.force_scale == pytest.approx(expect, abs=1e-9)
        assert o.phase == ("TRANSPORT" if expect >= 1.0 - 1e-9 else "ENGAGE")
        assert all(r.kind == "hybrid" and r.command is None for r in o.robots)
    assert "ENGAGE -> TRANSPORT: force ramp complete (2.0 s)" in events


def test_a_robot_losing_contact_in_transport_reengages_alone_and_the_push_resumes():
    st, t = transporting()
    lost1 = (True, False, True)
    st, outs, _ = run(st, t, t + P.lost_debounce_s - DT, MISSION.contact_poses_obj, contact=lost1)
    assert st.phase == "TRANSPORT"  # not yet: the debounce
    st, out = task_step(st, inputs(t + P.lost_debounce_s, MISSION.contact_poses_obj,
                                   contact=lost1), P)
    assert st.phase == "REENGAGE" and st.transition_reason == "robot_1: contact lost for 1.0 s"
    assert out.force_scale == 0.0
    assert [o.kind for o in out.robots] == ["hold", "track", "hold"]
    assert out.robots[0].command == out.robots[2].command == (0.0, 0.0)
    back = out.robots[1]
    bx, by, bth = to_frame(*back.target_world, frame=OBJ)
    c = MISSION.contact_poses_obj[1]
    assert by == pytest.approx(c[1]) and bth == pytest.approx(c[2])  # straight back, same heading
    assert c[0] - bx >= P.reengage_backoff_m - 1e-9 and signed_distance_m((bx, by), GROWN) > 0
    # backed off: it plans its way back to the standoff pose around the others
    poses = list(MISSION.contact_poses_obj)
    poses[1] = (bx, by, bth)
    t1 = t + P.lost_debounce_s + DT
    st, outs, events = run(st, t1, t1 + DT, poses, contact=lost1)
    assert "robot_1: backed off the face" in events
    assert "robot_1: drives back to its standoff pose" in events
    # the standoff pose is behind it, within three arrival tolerances (it backed off past
    # it): reached at once (control.approach.track), and all creep in
    gap = math.hypot(bx - STAND[1][0], by - STAND[1][1])
    assert P.approach.pos_tol_m < gap <= 3 * P.approach.pos_tol_m
    assert st.phase == "ENGAGE" and st.transition_reason == "robot_1 back at the standoff pose"
    assert [o.kind for o in outs[-1][1].robots] == ["creep"] * 3  # the holders press again
    t2 = t1 + 3 * DT
    st, outs, events = run(st, t2, t2 + 3.0, MISSION.contact_poses_obj, contact=(True,) * 3)
    assert st.phase == "TRANSPORT" and [r.attempts for r in st.robots] == [0, 1, 0]


def test_too_many_reengage_attempts_fail_the_mission():
    p = dataclasses.replace(P, max_reengage=0)
    st, t = transporting()
    st, outs, events = run(st, t, t + 1.0, MISSION.contact_poses_obj, p=p,
                           contact=(True, True, False))
    assert st.phase == "FAILED"
    assert st.transition_reason == "robot_2: too many re-engage attempts (0)"
    assert not outs[-1][1].replan_needed and not outs[-1][1].done
    assert all(o.kind == "hold" for o in outs[-1][1].robots)


def test_creeping_without_ever_touching_times_out_into_reengage():
    p = dataclasses.replace(P, engage_timeout_s=3.0)
    st, t = engaging()
    st, outs, events = run(st, t, t + 3.2, STAND, p=p, contact=(True, True, False))
    assert st.phase == "REENGAGE"
    assert st.transition_reason.startswith("robot_2: no contact after 3.")
    assert [r.mode for r in st.robots] == ["hold", "hold", "backoff"]


def test_end_of_path_ramps_the_force_down_backs_off_and_parks():
    st, t = transporting()
    st, outs, events = run(st, t, t + P.ramp_down_s, MISSION.contact_poses_obj,
                           contact=(True,) * 3, done=True)
    assert events[0] == "TRANSPORT -> DISENGAGE: end of path"
    for tt, o in outs[:-1]:
        assert o.force_scale == pytest.approx(1.0 - (tt - t) / P.ramp_down_s, abs=1e-9)
        assert all(r.kind == "hybrid" for r in o.robots)
    out = outs[-1][1]
    assert "force released: backing off" in events and out.force_scale == 0.0
    parks = [to_frame(*o.target_world, frame=OBJ) for o in out.robots]
    for (x, y, th), c in zip(parks, MISSION.contact_poses_obj):
        assert (c[0] - x, y, th) == pytest.approx((P.backoff_m, c[1], c[2]))  # straight back
        assert signed_distance_m((x, y), GROWN) > 0.0
    assert all(o.kind == "track" and o.command[0] < 0.0 for o in out.robots)  # reversing
    st, outs, events = run(st, t + P.ramp_down_s + DT, t + P.ramp_down_s + 2 * DT, parks,
                           done=True)
    assert st.phase == "PARKED" and outs[-1][1].done
    assert st.transition_reason == "all robots backed off, clear of the object"
    assert all(o.command == (0.0, 0.0) for o in outs[-1][1].robots)


def test_an_approach_that_takes_too_long_fails_with_the_late_robots():
    st = task_start(MISSION, inputs(0.0, FAR), P)
    st, outs, _ = run(st, P.approach_timeout_s - DT, P.approach_timeout_s + DT,
                      (STAND[0], FAR[1], FAR[2]))
    assert st.phase == "FAILED" and outs[-2][1].phase == "APPROACH"
    assert st.transition_reason.startswith("approach timeout: robot_1, robot_2 not at")
    assert not outs[-1][1].replan_needed


def test_a_lost_robot_fails_the_mission_and_asks_for_a_replan_of_the_survivors():
    st, t = transporting()
    st, out = task_step(st, inputs(t, MISSION.contact_poses_obj, contact=(True,) * 3,
                                   alive=(True, False, True)), P)
    assert st.phase == "FAILED" and st.transition_reason == "robot_1 lost"
    assert out.replan_needed and out.survivors == (0, 2) and out.events == (
        "TRANSPORT -> FAILED: robot_1 lost",)
    assert all(o.command == (0.0, 0.0) for o in out.robots)
    st2, out2 = task_step(st, inputs(t + DT, MISSION.contact_poses_obj), P)
    assert st2 == st and out2.events == ()  # terminal
    # the node's part: re-plan for the survivors, start again from where they are
    plan = replan(BOX, DEMAND, TRACTION, surviving=out.survivors)
    m2 = mission_from_plan(BOX, plan)
    here = [MISSION.contact_poses_obj[i] for i in plan.robots]
    st3 = task_start(m2, inputs(t + DT, here, contact=(True,) * 2, alive=(True,) * 2), P,
                     obstacles_world=[world(MISSION.contact_poses_obj)[1][:2]])
    assert st3.phase == "APPROACH" and m2.robot_ids == (0, 2)
    assert [r.mode for r in st3.robots] == ["backoff", "backoff"]  # off the face first


def test_the_step_is_a_pure_function_of_state_and_inputs():
    st, t = engaging()
    inp = inputs(t, STAND, contact=(True, False, True))
    a, b = task_step(st, inp, P), task_step(st, inp, P)
    assert a == b


def test_inputs_for_the_wrong_number_of_robots_are_refused():
    st, t = engaging()
    with pytest.raises(ValueError, match="in_contact: expected 3 entries"):
        task_step(st, dataclasses.replace(inputs(t, STAND), in_contact=(True,)), P)
    with pytest.raises(ValueError, match="ramp_s: expected a value > 0"):
        TaskParams(ramp_s=0.0)


# ---- a whole mission, in a small unicycle simulation ------------------------------------

STANDOFF_M = 0.304  # SetpointParams().standoff_m: robot centre to face at contact


def scattered(seed, n=3):
    """n starts 2-5 m from the box's centre, anywhere round it, 0.7 m apart, any heading."""
    rng = np.random.default_rng(seed)
    out: list[tuple[float, float, float]] = []
    while len(out) < n:
        a, d = rng.uniform(-math.pi, math.pi), rng.uniform(2.0, 5.0)
        q = (d * math.cos(a), d * math.sin(a), rng.uniform(-math.pi, math.pi))
        if all(math.dist(q[:2], o[:2]) > 0.7 for o in out):
            out.append(q)
    return out


def simulate(mission, robots_obj, knock=None, transport_s=3.0, dt=0.05, t_max=300.0,
             die=None, obstacles=()):
    """Kinematic unicycles round a box at OBJ. Plates read contact at the face (robots
    cannot drive into it); in TRANSPORT the box and the robots move together along the
    box's x at 0.1 m/s for ``transport_s``, then the path is done. ``knock = (t, i,
    (dx, dy))`` throws robot i by (dx, dy) in {O} at t seconds into the transport;
    ``die = (t, i)``: robot i is lost at t; ``obstacles``: world points robots must keep
    off (a dead robot). Returns the phases, the state, the closest approaches (and where
    the robots ended, in {O}), the poses at the first ENGAGE and the final poses."""
    obj, t = OBJ, 0.0
    robots = list(world(robots_obj))
    n = len(robots)
    stats = {"approach_box": math.inf, "box": math.inf, "robots": math.inf, "dead": math.inf}
    t_transport = None

    def inp():
        done = t_transport is not None and t - t_transport >= transport_s
        contact = [signed_distance_m(to_frame(*r, frame=obj)[:2], mission.object_vertices_m)
                   <= STANDOFF_M + 2e-3 for r in robots]
        alive = tuple(die is None or t < die[0] or i != die[1] for i in range(n))
        return TaskInputs(t, obj, tuple(robots), tuple(contact), alive, done)

    st = task_start(mission, inp(), P, obstacles_world=obstacles)
    phases, at_engage = [st.phase], None
    while t < t_max and st.phase not in ("PARKED", "FAILED"):
        st, out = task_step(st, inp(), P)
        if out.phase != phases[-1]:
            phases.append(out.phase)
            if out.phase == "ENGAGE" and at_engage is None:
                at_engage = [to_frame(*r, frame=obj) for r in robots]
            if out.phase == "TRANSPORT" and t_transport is None:
                t_transport = t
        new = []
        for (x, y, th), o in zip(robots, out.robots):
            v, w = (0.0, 0.0) if o.command is None else o.command
            assert abs(v) <= AP.v_max_mps + 1e-12 and abs(w) <= AP.omega_max_radps + 1e-12
            thm = th + 0.5 * w * dt
            nx, ny = x + v * math.cos(thm) * dt, y + v * math.sin(thm) * dt
            q = to_frame(nx, ny, 0.0, frame=obj)[:2]
            if signed_distance_m(q, mission.object_vertices_m) < STANDOFF_M - 1e-3:
                nx, ny = x, y  # the plate is against the face
            new.append((nx, ny, wrap_angle(th + w * dt)))
        if out.phase == "TRANSPORT":
            dx, dy = 0.1 * dt * math.cos(obj[2]), 0.1 * dt * math.sin(obj[2])
            obj = (obj[0] + dx, obj[1] + dy, obj[2])
            new = [(x + dx, y + dy, th) for x, y, th in new]
            if knock is not None and t_transport is not None and \
                    abs(t - t_transport - knock[0]) < 0.5 * dt:
                x, y, th = to_frame(*new[knock[1]], frame=obj)
                new[knock[1]] = from_frame(x + knock[2][0], y + knock[2][1], th, obj)
        robots = new
        t += dt
        for i, r in enumerate(robots):
            d = signed_distance_m(to_frame(*r, frame=obj)[:2], mission.object_vertices_m)
            stats["box"] = min(stats["box"], d)
            if st.phase == "APPROACH":
                stats["approach_box"] = min(stats["approach_box"], d)
            for j in range(i):
                stats["robots"] = min(stats["robots"], math.dist(r[:2], robots[j][:2]))
            for q in obstacles:
                stats["dead"] = min(stats["dead"], math.dist(r[:2], q))
    final = [to_frame(*r, frame=obj) for r in robots]
    stats["where"] = final
    return phases, st, stats, at_engage, final


SQUARE = ConvexObject.rectangle(1.4, 1.4)
TWO_FACES = mission_from_plan(SQUARE, plan_setpoints(SQUARE, PushDemand(98.0, 5.0, math.pi / 4),
                                                    [82.4] * 4))  # 2 on face 0, 2 on face 3


@pytest.mark.parametrize("mission,seed", [(MISSION, 0), (MISSION, 1), (MISSION, 2), (TWO_FACES, 0)],
                         ids=["3-0", "3-1", "3-2", "4x2-0"])
def test_scattered_robots_approach_push_and_park_without_touching(mission, seed):
    n = len(mission.robot_ids)
    phases, st, stats, at_engage, final = simulate(mission, scattered(seed, n))
    assert phases == ["APPROACH", "ENGAGE", "TRANSPORT", "DISENGAGE", "PARKED"], st.transition_reason
    r = AP.robot_radius_m
    assert stats["robots"] >= 2 * r  # never closer than two radii
    # in the approach, out of the box grown by r + clearance, less the tracker's corner
    # cutting (at most half the clearance); over the whole mission, never touching it
    assert stats["approach_box"] >= AP.inflation_m - 0.5 * AP.clearance_m
    assert stats["box"] >= r
    for q, s in zip(at_engage, standoff_poses(mission, P)):
        assert math.dist(q[:2], s[:2]) <= AP.pos_tol_m + 1e-9
        assert abs(wrap_angle(q[2] - s[2])) < 0.05
    grown = inflate_polygon(mission.object_vertices_m, AP.inflation_m, AP.arc_step_rad)
    assert all(signed_distance_m(q[:2], grown) > 0.0 for q in final)  # parked clear


def test_a_robot_thrown_off_the_face_end_comes_back_and_the_push_resumes():
    phases, st, stats, _, _ = simulate(MISSION, scattered(0), knock=(1.0, 2, (-0.1, -0.5)),
                                       transport_s=8.0)
    assert phases == ["APPROACH", "ENGAGE", "TRANSPORT", "REENGAGE", "ENGAGE", "TRANSPORT",
                      "DISENGAGE", "PARKED"]
    assert [r.attempts for r in st.robots] == [0, 0, 1]
    assert stats["robots"] >= 2 * AP.robot_radius_m and stats["box"] >= AP.robot_radius_m


def test_survivors_of_a_robot_lost_on_the_way_replan_and_finish_the_mission():
    """Robot 1 dies half-way to the box: the mission fails asking for a re-plan; the
    survivors' new plan (setpoints.replan) starts from where they are, round the dead
    robot, and they push and park."""
    starts = scattered(1)
    phases, st, stats, _, _ = simulate(MISSION, starts, die=(8.0, 1))
    assert phases[-1] == "FAILED" and st.transition_reason == "robot_1 lost" and st.replan_needed
    plan = replan(BOX, DEMAND, TRACTION, surviving=st.survivors)
    m2 = mission_from_plan(BOX, plan)
    assert m2.robot_ids == (0, 2)
    dead = from_frame(*stats["where"][1], frame=OBJ)[:2]
    phases, st2, stats2, at_engage, final = simulate(
        m2, [stats["where"][i] for i in plan.robots], obstacles=[dead])
    assert phases == ["APPROACH", "ENGAGE", "TRANSPORT", "DISENGAGE", "PARKED"]
    assert stats2["robots"] >= 2 * AP.robot_radius_m and stats2["dead"] >= 2 * AP.robot_radius_m


def test_a_contact_pose_blocked_by_a_lost_robot_fails_the_plan_with_the_reason():
    # four robots on a 2.4 m face; robot 1 dies at the face; the optimiser, which does not
    # know about the dead body, puts a survivor 0.43 m from it
    box = ConvexObject.rectangle(0.6, 2.4, pushable=(3,))
    m4 = mission_from_plan(box, plan_setpoints(box, DEMAND, [82.4] * 4))
    m3 = mission_from_plan(box, replan(box, DEMAND, [82.4] * 4, surviving=[0, 2, 3]))
    here = [m4.contact_poses_obj[i] for i in (0, 2, 3)]
    st = task_start(m3, inputs(0.0, here, contact=(True,) * 3), P,
                    obstacles_world=[world(m4.contact_poses_obj)[1][:2]])
    assert st.phase == "FAILED"
    assert st.transition_reason.startswith("approach plan: robot_2's contact pose is 0.43 m from")
