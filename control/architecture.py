"""The paper's Fig. 2 as one pure function: object controller -> hybrid
cluster controller -> inverse Jacobian -> robot-level laws.

Inputs are estimates (world frame) and measured plate forces; outputs are
everything a status message reports plus one unicycle command per robot.
No assumption of two robots lives here: sizes come from the ``Cluster``, and an
N-robot formation on any faces (:class:`control.formation.Formation`) runs the same
laws in its push frame {P}.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from control.cluster import Cluster, cluster_force, robot_forces_from_plates
from control.formation import Formation, push_frame
from control.geometry import Array, to_frame
from control.hybrid import (
    HybridOutput,
    HybridParams,
    HybridState,
    desired_cluster_force,
    hybrid_step,
    rigid_cluster_velocity,
    robot_velocities_world,
)
from control.path import (
    Path,
    PathOutput,
    PathParams,
    ct_integral_step,
    path_control,
    path_heading_rate,
)
from control.robot_level import RobotLevelParams, robot_level


@dataclass(frozen=True, slots=True)
class ArchitectureParams:
    """The laws' parameters, declared once: the scenario's ``[controller]`` table is a
    subclass (``testbed.scenario.ControllerConfig`` adds the node's own settings)."""

    path: PathParams = field(default_factory=PathParams)
    hybrid: HybridParams = field(default_factory=HybridParams)
    robot: RobotLevelParams = field(default_factory=RobotLevelParams)
    # desired cluster pose (x_c, y_c, theta_c, d, phi1, phi2) in {O}; entries of
    # force-controlled dimensions are unused; signed entries, so the range is the count
    # (metadata, read by the scenario loader)
    c_d: tuple[float, ...] = field(default=(-0.8, 0.0, 0.0, 0.5, 0.0, 0.0),
                                   metadata={"min_len": 6, "max_len": 6})
    # robot centre to plate hinge [m] (robot length / 2 + hinge gap): where a plate meets
    # the face, for the "curvature" law's torque about the box's centre (14a); 0 = at the
    # robot's centre line
    plate_reach_m: float = field(default=0.0, metadata={"ge": 0.0})
    # (2d) on the "curvature" law: each pusher's heading set point turned to its rigid
    # direction of travel behind a turning box (wheels cannot slip sideways). False: square
    # to its face (boats: a hull yawed on its fender pushes the object sideways through the
    # fender's friction, a torque no load cell measures)
    rigid_headings: bool = True

    def __post_init__(self) -> None:
        if not self.c_d[3] > 0:  # the cluster size; the robots start at +-d
            raise ValueError(f"c_d[3]: expected a value > 0 (d, half the robot spacing), "
                             f"got {self.c_d[3]!r}")


@dataclass(slots=True)
class ArchitectureState(HybridState):
    """Caller-owned state between ticks: the hybrid law's (its integral) and the path
    progress [m] that windows the next tick's projection (:meth:`control.path.Path.project_near`;
    None: not yet projected, the global closest point), and the path law's cross-track
    integral [m s] (:func:`control.path.ct_integral_step`; 0 unless ``ki_ct`` > 0). A bare
    :class:`HybridState` counts as one with no progress and no integral."""

    progress_m: float | None = None
    ct_integral_m_s: float = 0.0


@dataclass(frozen=True, slots=True)
class TickOutput:
    path: PathOutput
    c: Array
    c_d: Array
    tau_d: Array
    tau_m: Array
    hybrid: HybridOutput
    r_dot_world: Array
    commands: list[tuple[float, float]]  # (v_mps, omega_radps) per robot


def robots_in_object_frame(robots_world: list[tuple[float, float, float]],
                           box_world: tuple[float, float, float]) -> Array:
    """Stack robot world poses into r expressed in {O} (eq. 4)."""
    r = np.zeros(3 * len(robots_world))
    for i, pose in enumerate(robots_world):
        r[3 * i:3 * i + 3] = to_frame(*pose, frame=box_world)
    return r


def box_torque(r_obj: Array, forces_n: Array, reach_m: float,
               normals_rad: tuple[float, ...] | None = None) -> float:
    """Eq. (14a): T_O = -sum_i F_i (y_i + h sin theta_i) [N m], the plates' torque about
    the box's centre: each plate pushes along the face normal (+x of {O}) at the height
    of its hinge, h ahead of the robot's centre (x_i, y_i, theta_i in {O}).

    Eq. (14)'s theta_c entry is the torque about the cluster's origin, the robots'
    midpoint; the two agree only with the cluster centred on the box (y_c = 0) and the
    robots square to the face. On a curve neither holds: the robots swing out to the
    rigid velocity's direction, their hinges with them, and the difference
    -(F_1 + F_2) (y_c + h sin theta) is a torque the box never gets.

    ``normals_rad``: plates pushing along other directions (a formation on several
    faces, in its push frame): T_O = sum_i F_i (x_hi sin n_i - y_hi cos n_i), the hinge
    (x_hi, y_hi) crossed with the push; None: every n_i = 0, the formula above.

    >>> r = np.array([-0.7, 0.6, 0.0, -0.7, -0.4, -0.2])   # y_c = 0.1, robot 2 turned
    >>> round(box_torque(r, np.array([30.0, 50.0]), 0.35), 3)   # eq. (14): 10 N m about y_c
    5.477
    """
    t = 0.0
    for i, f in enumerate(forces_n):
        th = float(r_obj[3 * i + 2])
        y_h = float(r_obj[3 * i + 1]) + reach_m * math.sin(th)
        if normals_rad is None:
            t -= float(f) * y_h
        else:
            x_h = float(r_obj[3 * i]) + reach_m * math.cos(th)
            n = normals_rad[i]
            t += float(f) * (x_h * math.sin(n) - y_h * math.cos(n))
    return t


def rigid_heading(kappa_1pm: float, x_m: float, y_m: float) -> float:
    """Eq. (2d): phi_i^d = atan2(kappa x_i, 1 - kappa y_i) [rad], the direction of travel
    of a point (x_i, y_i) of {O} when the box follows a path of curvature kappa (rigid
    motion v (1, 0) + kappa v z x p): a pusher on wheels that cannot slip sideways must
    head that way, behind a box turning left turned out to the right.

    >>> round(rigid_heading(0.25, -0.7, 0.5), 4), rigid_heading(0.0, -0.7, 0.5)
    (-0.1974, 0.0)
    """
    return math.atan2(kappa_1pm * x_m, 1.0 - kappa_1pm * y_m) + 0.0


def _turn_rate_feed_forward(hout: HybridOutput, kappa_1pm: float,
                            theta_rate_max_radps: float) -> HybridOutput:
    """The "curvature" law's eq. (2b) on a force-controlled theta_c: add the path's
    heading rate at the commanded push speed (the force law's x_c rate) to the
    formation's turn rate, within the conditioner's rate bound."""
    omega_ff = path_heading_rate(kappa_1pm, max(float(hout.cdot_f[0]), 0.0))
    if omega_ff == 0.0:
        return hout
    cdot_f = hout.cdot_f.copy()
    w = float(cdot_f[2]) + omega_ff
    cdot_f[2] = max(-theta_rate_max_radps, min(theta_rate_max_radps, w))
    cmd = hout.cdot_cmd.copy()
    cmd[2] += cdot_f[2] - hout.cdot_f[2]
    return HybridOutput(cdot_f, hout.cdot_p, cmd)


def _ride_the_turn(cluster: Cluster, hout: HybridOutput, r_obj: Array, kappa_1pm: float,
                   selection: tuple[float, ...]) -> HybridOutput:
    """The "curvature" law's eq. (2b) on the position-controlled dimensions: the
    cluster velocity of robots riding rigidly with a box that turns at omega_P (no
    translation: the push is force-controlled), :func:`control.hybrid.rigid_cluster_velocity`.
    Its y_c entry, omega_P x_c, keeps the formation behind the box's centre as the rear
    face swings out; without it y_c lags to the inside of the turn."""
    w_p = path_heading_rate(kappa_1pm, max(float(hout.cdot_f[0]), 0.0))
    ride = rigid_cluster_velocity(cluster, r_obj, np.zeros(2), w_p) * np.asarray(selection)
    return HybridOutput(hout.cdot_f, hout.cdot_p + ride, hout.cdot_cmd + ride)


def architecture_tick(cluster: Cluster, path: Path, p: ArchitectureParams, state: HybridState,
                      box_world: tuple[float, float, float], box_vel_world: tuple[float, float, float],
                      robots_world: list[tuple[float, float, float]], plate_forces_n: Array,
                      dt_s: float, formation: Formation | None = None,
                      force_scale: float = 1.0) -> tuple[ArchitectureState, TickOutput]:
    """One controller tick.

    ``box_world`` = (x, y, heading), ``box_vel_world`` = (vx, vy, omega);
    ``plate_forces_n`` are the robots' measured plate forces, each acting
    along the box face normal (+x of {O}: the hinge keeps the plate flat on
    the face). ``state``: the last tick's (an :class:`ArchitectureState`), or a bare
    :class:`HybridState` for the first. ``formation``: where the robots push (None: the
    paper's, two plates on the rear face at ``p.c_d``); poses, c, r_dot and the cluster
    vectors are then in its push frame {P} (the path law steers {P}'s x axis along the
    path), and the gains must have the cluster's 3 N entries
    (:func:`control.formation.spread_gains`). ``force_scale``: sigma in [0, 1] on the
    object's force and torque demand, tau_d = sigma tau_d (the task's engage ramp,
    :mod:`control.task`).
    """
    fm = formation if formation is not None else Formation()
    s_prev = state.progress_m if isinstance(state, ArchitectureState) else None
    ct_int = state.ct_integral_m_s if isinstance(state, ArchitectureState) else 0.0
    box_p = push_frame(box_world, fm.direction_rad)
    pout = path_control(path, box_p[0], box_p[1], box_p[2], p.path, s_prev, box_vel_world,
                        ct_int)
    if p.path.ki_ct > 0.0 and not pout.done:
        ct_int = ct_integral_step(ct_int, pout.e_ct_m, dt_s, p.path)
    r_obj = robots_in_object_frame(robots_world, box_p)
    c = cluster.forward(r_obj)
    c_d = np.array(p.c_d if fm.c_d is None else fm.c_d, dtype=float)
    if len(state.integral) != cluster.dof:  # a first tick's bare state, or a new formation
        state = ArchitectureState(np.zeros(cluster.dof), s_prev, ct_int)
    curved = p.path.law == "curvature"
    if curved and p.rigid_headings and pout.curvature_1pm != 0.0:  # (2d): each phi_i set point
        n0 = cluster.dof - cluster.n_robots
        for i in range(cluster.n_robots):
            c_d[n0 + i] += rigid_heading(pout.curvature_1pm, float(r_obj[3 * i]),
                                         float(r_obj[3 * i + 1]))
    forced = np.array(p.hybrid.selection) == 0.0
    c_d[forced] = c[forced]  # force-controlled dimensions have no pose set point
    tau_d = desired_cluster_force(pout.tau, cluster.dof)
    if force_scale != 1.0:
        tau_d = tau_d * force_scale
    f = robot_forces_from_plates(np.asarray(plate_forces_n, dtype=float),
                                 np.asarray(fm.normals_rad, dtype=float))
    jinv = cluster.jacobian_inverse(c)  # once per tick: eqs. (10) and (14) share it
    tau_m = cluster_force(cluster, c, f, jinv)
    if curved:  # (14a): the torque the box gets, about its own centre
        tau_m[2] = box_torque(r_obj, np.asarray(plate_forces_n, dtype=float), p.plate_reach_m,
                              None if fm.square else fm.normals_rad)
    cdot_rigid = np.zeros(cluster.dof)
    if p.hybrid.object_motion_ff:
        ch, sh = math.cos(box_p[2]), math.sin(box_p[2])
        v_obj = np.array([ch * box_vel_world[0] + sh * box_vel_world[1],
                          -sh * box_vel_world[0] + ch * box_vel_world[1]])
        cdot_rigid = rigid_cluster_velocity(cluster, r_obj, v_obj, box_vel_world[2])
    hstate, hout = hybrid_step(p.hybrid, state, cluster.angular, c, c_d, tau_d, tau_m,
                               cdot_rigid, dt_s, 0.0 if fm.c_d is None else fm.c_d[2])
    if curved and pout.curvature_1pm != 0.0:
        hout = _ride_the_turn(cluster, hout, r_obj, pout.curvature_1pm, p.hybrid.selection)
    if curved and p.hybrid.selection[2] == 0.0:
        hout = _turn_rate_feed_forward(hout, pout.curvature_1pm, p.hybrid.theta_rate_max_radps)
    if pout.done:
        hout = HybridOutput(hout.cdot_f, hout.cdot_p, np.zeros(cluster.dof))
    rdot = robot_velocities_world(cluster, c, hout.cdot_cmd, box_p[2], jinv)
    cmds = [robot_level(rdot[3 * i], rdot[3 * i + 1], robots_world[i][2], p.robot,
                        rdot[3 * i + 2]) for i in range(cluster.n_robots)]
    if pout.done:
        cmds = [(0.0, 0.0)] * cluster.n_robots
    return (ArchitectureState(hstate.integral, pout.progress_m, ct_int),
            TickOutput(pout, c, c_d, tau_d, tau_m, hout, rdot, cmds))
