"""Per-body pose estimators for the controller: ``ekf`` or ``raw``.

``raw`` is the paper's behaviour: the tracker's newest pose as is (heading
from two noisy tags) and no velocity. ``ekf`` runs :mod:`control.estimator`:
robots fuse tags with their wheel odometry speeds, the box uses a
constant-velocity model; outliers beyond the 99.9 % gate are rejected.

Tracker poses are stamped when their truth was sampled and arrive 40-140 ms
later, after odometry stamped later than them: the filter keeps the last
``history_s`` of checkpoints and fuses each message at its own stamp
(:class:`control.estimator.HistoryEkf`), as if everything had come on time.
Reading a pose or a velocity never changes the filter.

With ``contact_heading`` the box's heading is also measured by the contact
geometry (:func:`fuse_contact_heading`): two robots pressing on the pushed
face lie along it, and their positions are known far better than the box's
two tags tell its heading.
"""

from __future__ import annotations

import math
from bisect import insort

import numpy as np

from control.estimator import (
    ConstantVelocityModel,
    EkfState,
    HistoryEkf,
    MotionModel,
    UnicycleModel,
    face_heading,
    init_state,
)
from testbed.messages import Odometry, TrackedPose
from testbed.scenario import EstimatorConfig


class BodyEstimator:
    """Pose (and for the box, velocity) of one body in the world frame."""

    def __init__(self, cfg: EstimatorConfig, sigma_tag_m: float, is_box: bool) -> None:
        # a perfect tracker (sigma 0) still needs a non-singular measurement model
        self.cfg, self.sigma, self.is_box = cfg, max(sigma_tag_m, 0.01), is_box
        self.model: MotionModel = (
            ConstantVelocityModel(cfg.box_sigma_acc_mps2, cfg.box_sigma_alpha_radps2) if is_box
            else UnicycleModel(cfg.sigma_v_mps, cfg.sigma_omega_radps))
        self.horizon_ns = round(cfg.history_s * 1e9)
        self.filter: HistoryEkf | None = None
        self.last_meas_ns: int | None = None
        self.rejected = 0  # measurements the gate refused
        self.dropped_old = 0  # messages stamped before the filter's history: not used
        self.heading_rejected = 0  # contact-geometry headings the gate refused (not re-inits)
        self._raw: tuple[float, float, float] | None = None
        self._raw_ns: int | None = None
        # recent odometry (stamp_ns, v, omega), also before the filter starts: it restarts with it
        self._odom: list[tuple[int, float, float]] = []
        # the last read's (t_ns, filter, its event count, x): a tick reads the box's pose
        # and velocity at the same instant, one prediction for both
        self._read: tuple[int, HistoryEkf, int, list[float]] | None = None

    @property
    def st(self) -> EkfState | None:
        """The filter's state after its newest event (None before the first pose)."""
        return None if self.filter is None else self.filter.checkpoints[-1].state

    def on_odometry(self, msg: Odometry) -> None:
        if self.is_box:
            return
        if self._odom and msg.stamp_ns < self._odom[-1][0] - self.horizon_ns:
            self.dropped_old += 1
            return
        insort(self._odom, (msg.stamp_ns, msg.v_mps, msg.omega_radps))
        cut = self._odom[-1][0] - self.horizon_ns
        while len(self._odom) > 1 and self._odom[1][0] <= cut:
            self._odom.pop(0)  # keep one at or before the horizon: the input in effect there
        if self.filter is not None and not self.filter.add_input(msg.stamp_ns, (msg.v_mps,
                                                                                  msg.omega_radps)):
            self.dropped_old += 1

    def _start(self, msg: TrackedPose) -> HistoryEkf:
        """A filter from the tracker's pose at its stamp, with the odometry in effect then."""
        x0 = [msg.x_m, msg.y_m, msg.heading_rad] + ([0.0, 0.0, 0.0] if self.is_box else [])
        s0 = [self.sigma, self.sigma, 1.0] + ([0.3, 0.3, 0.3] if self.is_box else [])
        t0 = msg.stamp_ns
        before = [(v, w) for t, v, w in self._odom if t <= t0]
        u0: tuple[float, ...] = () if self.is_box else (before[-1] if before else (0.0, 0.0))
        f = HistoryEkf(self.model, init_state(np.array(x0), np.array(s0)), t0, u0, self.horizon_ns)
        for t, v, w in self._odom:
            if t > t0:
                f.add_input(t, (v, w))
        return f

    def on_pose(self, msg: TrackedPose) -> None:
        if self.last_meas_ns is None or msg.stamp_ns > self.last_meas_ns:
            self.last_meas_ns = msg.stamp_ns
        if self._raw_ns is None or msg.stamp_ns >= self._raw_ns:  # a late one is not the newest
            self._raw, self._raw_ns = (msg.x_m, msg.y_m, msg.heading_rad), msg.stamp_ns
        if self.cfg.kind == "raw":
            return
        if self.filter is None:
            self.filter = self._start(msg)
        r = self.filter.add_tags(msg.stamp_ns, msg.tags_world_m, msg.tag_offsets_body_m,
                                 self.sigma, gate=self.cfg.gate)  # it makes its own arrays
        if r is None:
            self.dropped_old += 1
        elif not r.accepted:
            self.rejected += 1
            if self.rejected % 5 == 0:  # persistent disagreement: re-initialise, don't lock out
                self.filter = None

    def on_heading(self, stamp_ns: int, heading_rad: float, sigma_rad: float) -> bool | None:
        """A heading measured at ``stamp_ns`` (the box's, from contact); whether it was
        accepted, None when there is no filter or it is older than the history."""
        if self.cfg.kind == "raw" or self.filter is None:
            return None
        r = self.filter.add_heading(stamp_ns, heading_rad, sigma_rad, gate=self.cfg.gate)
        if r is None:
            self.dropped_old += 1
            return None
        if not r.accepted:
            self.heading_rejected += 1
        return r.accepted

    def state(self, now_ns: int) -> EkfState | None:
        """The filter's full estimate at ``now_ns`` (None without one); a pure read."""
        return None if self.cfg.kind == "raw" or self.filter is None else self.filter.state_at(now_ns)

    def _x_at(self, f: HistoryEkf, now_ns: int) -> list[float]:
        r = self._read
        if r is not None and r[0] == now_ns and r[1] is f and r[2] == f.events:
            return r[3]
        x: list[float] = f.state_at(now_ns).x.tolist()
        self._read = (now_ns, f, f.events, x)
        return x

    def ready(self) -> bool:
        return self._raw is not None if self.cfg.kind == "raw" else self.filter is not None

    def pose(self, now_ns: int) -> tuple[float, float, float]:
        """(x, y, heading) predicted to ``now_ns``; the tracker's newest pose without a filter."""
        if self.cfg.kind == "raw" or self.filter is None:
            assert self._raw is not None
            return self._raw
        x = self._x_at(self.filter, now_ns)
        return x[0], x[1], x[2]

    def velocity(self, now_ns: int) -> tuple[float, float, float]:
        """The box's (vx, vy, omega) at ``now_ns``; zeros for a robot or without a filter."""
        if self.cfg.kind == "raw" or self.filter is None or not self.is_box:
            return 0.0, 0.0, 0.0
        x = self._x_at(self.filter, now_ns)
        return x[3], x[4], x[5]


def fuse_contact_heading(box: BodyEstimator, robots: list[BodyEstimator], forces_n: list[float],
                         now_ns: int) -> bool | None:
    """The box's heading from its pushed face, fused at ``now_ns`` when configured.

    Two robots both pressing on the face (force readings >= ``contact_force_n``) lie
    along it, robot 1 on the box's left, so the line through their estimated positions
    gives the face's direction (:func:`control.estimator.face_heading`), with the
    variance of their estimates plus ``contact_sigma_rad`` squared. Returns whether
    the gate accepted it; None when it does not apply (off, no contact, no filters).
    """
    cfg = box.cfg
    if not cfg.contact_heading or len(robots) != 2 or min(forces_n) < cfg.contact_force_n:
        return None
    s1, s2 = robots[0].state(now_ns), robots[1].state(now_ns)
    if s1 is None or s2 is None:
        return None
    heading, var = face_heading(s1.x[:2], s2.x[:2], s1.P[:2, :2], s2.P[:2, :2])
    return box.on_heading(now_ns, heading, math.sqrt(var + cfg.contact_sigma_rad**2))
