"""N-robot formations (issue 13): the paper's two-robot push is the same code path bit
for bit, a push frame turned with the world gives the same commands turned, and plates
on several faces give the torque and force their geometry says."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from control.architecture import ArchitectureParams, TickOutput, architecture_tick, box_torque
from control.cluster import TwoRobotCluster
from control.cluster_n import NRobotCluster
from control.formation import Formation, formation_from_poses, spread_gains
from control.hybrid import HybridParams, HybridState
from control.path import Path, PathParams

PAPER_GAINS = HybridParams(kp_force=(0.0015, 0.0, 0.02, 0.0, 0.0, 0.0),
                           kff=(0.001, 0.0, 0.0, 0.0, 0.0, 0.0),
                           kp_pos=(0.0, 0.3, 0.0, 0.3, 0.5, 0.5), ki_pos=(0.0, 0.05, 0, 0, 0, 0),
                           theta_rate_max_radps=0.15, theta_c_max_rad=0.3)


def _outputs(out: TickOutput) -> list[object]:
    pa = out.path
    return [(pa.e_ct_m, pa.theta_p_rad, pa.theta_d_rad, pa.progress_m, pa.done, pa.tau.tolist(),
             pa.curvature_1pm), out.c.tolist(), out.c_d.tolist(), out.tau_d.tolist(), out.tau_m.tolist(),
            out.hybrid.cdot_f.tolist(), out.hybrid.cdot_p.tolist(), out.hybrid.cdot_cmd.tolist(),
            out.r_dot_world.tolist(), out.commands]


@pytest.mark.parametrize("law", ["paper", "curvature"])
def test_two_robots_in_the_default_formation_give_the_two_robot_numbers_bit_for_bit(law: str) -> None:
    path = Path.chain(0.0, 0.0, 0.0, [("line", 3.0, 0.0), ("arc", 4.0, 1.2), ("line", 3.0, 0.0)])
    p = ArchitectureParams(path=PathParams(law=law, f_obj_n=98.0, lookahead_m=0.5, preview_m=1.0,
                                           friction_n=78.5, lever_arm_m=0.447),
                           hybrid=PAPER_GAINS, plate_reach_m=0.354)
    rng = np.random.default_rng(13)
    s_old = s_new = HybridState()
    for _ in range(300):  # one state carried along: the integral and the progress too
        box = (float(rng.uniform(0, 7)), float(rng.uniform(-1, 3)), float(rng.uniform(-1, 1)))
        vel = tuple(float(v) for v in rng.normal(0, 0.1, 3))
        robots = []
        for k in (1, -1):
            x, y = -0.8 + rng.normal(0, 0.05), k * 0.5 + rng.normal(0, 0.1)
            c, s = math.cos(box[2]), math.sin(box[2])
            robots.append((box[0] + c * x - s * y, box[1] + s * x + c * y,
                           box[2] + float(rng.normal(0, 0.2))))
        forces = rng.uniform(0, 80, 2)
        s_old, old = architecture_tick(TwoRobotCluster(), path, p, s_old, box, vel, robots,
                                       forces, 0.1)
        s_new, new = architecture_tick(NRobotCluster(2), path, p, s_new, box, vel, robots,
                                       forces, 0.1, Formation())
        assert _outputs(new) == _outputs(old)
        assert s_new.integral.tolist() == s_old.integral.tolist()
        assert s_new.progress_m == s_old.progress_m


def test_a_turned_push_frame_turns_the_commands_with_the_world() -> None:
    """Three robots behind a face pushed along +x of {O}, and the same robots on a face of an
    object whose {O} is turned by -a with the push along +a in {O}: the same world, so the
    same world velocities and unicycle commands (to rounding)."""
    path = Path.chain(0.0, 0.0, 0.3, [("line", 10.0, 0.0)])
    poses_p = np.array([-0.8, 0.6, 0.0, -0.8, 0.0, 0.0, -0.8, -0.6, 0.0])
    straight = formation_from_poses(poses_p, (0.0, 0.0, 0.0), 0.0)
    a = 0.7
    turned = formation_from_poses(poses_p, (0.0, 0.0, 0.0), a)
    p = ArchitectureParams(path=PathParams(law="curvature", f_obj_n=98.0),
                           hybrid=spread_gains(PAPER_GAINS, 3), plate_reach_m=0.354)
    box = (2.0, 1.0, 0.25)
    box_turned = (2.0, 1.0, 0.25 - a)  # the same body: its {O} axis is a behind the push
    c, s = math.cos(box[2]), math.sin(box[2])
    robots = [(box[0] + c * x - s * y, box[1] + s * x + c * y, box[2] + 0.05)
              for x, y in ((-0.82, 0.58), (-0.8, 0.01), (-0.79, -0.63))]
    forces = np.array([30.0, 40.0, 20.0])
    _, o1 = architecture_tick(NRobotCluster(3, straight.pair), path, p, HybridState(np.zeros(9)),
                              box, (0.0, 0.0, 0.0), robots, forces, 0.1, straight)
    _, o2 = architecture_tick(NRobotCluster(3, turned.pair), path, p, HybridState(np.zeros(9)),
                              box_turned, (0.0, 0.0, 0.0), robots, forces, 0.1, turned)
    assert o2.r_dot_world == pytest.approx(o1.r_dot_world, abs=1e-12)
    assert np.array(o2.commands) == pytest.approx(np.array(o1.commands), abs=1e-12)
    assert abs(o1.r_dot_world).max() > 0.01  # it does move them


def test_plates_on_two_faces_give_the_force_along_the_push_and_the_torque_of_their_hinges() -> None:
    # two plates at +-45 deg to the push (a square pushed along its diagonal), robots
    # headed along the push, hinges at (-0.5, +-0.3) in {P}
    r = np.array([-0.85, 0.3, 0.0, -0.85, -0.3, 0.0])
    normals = (-math.pi / 4, math.pi / 4)  # the upper face pushes down-right, the lower up-right
    f = np.array([40.0, 20.0])
    t = box_torque(r, f, 0.35, normals)
    # T = sum F (x_h sin n - y_h cos n), x_h = -0.5, y_h = +-0.3
    want = 40 * (-0.5 * math.sin(-math.pi / 4) - 0.3 * math.cos(-math.pi / 4)) \
        + 20 * (-0.5 * math.sin(math.pi / 4) + 0.3 * math.cos(math.pi / 4))
    assert t == pytest.approx(want, abs=1e-12)
    assert box_torque(r, f, 0.35, (0.0, 0.0)) == pytest.approx(box_torque(r, f, 0.35), abs=1e-15)
    fm = formation_from_poses(r, normals, 0.0)
    p = ArchitectureParams(path=PathParams(law="curvature", f_obj_n=98.0),
                           hybrid=spread_gains(PAPER_GAINS, 2), plate_reach_m=0.35)
    _, out = architecture_tick(NRobotCluster(2, fm.pair), Path.chain(0, 0, 0, [("line", 9.0, 0.0)]),
                               p, HybridState(), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                               [(-0.85, 0.3, 0.0), (-0.85, -0.3, 0.0)], f, 0.1, fm)
    assert out.tau_m[0] == pytest.approx(60.0 * math.cos(math.pi / 4), abs=1e-9)
    assert out.tau_m[2] == pytest.approx(want, abs=1e-9)


def test_spread_gains_keeps_3n_vectors_and_a_formation_needs_two_distinct_robots() -> None:
    g9 = spread_gains(PAPER_GAINS, 3)
    assert len(g9.kp_force) == 9 and spread_gains(g9, 3) is g9
    assert g9.selection == (0.0, 1.0, 0.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0)
    with pytest.raises(ValueError, match="kp_force needs 9 values"):
        replace(g9, kp_force=(0.0,) * 6)
    with pytest.raises(ValueError, match="at least 0.1 m apart across the push"):
        formation_from_poses(np.zeros(6), (0.0, 0.0), 0.0)
