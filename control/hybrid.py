"""Hybrid force/position cluster control (Sec. IV, eqs. 15-18).

Both loops are resolved-rate: they output cluster-space velocities. The
selection matrix S picks position-controlled dimensions, S' = I - S the
force-controlled ones (paper default: force on x_c and theta_c, position on
y_c, d, phi1, phi2).

Frames and the object's motion: c is the cluster pose in the object frame.
Force-controlled commands are absolute push velocities (the paper's
resolved rate: the feed-forward term sets the push speed). For
position-controlled dimensions the command is relative to the box, so the
cluster velocity the robots need merely to ride along with the moving box
(``cdot_rigid``, see :func:`rigid_cluster_velocity`) is added to them. The
sum is mapped to robot velocities through J^-1 and rotated into the world.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from control.cluster import Cluster, robot_velocity
from control.geometry import Array, wrap_angle


def _vec6(default: float) -> tuple[float, ...]:
    return (default,) * 6


@dataclass(frozen=True, slots=True)
class HybridParams:
    """Gains per cluster dimension (x_c, y_c, theta_c, d, phi1, phi2).

    ``selection``: 1 = position control (S), 0 = force control (S').
    ``kp_force`` [(m/s)/N or (rad/s)/(N m)], ``kff`` (same units),
    ``kp_pos`` [1/s], ``ki_pos`` [1/s^2] (0 = off, the paper's law). A dimension
    with an integral has its position-law output bounded to ``pos_rate_max``
    [m/s or rad/s] and integrates with anti-windup (:func:`pi_anti_windup`);
    ``integral_limit`` [m s or rad s] bounds the integral itself.
    ``theta_rate_max_radps`` is the command conditioner on theta_c of eq. (16);
    ``theta_c_max_rad`` (off by default) extends it: beyond that formation
    angle relative to the box the theta_c command turns back toward the bound
    at ``theta_c_restore_per_s``, so one robot cannot fall behind the other
    and lose the box (the disengagement the paper's conditioner guards
    against).
    """

    # ranges (metadata, read by the scenario loader; per item for the vectors): a negative
    # gain drives the error up; the count of 6 is checked below
    kp_force: tuple[float, ...] = field(default=(0.004, 0.0, 0.03, 0.0, 0.0, 0.0),
                                        metadata={"ge": 0.0})
    kff: tuple[float, ...] = field(default=(0.002, 0.0, 0.0, 0.0, 0.0, 0.0), metadata={"ge": 0.0})
    kp_pos: tuple[float, ...] = field(default=(0.0, 0.8, 0.0, 0.8, 0.0, 0.0), metadata={"ge": 0.0})
    ki_pos: tuple[float, ...] = field(default=_vec6(0.0), metadata={"ge": 0.0})
    selection: tuple[float, ...] = field(default=(0.0, 1.0, 0.0, 1.0, 1.0, 1.0),
                                         metadata={"ge": 0.0, "le": 1.0})
    theta_rate_max_radps: float = field(default=0.3, metadata={"gt": 0.0})
    theta_c_max_rad: float = field(default=math.inf, metadata={"gt": 0.0})
    theta_c_restore_per_s: float = field(default=0.5, metadata={"ge": 0.0})
    integral_limit: float = field(default=0.5, metadata={"ge": 0.0})
    pos_rate_max: tuple[float, ...] = field(default=_vec6(0.5), metadata={"gt": 0.0})
    object_motion_ff: bool = True

    def __post_init__(self) -> None:
        # 6 for the paper's two robots; 3 N for N (control.formation.spread_gains)
        n = len(self.selection)
        if n < 6 or n % 3:
            raise ValueError(f"selection needs 6 values (one per cluster dimension of two "
                             f"robots; 3 N for N), got {n}")
        for name in ("kp_force", "kff", "kp_pos", "ki_pos", "pos_rate_max"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"{name} needs {n} values, as many as selection (6 for two "
                                 "robots, 3 N for N)")
        if any(s not in (0.0, 1.0) for s in self.selection):
            raise ValueError("selection entries must be 0 (force) or 1 (position)")


@dataclass(slots=True)
class HybridState:
    """Caller-owned state: the position integral (only used when ki_pos != 0)."""

    integral: Array = field(default_factory=lambda: np.zeros(6))


@dataclass(frozen=True, slots=True)
class HybridOutput:
    cdot_f: Array  # force law output (16), after the conditioner
    cdot_p: Array  # position law output (17), plus integral and ride-along
    cdot_cmd: Array  # S cdot_p + S' cdot_f


def desired_cluster_force(tau_obj: Array, dof: int) -> Array:
    """Eq. (15): tau_d = (F_obj, 0, T_obj, 0, 0, 0) from the object's eq. (3) vector.

    >>> desired_cluster_force(np.array([60.0, 0.0, -2.0]), 6).tolist()
    [60.0, 0.0, -2.0, 0.0, 0.0, 0.0]
    """
    tau_d = np.zeros(dof)
    tau_d[:3] = tau_obj
    tau_d[1] = 0.0  # eq. (15): no lateral force demanded of the cluster
    return tau_d


def force_law(tau_d: Array, tau_m: Array, kp: Array, kff: Array) -> Array:
    """Eq. (16): c_dot_f = (tau_d - tau_m) k_p + tau_d k_ff (element-wise).

    >>> force_law(np.array([60., 0, 0, 0, 0, 0]), np.array([50., 0, 0, 0, 0, 0]), np.full(6, 0.01), np.full(6, 0.002)).round(6).tolist()
    [0.22, 0.0, 0.0, 0.0, 0.0, 0.0]
    """
    return (tau_d - tau_m) * kp + tau_d * kff


def position_law(c_d: Array, c: Array, kp: Array, angular: tuple[bool, ...]) -> Array:
    """Eq. (17): c_dot_p = (c_d - c) k_p, angle errors wrapped to (-pi, pi].

    >>> position_law(np.array([0, 0, 0, .5, 3.1, 0]), np.array([0, .1, 0, .4, -3.1, 0]), np.ones(6), (False, False, True, False, True, True)).round(4).tolist()
    [0.0, -0.1, 0.0, 0.1, -0.0832, 0.0]
    """
    err = np.asarray(c_d - c, dtype=float)
    for i, is_angle in enumerate(angular):  # a scalar loop: cheaper than numpy on 6 entries
        if is_angle:
            err[i] = wrap_angle(float(err[i]))
    return err * kp


def pi_anti_windup(u_p: Array, err: Array, integral: Array, ki: Array, rate_max: Array,
                   limit: float, dt_s: float) -> tuple[Array, Array]:
    """PI output with conditional integration (clamping anti-windup), per dimension.

    u = clip(u_p + k_i I', -u_max, u_max) with I' = clip(I + e dt, -I_max, I_max),
    except that I' = I while the unclipped output u_p + k_i I is beyond u_max and
    e would push it further out. Dimensions with k_i = 0 pass u_p unchanged. So
    a saturated loop does not wind up, and when the error reverses the
    integral, never larger than at the saturation, unwinds at once.

    >>> ki, umax = np.array([0.5]), np.array([0.1])
    >>> i, u = pi_anti_windup(np.array([0.3]), np.array([1.0]), np.array([0.2]), ki, umax, 1.0, 0.1)
    >>> i.tolist(), u.tolist()   # saturated, error pushing out: the integral holds
    ([0.2], [0.1])
    >>> i, u = pi_anti_windup(np.array([-0.03]), np.array([-0.1]), np.array([0.2]), ki, umax, 1.0, 0.1)
    >>> i.round(6).tolist(), u.round(6).tolist()   # error reversed: integrates, unclipped
    ([0.19], [0.065])
    """
    on = ki != 0.0
    u_unsat = u_p + ki * integral
    pushing_out = (np.abs(u_unsat) > rate_max) & (np.sign(err) == np.sign(u_unsat))
    grow = on & ~pushing_out
    new = np.where(grow, np.clip(integral + err * dt_s, -limit, limit), integral)
    u = np.where(on, np.clip(u_p + ki * new, -rate_max, rate_max), u_p)
    return new, u


def selection_matrices(selection: tuple[float, ...]) -> tuple[Array, Array]:
    """Eq. (18): S = diag(selection) (position), S' = I - S (force).

    >>> S, Sp = selection_matrices((0, 1, 0, 1, 1, 1))
    >>> np.diag(Sp).tolist()
    [1.0, 0.0, 1.0, 0.0, 0.0, 0.0]
    """
    s = np.diag(np.asarray(selection, dtype=float))
    return s, np.eye(len(selection)) - s


def condition_theta_rate(cdot_f: Array, theta_rate_max_radps: float, theta_c_rad: float = 0.0,
                         theta_c_max_rad: float = math.inf, restore_per_s: float = 0.5) -> Array:
    """The command conditioner: limit the theta_c rate so robots stay engaged.

    >>> condition_theta_rate(np.array([0.1, 0, 0.9, 0, 0, 0]), 0.3).tolist()
    [0.1, 0.0, 0.3, 0.0, 0.0, 0.0]
    >>> condition_theta_rate(np.array([0.1, 0, 0.2, 0, 0, 0]), 0.3, 0.5, 0.4, 1.0).round(6).tolist()
    [0.1, 0.0, -0.1, 0.0, 0.0, 0.0]
    """
    out = cdot_f.copy()
    w = out[2]
    if theta_c_rad > theta_c_max_rad:
        w = min(w, -restore_per_s * (theta_c_rad - theta_c_max_rad))
    elif theta_c_rad < -theta_c_max_rad:
        w = max(w, -restore_per_s * (theta_c_rad + theta_c_max_rad))
    out[2] = max(-theta_rate_max_radps, min(theta_rate_max_radps, w))
    return out


def rigid_cluster_velocity(cluster: Cluster, r_object: Array, v_object_mps: Array,
                           omega_radps: float) -> Array:
    """Cluster velocity of robots rigidly riding with the box.

    ``r_object`` are robot poses in {O}, ``v_object_mps`` the box's velocity
    in {O} axes. Each robot then moves at v + omega x p_i and turns at omega;
    the result is J(r) applied to that, in {O}-aligned axes.

    >>> from control.cluster import TwoRobotCluster
    >>> rigid_cluster_velocity(TwoRobotCluster(), np.array([-1, .5, 0, -1, -.5, 0.]), np.array([0.2, 0.0]), 0.0).round(6).tolist()
    [0.2, 0.0, 0.0, 0.0, 0.0, 0.0]
    """
    rd = np.zeros_like(r_object)
    for i in range(cluster.n_robots):
        px, py = r_object[3 * i], r_object[3 * i + 1]
        rd[3 * i] = v_object_mps[0] - omega_radps * py
        rd[3 * i + 1] = v_object_mps[1] + omega_radps * px
        rd[3 * i + 2] = omega_radps
    return cluster.jacobian(r_object) @ rd


def hybrid_step(p: HybridParams, state: HybridState, angular: tuple[bool, ...], c: Array,
                c_d: Array, tau_d: Array, tau_m: Array, cdot_rigid: Array,
                dt_s: float, theta_c_ref_rad: float = 0.0) -> tuple[HybridState, HybridOutput]:
    """One tick of the hybrid controller: eqs. (16), (17), (18) and the conditioner.

    ``theta_c_ref_rad``: the formation angle the conditioner's bound is taken about (its
    planned theta_c; 0 for the paper's robots square behind the face).

    With S = I only position terms pass; with S = 0 only force terms pass:

    >>> ang = (False, False, True, False, True, True)
    >>> args = (ang, np.zeros(6), np.full(6, 0.1), np.full(6, 10.0), np.zeros(6), np.zeros(6), 0.1)
    >>> hybrid_step(HybridParams(selection=(1,) * 6, kp_pos=(1,) * 6), HybridState(), *args)[1].cdot_cmd.round(6).tolist()
    [0.1, 0.1, 0.1, 0.1, 0.1, 0.1]
    >>> hybrid_step(HybridParams(selection=(0,) * 6, kp_force=(.01,) * 6, kff=(0,) * 6, theta_rate_max_radps=1), HybridState(), *args)[1].cdot_cmd.round(6).tolist()
    [0.1, 0.1, 0.1, 0.1, 0.1, 0.1]
    """
    s, s_prime = selection_matrices(p.selection)
    cdot_f = condition_theta_rate(force_law(tau_d, tau_m, np.array(p.kp_force), np.array(p.kff)),
                                  p.theta_rate_max_radps, float(c[2]) - theta_c_ref_rad, p.theta_c_max_rad,
                                  p.theta_c_restore_per_s)
    cdot_p = position_law(c_d, c, np.array(p.kp_pos), angular)
    integral = state.integral
    if any(p.ki_pos):
        err = position_law(c_d, c, np.ones(len(c)), angular)
        integral, cdot_p = pi_anti_windup(cdot_p, err, integral, np.array(p.ki_pos),
                                          np.array(p.pos_rate_max), p.integral_limit, dt_s)
    if p.object_motion_ff:
        cdot_p = cdot_p + cdot_rigid
    cmd = s @ cdot_p + s_prime @ cdot_f
    return HybridState(integral), HybridOutput(cdot_f, cdot_p, cmd)


def robot_velocities_world(cluster: Cluster, c: Array, cdot_cmd: Array,
                           box_heading_rad: float, jinv: Array | None = None) -> Array:
    """Eq. (10) (:func:`control.cluster.robot_velocity`), then {O} -> world: robot-space
    velocities (vx, vy, omega) per robot.

    >>> from control.cluster import TwoRobotCluster
    >>> robot_velocities_world(TwoRobotCluster(), np.array([0, 0, 0, .5, 0, 0.]), np.array([.1, 0, 0, 0, 0, 0]), math.pi / 2).round(6).tolist()
    [0.0, 0.1, 0.0, 0.0, 0.1, 0.0]
    """
    rd = robot_velocity(cluster, c, cdot_cmd, jinv)
    cs, sn = math.cos(box_heading_rad), math.sin(box_heading_rad)
    out = rd.copy()
    for i in range(cluster.n_robots):
        vx, vy = rd[3 * i], rd[3 * i + 1]
        out[3 * i] = cs * vx - sn * vy
        out[3 * i + 1] = sn * vx + cs * vy
    return out + 0.0
