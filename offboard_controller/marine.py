"""The boats' closed loop (``plant.kind = "marine"``): the paper's cluster law outside,
each boat's model-based velocity law inside.

Each tick the :class:`offboard_controller.node.ControllerNode` calls :func:`marine_tick`
instead of sending the kinematic tick's unicycle commands:

1. The same :func:`control.architecture.architecture_tick` as on the ground (object
   path law, hybrid force/position cluster law in the formation's push frame, J^-1):
   each boat's world velocity r_dot_i = (vx, vy, omega) of its tracked point, the CG.
   The formation is the boats' start (:func:`testbed.placement.boat_offsets`:
   abreast on the stern, every fender pushing along the barge's +x).
2. Per boat, the kinematic command becomes a body-velocity reference
   (:func:`control.vessel_level.body_velocity_reference`: R(psi)^T r_dot_i and the rate
   the turning body frame gives it), moved from the CG to the hull origin CO where the
   model and the wrench live (v_CO = v_CG - x_g r), and the boat-level law
   (:func:`control.vessel_level.velocity_to_wrench`)::

       tau_i = M (nu_dot_d + K (nu_d - nu)) + C(nu) nu + D(nu) nu + (F_i, 0, 0)

   on ``[marine.boat]``'s model, K = ``controller.vessel``'s bandwidths, F_i the boat's
   own fender reading (the contact force it pushes against, measured: ``fender_ff``).
   To its surge is added the boat's share of the desired push and torque
   (:func:`fender_shares`: bounded least squares over the boats' lateral offsets, the
   torque weighted over the push): the fender gets the force the hybrid law asks of it, the
   velocity law (soft in surge: ``controller.vessel.k_surge``) only corrects the motion.
   The boat agent scales tau_i into its thrusters' reach; the plant allocates it.

This is Mas & Kitts' partitioned structure at the boat level: a kinematic cluster-space
outer loop and a model-based inner loop per vessel. The cluster-space computed torque of
:mod:`control.dynamic` is not used here: its Jacobian-transpose map would ask the
underactuated hulls (a bow thruster of 0.5 N, no stern sway) for sway forces they cannot
give, and it needs the barge's force loop in accelerations; the velocity interface keeps
the paper's hybrid law, its gains and its status exactly as on the ground.

nu, the boats' measured velocities: a boat has no odometry, so its filter is the
constant-velocity EKF the barge has (:func:`boat_estimator`), whose velocity is nu.

Holds, stalls and the end of the path are the node's; at the end r_dot = 0, so the
velocity law brakes the boats.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from scipy.optimize import lsq_linear

from control.architecture import ArchitectureState, architecture_tick, robots_in_object_frame
from control.cluster import SingularConfigurationError
from control.formation import push_frame
from control.vessel_level import (
    Thrusters,
    VesselModel,
    body_velocity_reference,
    velocity_to_wrench,
)
from offboard_controller.estimation import BodyEstimator
from offboard_controller.node import ControllerNode, vec
from testbed import keys
from testbed.messages import ControllerStatus, WrenchCommand
from testbed.node import Out
from testbed.scenario import ControllerConfig, Scenario, VesselControlConfig

Pose = tuple[float, float, float]
Vec3 = tuple[float, float, float]


def body_velocity_co(v_world: Vec3, heading_rad: float, xg_m: float) -> Vec3:
    """A boat's measured nu = (u, v, r) at its hull origin CO from its CG's world velocity:
    v_CO = v_CG - x_g r (CO lies x_g behind the CG).

    >>> [round(x, 6) + 0.0 for x in body_velocity_co((0.0, 0.2, 0.1), math.pi / 2, 0.05)]
    [0.2, -0.005, 0.1]
    """
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    vx, vy, r = v_world
    return c * vx + s * vy, -s * vx + c * vy - xg_m * r, r


def boat_wrench(r_dot_world: Vec3, pose: Pose, v_world: Vec3, fender_n: float,
                model: VesselModel, ctl: VesselControlConfig) -> Vec3:
    """One boat's wrench (X [N], Y [N], N [N m] at CO) for the cluster law's velocity
    ``r_dot_world`` of its CG: body reference, moved to CO, then the velocity law with the
    fender force fed forward (``ctl``: a :class:`testbed.scenario.VesselControlConfig`).

    At the reference speed with nothing to push, the wrench is the hull's own drag:

    >>> m = VesselModel(10.0, 2.0, x_u=-3.0)
    >>> boat_wrench((0.2, 0.0, 0.0), (0.0, 0.0, 0.0), (0.2, 0.0, 0.0), 0.0, m,
    ...             VesselControlConfig())
    (0.6000000000000001, 0.0, 0.0)
    >>> [round(x, 6) for x in boat_wrench((0.2, 0.0, 0.0), (0.0, 0.0, 0.0), (0.2, 0.0, 0.0),
    ...                                   1.5, m, VesselControlConfig())]  # + the fender's 1.5 N
    [2.1, 0.0, 0.0]
    """
    xg = model.xg_m
    nu = body_velocity_co(v_world, pose[2], xg)
    (u_d, v_d, r_d), (du, dv, dr) = body_velocity_reference(r_dot_world, (0.0, 0.0, 0.0),
                                                            pose[2], nu[2])
    x, y, n = velocity_to_wrench(nu, (u_d, v_d - xg * r_d, r_d), (du, dv - xg * dr, dr),
                                 model, ctl)
    if ctl.fender_ff:
        x += max(0.0, fender_n)  # a fender only pushes: a negative reading is the sensor's noise
    return x, y, n


def sway_yields(tau: Vec3, thrusters: Thrusters) -> Vec3:
    """The wrench with its sway cut to the largest fraction alpha in [0, 1] of Y that the
    thrusters give together with X and N (f(alpha) = pinv(B) (X, alpha Y, N) within every
    range; alpha = 0 if none is): the boat is underactuated in sway (a 0.5 N bow thruster
    that also yaws it), so sway yields before the agent's direction-keeping scale starves
    the push and the heading.

    >>> from types import SimpleNamespace as T
    >>> ts = Thrusters([T(x_m=-0.55, y_m=0.07, angle_rad=0.0, max_n=1.0, min_n=-0.5),
    ...                 T(x_m=-0.55, y_m=-0.07, angle_rad=0.0, max_n=1.0, min_n=-0.5),
    ...                 T(x_m=0.45, y_m=0.0, angle_rad=math.pi / 2, max_n=0.5, min_n=-0.5)])
    >>> [round(x, 4) for x in sway_yields((1.0, 1.0, 0.0), ts)]  # X = 1 N leaves 0.156 N of sway
    [1.0, 0.1556, 0.0]
    >>> sway_yields((1.0, 0.1, 0.0), ts)  # within reach: unchanged
    (1.0, 0.1, 0.0)
    """
    f0 = thrusters.b_pinv @ np.array([tau[0], 0.0, tau[2]])
    fy = thrusters.b_pinv[:, 1] * tau[1]
    alpha = 1.0
    for lo, hi, a, b in zip(thrusters.lo, thrusters.hi, f0, fy):
        a, b = float(a), float(b)
        if a < lo - 1e-12 or a > hi + 1e-12:
            return tau[0], 0.0, tau[2]  # X and N alone are beyond reach: no sway at all
        if b > 0.0:
            alpha = min(alpha, (hi - a) / b)
        elif b < 0.0:
            alpha = min(alpha, (lo - a) / b)
    return tau[0], max(0.0, alpha) * tau[1], tau[2]


def fender_shares(f_x_n: float, t_z_nm: float, ys_m: list[float], f_max_n: float, *,
                  torque_priority: float, f_min_n: float = 0.0) -> list[float]:
    """Each boat's share F_i [N] of the object's push F_x and torque T_z about its centre,
    boats at lateral offsets y_i of the object's frame pushing along its +x (eq. 14a:
    T_z = -sum F_i y_i), each share within what a fender and a boat can give,
    lo <= F_i <= f_max with lo = min(f_min, max(F_x, 0) / n, f_max) (a fender only
    pushes, a loaded one keeps its friction grip; the thrusters have a reach): weighted
    bounded least squares (scipy's BVLS; the constrained allocation of Fossen 2011,
    Sec. 12.3, with the pushers as the actuators)::

        min (sum F_i - F_x)^2 + (w (-sum y_i F_i - T_z))^2 + lam^2 sum (F_i - F_x / n)^2

    w = torque_priority / max |y_i| weighs the torque against the push (the heading is
    what the path needs; a push a little off only changes the speed); lam = 0.1 picks,
    among shares that meet both, those nearest equal ones (the minimum-norm shares of Mas
    & Kitts' Jacobian transpose, restricted to the pushes). Fed forward to each boat's
    surge, the fender gets the force the hybrid law asks of it, and the velocity law only
    corrects the motion.

    The former shares (the unbounded min-norm solution, negatives cut to 0 afterwards)
    asked the boat on the turning side for more than its reach when the torque was large
    and gave less torque than these; at marine.toml's gains they converged about as well
    (10/10 on seed 1, 9/10 on seed 7), at softer heading gains (k_h 6, k_omega 25) 6/10
    against 10/10. Meeting the torque exactly first (an equality, then the push) did
    worse than the weight (9/10 and 7/10 on seeds 1 and 7): the push swung to one boat's
    reach and back with every heading correction.

    >>> [round(f, 2) for f in fender_shares(1.5, 0.32, [-0.4, 0.0, 0.4], 1.7, torque_priority=3.0)]
    [0.9, 0.5, 0.1]
    >>> [round(f, 2) for f in fender_shares(1.5, 0.8, [-0.4, 0.0, 0.4], 1.7, torque_priority=3.0)]
    [1.7, 0.0, 0.0]
    >>> [round(f, 4) for f in fender_shares(1.5, 2.0, [0.1, 0.1, 0.1], 1.7, torque_priority=3.0)]
    [0.5, 0.5, 0.5]

    (within reach: as asked; beyond it: the turning side at its reach; no lever: shared.)
    """
    n = len(ys_m)
    if not (math.isfinite(f_x_n) and math.isfinite(f_max_n)) or f_max_n <= 0.0:
        return [0.0] * n
    equal = [min(f_max_n, max(0.0, f_x_n) / n)] * n
    ys = np.asarray(ys_m, dtype=float)
    if (not (np.all(np.isfinite(ys)) and math.isfinite(t_z_nm))
            or max(ys_m) - min(ys_m) < 1e-3):
        # boats estimated at one y (a tracker outlier) give the torque no lever: the push
        # alone, shared equally
        return equal
    lo = min(f_min_n, max(0.0, f_x_n) / n, f_max_n)
    if lo >= f_max_n:  # nothing to choose (BVLS needs lo < hi)
        return [f_max_n] * n
    w = torque_priority / float(np.max(np.abs(ys)))
    lam = 0.1
    a = np.vstack([np.ones(n), -w * ys, lam * np.eye(n)])
    b = np.concatenate([[f_x_n, w * t_z_nm], np.full(n, lam * f_x_n / n)])
    try:
        res = lsq_linear(a, b, bounds=(lo, f_max_n), method="bvls")
    except (ValueError, np.linalg.LinAlgError):  # absurd magnitudes: as above
        return equal
    if not np.all(np.isfinite(res.x)):
        return equal
    return [min(f_max_n, max(lo, float(x))) for x in res.x]


class MarineController:
    """What the marine tick keeps between ticks: the boats' model."""

    def __init__(self, sc: Scenario) -> None:
        self.model = VesselModel.from_fields(sc.marine.boat)
        self.thrusters = Thrusters(sc.marine.boat.thrusters)  # as the boat allocates
        # the most a fender share may ask: a part of the thrusters' reach ahead, the rest
        # left for the hull's own drag and the velocity law's corrections
        self.share_max_n = sc.controller.vessel.share_reach * self.thrusters.surge_reach_n()


def boat_estimator(cfg: ControllerConfig, sigma_m: float) -> BodyEstimator:
    """A boat's pose and velocity filter: the constant-velocity model (a boat has no wheel
    odometry for the unicycle filter, and drifts sideways in the current, which a unicycle
    cannot), with ``controller.vessel``'s acceleration noise."""
    v, e = cfg.vessel, cfg.estimator
    ecfg = replace(e, box_sigma_acc_mps2=v.sigma_acc_mps2, box_sigma_alpha_radps2=v.sigma_alpha_radps2)
    return BodyEstimator(ecfg, sigma_m, True)


def marine_tick(node: ControllerNode, now_ns: int, box: Pose, robots: list[Pose],
                forces_n: np.ndarray, ages: list[float]) -> list[Out]:
    """One tick of the boats' controller: a WrenchCommand per boat and the status (or a hold)."""
    mc = node.marine
    assert mc is not None  # the node makes one for a marine scenario
    cfg = node.cfg
    v_boats = [node.est[f"robot_{i}"].velocity(now_ns) for i in node.active]
    try:
        node.state, out = architecture_tick(node.cluster, node.path, cfg, node.state, box,
                                            node.est["box"].velocity(now_ns), robots, forces_n,
                                            1.0 / cfg.rate_hz, node.formation)
    except SingularConfigurationError as exc:
        return node._hold(now_ns, f"singular: {exc}", ages)
    node.path_done = out.path.done
    stalled = node._supervise_stall(now_ns, out.path.progress_m, out.path.e_ct_m,
                                    float(out.tau_m[0]), float(out.tau_d[0]), ages)
    if stalled is not None:  # the law starts over after the back-off; the progress stands
        node.state = ArchitectureState(progress_m=out.path.progress_m)
        return stalled
    result = node._transition(now_ns, None)
    rdot = out.r_dot_world
    r_obj = robots_in_object_frame(robots, push_frame(box, node.formation.direction_rad))
    shares = ([0.0] * len(node.active) if out.path.done else
              fender_shares(float(out.tau_d[0]), float(out.tau_d[2]),
                            [float(r_obj[3 * k + 1]) for k in range(len(node.active))],
                            mc.share_max_n, torque_priority=cfg.vessel.torque_priority,
                            f_min_n=cfg.vessel.share_min_n))
    for idx, i in enumerate(node.active):
        tau = boat_wrench((float(rdot[3 * idx]), float(rdot[3 * idx + 1]),
                           float(rdot[3 * idx + 2])), robots[idx], v_boats[idx],
                          float(forces_n[idx]), mc.model, cfg.vessel)
        tau = (tau[0] + shares[idx], tau[1], tau[2])
        tau = sway_yields(tau, mc.thrusters)
        k = keys.cmd(node.run, i)
        result.append((k, WrenchCommand(now_ns, node.next_seq(k), i, *tau)))
    k = keys.status(node.run)
    result.append((k, ControllerStatus(
        now_ns, node.next_seq(k), out.path.e_ct_m, out.path.theta_p_rad, out.path.theta_d_rad,
        out.path.progress_m, node._done(), vec(out.tau_d), vec(out.tau_m), vec(out.c),
        vec(out.c_d), vec(out.hybrid.cdot_f), vec(out.hybrid.cdot_p),
        vec(cfg.hybrid.selection), box, False, "", tuple(ages))))
    return result
