"""Per-body pose estimators for the controller: ``ekf`` or ``raw``.

``raw`` is the paper's behaviour: the tracker's pose as is (heading from two
noisy tags) and no velocity. ``ekf`` runs :mod:`control.estimator`: robots
fuse tags with their wheel odometry speeds, the box uses a
constant-velocity model; outliers beyond the 99.9 % gate are rejected.
"""

from __future__ import annotations

import numpy as np

from control.estimator import (
    EkfState,
    init_state,
    predict_constant_velocity,
    predict_unicycle,
    update_tags,
)
from testbed.messages import Odometry, TrackedPose
from testbed.scenario import EstimatorConfig


class BodyEstimator:
    """Pose (and for the box, velocity) of one body in the world frame."""

    def __init__(self, cfg: EstimatorConfig, sigma_tag_m: float, is_box: bool) -> None:
        # a perfect tracker (sigma 0) still needs a non-singular measurement model
        self.cfg, self.sigma, self.is_box = cfg, max(sigma_tag_m, 0.01), is_box
        self.st: EkfState | None = None
        self.t_ns = 0
        self.last_meas_ns: int | None = None
        self.rejected = 0
        self._raw: tuple[float, float, float] | None = None
        self._odom: tuple[float, float] = (0.0, 0.0)

    def _predict_to(self, t_ns: int) -> None:
        if self.st is None or t_ns <= self.t_ns:
            return
        dt = (t_ns - self.t_ns) * 1e-9
        if self.is_box:
            self.st = predict_constant_velocity(self.st, dt, self.cfg.box_sigma_acc_mps2,
                                                self.cfg.box_sigma_alpha_radps2)
        else:
            v, w = self._odom
            self.st = predict_unicycle(self.st, v, w, dt, self.cfg.sigma_v_mps,
                                       self.cfg.sigma_omega_radps)
        self.t_ns = t_ns

    def on_odometry(self, msg: Odometry) -> None:
        self._predict_to(msg.stamp_ns)
        self._odom = (msg.v_mps, msg.omega_radps)

    def on_pose(self, msg: TrackedPose) -> None:
        self.last_meas_ns = msg.stamp_ns
        self._raw = (msg.x_m, msg.y_m, msg.heading_rad)
        if self.cfg.kind == "raw":
            return
        tags = np.array(msg.tags_world_m)
        offs = np.array(msg.tag_offsets_body_m)
        if self.st is None:
            x0 = [msg.x_m, msg.y_m, msg.heading_rad] + ([0.0, 0.0, 0.0] if self.is_box else [])
            s0 = [self.sigma, self.sigma, 1.0] + ([0.3, 0.3, 0.3] if self.is_box else [])
            self.st = init_state(np.array(x0), np.array(s0))
            self.t_ns = msg.stamp_ns
        self._predict_to(msg.stamp_ns)
        self.st, ok = update_tags(self.st, tags, offs, self.sigma, gate=self.cfg.gate)
        if not ok:
            self.rejected += 1
            if self.rejected % 5 == 0:  # persistent disagreement: re-initialise, don't lock out
                self.st = None

    def ready(self) -> bool:
        return self._raw is not None if self.cfg.kind == "raw" else self.st is not None

    def pose(self, now_ns: int) -> tuple[float, float, float]:
        if self.cfg.kind == "raw" or self.st is None:
            assert self._raw is not None
            return self._raw
        self._predict_to(now_ns)
        x = self.st.x
        return float(x[0]), float(x[1]), float(x[2])

    def velocity(self, now_ns: int) -> tuple[float, float, float]:
        if self.cfg.kind == "raw" or self.st is None or not self.is_box:
            return 0.0, 0.0, 0.0
        self._predict_to(now_ns)
        x = self.st.x
        return float(x[3]), float(x[4]), float(x[5])
