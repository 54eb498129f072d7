"""The dynamic (model-based) cluster controller on torque-driven ground robots.

``controller.kind = "dynamic"`` (with ``robot.command = "torque"``): each tick the
:class:`offboard_controller.node.ControllerNode` calls :func:`dynamic_tick` instead
of the paper's resolved-rate Fig. 2. The object level is the same (``path_control``:
F_obj and T_obj in the box's axes); below it :func:`control.dynamic.dynamic_step`
(Mas & Kitts 2014, with the hybrid split of eq. 18 in the box's axes):

* r: the robots' estimated world poses; r_dot = (v cos th, v sin th, omega) per robot
  from its newest odometry (the estimator's input);
* task axes T = rotation by the box heading (x_O: the push, y_O: across the face);
* set points in world axes: the cluster point (current x_O, c_d's y_c) of the box,
  theta_c = box heading + c_d's theta_c, d and phi_i as c_d; their rate
  T (v_push, 0, kappa v_push, 0, 0, 0): what the force dimensions' damping
  ``kv_force`` is relative to (a Coulomb-sliding box sets no speed of its own);
* F_d = (F_obj, 0, T_obj, 0, 0, 0) (eq. 15); F_m = T^T J^-T f with f the plates'
  forces along the face normal (eq. 11), its theta_c entry the plates' torque about
  the box's centre (eq. 14a) when the ``curvature`` law asks for it, as the
  kinematic path does;
* per robot, J^T F, pushing only (:func:`push_only`) -> (X, N) -> wheel torques (:func:`control.dynamic.diff_drive_wrench`,
  :func:`control.dynamic.wheel_torques`), sent as WheelTorqueCommand.

The status is the kinematic path's, in {O}, but ``cdot_f`` is zero and ``cdot_p``
carries the law's commanded acceleration in task axes [m/s^2, rad/s^2].

Holds, re-engaging and the end of the path stay the node's: they send velocity
commands, which put the bases back on their speed loops (a held robot brakes).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from control.architecture import box_torque, rigid_heading, robots_in_object_frame
from control.cluster import SingularConfigurationError, cluster_force, robot_forces_from_plates
from control.dynamic import (
    ClusterReference,
    DiffDriveParams,
    DynamicState,
    PlanarBody,
    diff_drive_wrench,
    dynamic_step,
    planar_task_rotation,
    wheel_torques,
)
from control.geometry import from_frame
from control.hybrid import desired_cluster_force
from control.path import path_control
from testbed import keys
from testbed.messages import ControllerStatus, WheelTorqueCommand
from testbed.node import Out

if TYPE_CHECKING:
    from offboard_controller.node import ControllerNode

Pose = tuple[float, float, float]


class DynamicController:
    """The dynamic law's state and model, kept by the node between ticks."""

    def __init__(self, node: ControllerNode) -> None:
        sc, p = node.sc, node.cfg.dynamic
        self.params = p
        self.state = DynamicState.zeros(node.cluster.dof)
        self.progress_m: float | None = None  # along the path, for the windowed projection
        self.bodies = [PlanarBody.rigid(p.mass_kg, p.drive.inertia_kgm2, d_linear=p.d_linear)
                       for _ in sc.robot_ids]
        # the wheels are the robot's; the heading loop's gains the table's
        self.drive = DiffDriveParams(
            wheel_radius_m=sc.robot.wheel_radius_m, track_m=sc.robot.track_m,
            inertia_kgm2=p.drive.inertia_kgm2, k_heading=p.drive.k_heading,
            k_heading_rate=p.drive.k_heading_rate, k_torque_ff=p.drive.k_torque_ff,
            torque_max_nm=sc.robot.wheel_torque_max_nm, force_deadband_n=p.drive.force_deadband_n,
            allow_reverse=p.drive.allow_reverse)


def robot_rates(node: ControllerNode, robots: list[Pose]) -> np.ndarray:
    """r_dot (world) from each robot's newest odometry (v, omega); zeros before any."""
    out = np.zeros(3 * len(robots))
    for idx, i in enumerate(node.sc.robot_ids):
        odom = node.est[f"robot_{i}"]._odom  # the unicycle filter's input, newest last
        if odom:
            _, v, w = odom[-1]
            th = robots[idx][2]
            out[3 * idx:3 * idx + 3] = (v * math.cos(th), v * math.sin(th), w)
    return out


