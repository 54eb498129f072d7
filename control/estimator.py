"""Pose estimators: extended Kalman filters fusing UWB tags with motion.

Pure functions over caller-owned ``(x, P)`` state. A measurement is the
world positions of a body's tags, each ``offset`` (body frame) from the body
origin with isotropic noise ``sigma_m``. Innovations beyond a chi-square
gate are rejected (tracker outliers), and the caller is told.

Robot model (state x, y, theta): unicycle driven by the wheel odometry's
(v, omega). Box model (state x, y, theta, vx, vy, omega): constant velocity
with white acceleration noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from control.geometry import Array, wrap_angle

# 99.9 % chi-square quantiles by degrees of freedom (2 per tag)
_CHI2_999 = {2: 13.82, 4: 18.47, 6: 22.46, 8: 26.12}


@dataclass(frozen=True, slots=True)
class EkfState:
    x: Array
    P: Array


def init_state(x0: Array, sigma0: Array) -> EkfState:
    """State with a diagonal covariance of standard deviations ``sigma0``."""
    return EkfState(np.asarray(x0, dtype=float).copy(), np.diag(np.asarray(sigma0, dtype=float) ** 2))


def pose_from_tags(tags: Array, offsets: Array) -> tuple[float, float, float]:
    """Closed-form pose from two or more tags (least squares, rigid fit).

    >>> pose_from_tags(np.array([[1.0, 0.8], [1.0, -0.8]]), np.array([[0.0, 0.8], [0.0, -0.8]]))
    (1.0, 0.0, 0.0)
    """
    t = np.asarray(tags, dtype=float)
    o = np.asarray(offsets, dtype=float)
    tc, oc = t.mean(axis=0), o.mean(axis=0)
    a, b = t - tc, o - oc
    num = float(np.sum(b[:, 0] * a[:, 1] - b[:, 1] * a[:, 0]))
    den = float(np.sum(b[:, 0] * a[:, 0] + b[:, 1] * a[:, 1]))
    th = math.atan2(num, den)
    c, s = math.cos(th), math.sin(th)
    x = tc[0] - (c * oc[0] - s * oc[1])
    y = tc[1] - (s * oc[0] + c * oc[1])
    return float(x) + 0.0, float(y) + 0.0, th + 0.0


def predict_unicycle(st: EkfState, v_mps: float, omega_radps: float, dt_s: float,
                     sigma_v: float, sigma_omega: float) -> EkfState:
    """Propagate (x, y, theta) with odometry speeds; noise on v and omega.

    >>> s = predict_unicycle(init_state(np.zeros(3), np.full(3, 0.1)), 0.5, 0.0, 2.0, 0.01, 0.01)
    >>> s.x.round(6).tolist()
    [1.0, 0.0, 0.0]
    """
    x, y, th = st.x
    c, s = math.cos(th), math.sin(th)
    xn = np.array([x + v_mps * dt_s * c, y + v_mps * dt_s * s, wrap_angle(th + omega_radps * dt_s)])
    f = np.array([[1.0, 0.0, -v_mps * dt_s * s], [0.0, 1.0, v_mps * dt_s * c], [0.0, 0.0, 1.0]])
    g = np.array([[dt_s * c, 0.0], [dt_s * s, 0.0], [0.0, dt_s]])
    q = g @ np.diag([sigma_v**2, sigma_omega**2]) @ g.T
    return EkfState(xn, f @ st.P @ f.T + q)


def predict_constant_velocity(st: EkfState, dt_s: float, sigma_acc: float,
                              sigma_alpha: float) -> EkfState:
    """Propagate (x, y, theta, vx, vy, omega) at constant velocity.

    >>> s = predict_constant_velocity(init_state(np.array([0, 0, 0, .1, 0, 0.]), np.full(6, .1)), 2.0, .1, .1)
    >>> s.x.round(6).tolist()
    [0.2, 0.0, 0.0, 0.1, 0.0, 0.0]
    """
    f = np.eye(6)
    f[0, 3] = f[1, 4] = f[2, 5] = dt_s
    xn = f @ st.x
    xn[2] = wrap_angle(xn[2])
    g = np.zeros((6, 3))
    g[0, 0] = g[1, 1] = g[2, 2] = 0.5 * dt_s**2
    g[3, 0] = g[4, 1] = g[5, 2] = dt_s
    q = g @ np.diag([sigma_acc**2, sigma_acc**2, sigma_alpha**2]) @ g.T
    return EkfState(xn, f @ st.P @ f.T + q)


def update_tags(st: EkfState, tags: Array, offsets: Array, sigma_m: float,
                gate: bool = True) -> tuple[EkfState, bool]:
    """EKF update with tag positions; returns (state, accepted).

    >>> s0 = init_state(np.zeros(3), np.array([1.0, 1.0, 0.5]))
    >>> s1, ok = update_tags(s0, np.array([[0.3, 0.25], [0.1, 0.25]]), np.array([[0.1, 0], [-0.1, 0]]), 0.01)
    >>> ok, s1.x.round(2).tolist()
    (True, [0.2, 0.25, 0.0])
    """
    th = float(st.x[2])
    c, s = math.cos(th), math.sin(th)
    o = np.asarray(offsets, dtype=float)
    k = len(o)
    n = len(st.x)
    h = np.zeros((2 * k, n))
    z_pred = np.zeros(2 * k)
    for i, (ox, oy) in enumerate(o):
        z_pred[2 * i] = st.x[0] + c * ox - s * oy
        z_pred[2 * i + 1] = st.x[1] + s * ox + c * oy
        h[2 * i, 0] = h[2 * i + 1, 1] = 1.0
        h[2 * i, 2] = -s * ox - c * oy
        h[2 * i + 1, 2] = c * ox - s * oy
    innov = np.asarray(tags, dtype=float).reshape(-1) - z_pred
    r = np.eye(2 * k) * sigma_m**2
    s_mat = h @ st.P @ h.T + r
    if gate:
        d2 = float(innov @ np.linalg.solve(s_mat, innov))
        if d2 > _CHI2_999.get(2 * k, 3.0 * 2 * k):
            return st, False
    gain = st.P @ h.T @ np.linalg.inv(s_mat)
    x = st.x + gain @ innov
    x[2] = wrap_angle(x[2])
    i_kh = np.eye(n) - gain @ h
    p = i_kh @ st.P @ i_kh.T + gain @ r @ gain.T  # Joseph form: stays symmetric PSD
    return EkfState(x, p), True