def reference(cfg_c_d: tuple[float, ...], c_obj: np.ndarray, box: Pose, kappa_1pm: float,
              push_speed_mps: float, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World-axes set point and its rate: (c_d, T (v_push, 0, kappa v_push, 0, 0, 0)).

    >>> t = planar_task_rotation(6, math.pi / 2)
    >>> c, cd = reference((-0.8, 0, 0, 0.5, 0, 0), np.array([-0.8, 0.1, 0, 0.5, 0, 0]),
    ...                   (1.0, 2.0, math.pi / 2), 0.0, 0.1, t)
    >>> (c.round(6) + 0.0).tolist(), (cd.round(6) + 0.0).tolist()
    ([1.0, 1.2, 1.570796, 0.5, 0.0, 0.0], [0.0, 0.1, 0.0, 0.0, 0.0, 0.0])
    """
    x, y, _ = from_frame(float(c_obj[0]), float(cfg_c_d[1]), 0.0, box)
    c_d = np.array([x, y, box[2] + cfg_c_d[2], *cfg_c_d[3:]], dtype=float)
    rate_task = np.zeros(6)
    rate_task[0], rate_task[2] = push_speed_mps, kappa_1pm * push_speed_mps
    return c_d, t @ rate_task


def push_only(fx_n: float, fy_n: float, heading_rad: float) -> tuple[float, float]:
    """A robot's world force with its component along the face normal n (the box's x_O)
    raised to >= 0: a plate only pushes. J^T F asks one robot to pull when the torque
    demand exceeds F_x d; a pusher that drives off to pull loses the face instead.

    >>> [round(v, 6) for v in push_only(-10.0, 5.0, 0.0)], push_only(10.0, 5.0, 0.0)
    ([0.0, 5.0], (10.0, 5.0))
    """
    nx, ny = math.cos(heading_rad), math.sin(heading_rad)
    fn = fx_n * nx + fy_n * ny
    if fn >= 0.0:
        return fx_n, fy_n
    return fx_n - fn * nx + 0.0, fy_n - fn * ny + 0.0


def dynamic_tick(node: ControllerNode, now_ns: int, box: Pose, robots: list[Pose],
                 forces_n: np.ndarray, ages: list[float]) -> list[Out]:
    """One tick of the dynamic controller: torque commands and the status (or a hold)."""
    dyn = node.__dict__.get("_dynamic")
    if dyn is None:
        dyn = node.__dict__["_dynamic"] = DynamicController(node)
    cfg, cluster, dt = node.cfg, node.cluster, 1.0 / node.cfg.rate_hz
    pout = path_control(node.path, box[0], box[1], box[2], cfg.path, dyn.progress_m)
    dyn.progress_m = pout.progress_m  # the next tick's projection is windowed around it
    r_obj = robots_in_object_frame(robots, box)
    r = np.array([v for pose in robots for v in pose], dtype=float)
    t = planar_task_rotation(cluster.dof, box[2])
    try:
        c_obj = cluster.forward(r_obj)
        c_w = cluster.forward(r)
        c_d_obj = list(cfg.c_d)
        curved = cfg.path.law == "curvature"
        if curved:  # (2d), as the kinematic path
            for i in range(cluster.n_robots):
                c_d_obj[4 + i] += rigid_heading(pout.curvature_1pm, float(r_obj[3 * i]),
                                                float(r_obj[3 * i + 1]))
        c_d, c_d_dot = reference(tuple(c_d_obj), c_obj, box, pout.curvature_1pm,
                                 dyn.params.push_speed_mps, t)
        f = robot_forces_from_plates(forces_n, np.full(cluster.n_robots, box[2]))
        f_m = t.T @ cluster_force(cluster, c_w, f)
        if curved:  # (14a)
            f_m[2] = box_torque(r_obj, forces_n, cfg.plate_reach_m)
        tau_d = desired_cluster_force(pout.tau, cluster.dof)
        ref = ClusterReference(c_d, c_d_dot, np.zeros(cluster.dof), tau_d)
        r_dot = robot_rates(node, robots)
        dyn.state, out = dynamic_step(dyn.params, dyn.state, cluster, dyn.bodies, r, r_dot, ref,
                                      f_m, dt, t)
    except SingularConfigurationError as exc:
        return node._hold(now_ns, f"singular: {exc}", ages)
    node.path_done = pout.done
    stalled = node._supervise_stall(now_ns, pout.progress_m, pout.e_ct_m, float(f_m[0]),
                                    float(tau_d[0]), ages)
    if stalled is not None:
        dyn.state = DynamicState.zeros(cluster.dof)
        return stalled
    result = node._transition(now_ns, None)
    n = cluster.n_robots
    if pout.done:  # stop: zero velocity commands put the bases on their speed loops
        result += node._commands(now_ns, [(0.0, 0.0)] * n, np.zeros(3 * n))
    for idx, i in enumerate(node.sc.robot_ids if not pout.done else []):
        fx, fy = push_only(float(out.tau_r[3 * idx]), float(out.tau_r[3 * idx + 1]), box[2])
        torque = float(out.tau_r[3 * idx + 2])
        omega = float(r_dot[3 * idx + 2])
        left, right = wheel_torques(*diff_drive_wrench(fx, fy, torque, robots[idx][2], omega,
                                                       dyn.drive), dyn.drive)
        k = keys.cmd(node.run, i)
        result.append((k, WheelTorqueCommand(now_ns, node.next_seq(k), i, left, right)))
    k = keys.status(node.run)
    err_t = t.T @ out.error
    c_rep = c_obj.copy()  # the status reports the cluster in {O}, as the kinematic path
    result.append((k, ControllerStatus(
        now_ns, node.next_seq(k), pout.e_ct_m, pout.theta_p_rad, pout.theta_d_rad,
        pout.progress_m, pout.done, _t6(tau_d), _t6(f_m), _t6(c_rep),
        _t6(c_rep + err_t), _t6(np.zeros(6)), _t6(np.clip(t.T @ out.accel_cmd, -1e3, 1e3)),
        _t6(dyn.params.selection), box, False, "", tuple(ages))))
    return result


def _t6(a: np.ndarray | tuple[float, ...]) -> tuple[float, float, float, float, float, float]:
    x = [float(v) for v in a]
    return x[0], x[1], x[2], x[3], x[4], x[5]
