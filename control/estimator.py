"""Pose estimators: extended Kalman filters fusing UWB tags with motion.

Pure functions over caller-owned ``(x, P)`` state. A measurement is the
world positions of a body's tags, each ``offset`` (body frame) from the body
origin with isotropic noise ``sigma_m``. Innovations beyond a chi-square
gate are rejected (tracker outliers), and the caller is told.

Robot model (state x, y, theta): unicycle driven by the wheel odometry's
(v, omega). Box model (state x, y, theta, vx, vy, omega): constant velocity
with white acceleration noise. The noise of both is held over each
prediction step, so Q depends on how the time is cut into steps (between
the events' stamps); an oracle with the same events cuts it the same way.
A heading can also be measured directly (:func:`update_heading`): the box's,
from the line through two points on its face (:func:`face_heading`).

Measurements come late: a tracker pose is stamped when its truth was sampled
and arrives 40-140 ms later, after odometry stamped later than it.
:class:`HistoryEkf` keeps the last ``horizon`` of checkpoints (the state
after each input or measurement, in stamp order) and fuses a late one at its
own stamp by re-filtering from the checkpoint before it, so it equals a
filter that got everything on time; reading it never changes it. NEES/NIS
with :func:`chi2_quantile` check its consistency.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Literal, Protocol, cast

import numpy as np
from numpy.typing import ArrayLike

from control.geometry import Array, wrap_angle

# the gufuncs np.linalg.solve and inv call, without their ~2.5 us of argument checks
# (None in a numpy that moved them: then the public functions)
_ula: Any = getattr(np.linalg, "_umath_linalg", None)

# 99.9 % chi-square quantiles by degrees of freedom (2 per tag; 1 for a heading)
_CHI2_999 = {1: 10.83, 2: 13.82, 4: 18.47, 6: 22.46, 8: 26.12}

# The filters below run ~10^4 times per trial on 3x3 and 6x6 matrices, where numpy's
# per-call overhead is most of the cost. They build their matrices from Python floats
# and cache what depends only on constants, but keep every numpy product as written:
# the matrix products go to BLAS (fused multiply-adds, its own summation order), so
# scalar code would change the last bits, and the simulation's logs with them.


def _frozen(a: Array) -> Array:
    a.flags.writeable = False  # shared by the cache: nobody may change it
    return a


@lru_cache(maxsize=64)
def _diag2(a: float, b: float) -> Array:
    """``np.diag([a, b])``, cached (a model's noise variances)."""
    return _frozen(np.diag([a, b]))


@lru_cache(maxsize=16)
def _eye(n: int) -> Array:
    return _frozen(np.eye(n))


@lru_cache(maxsize=16)
def _noise_eye(n: int, var: float) -> Array:
    """``np.eye(n) * var``: the measurement noise R of ``n / 2`` tags."""
    return _frozen(np.eye(n) * var)


@lru_cache(maxsize=256)
def _cv_step(dt_s: float, sigma_acc: float, sigma_alpha: float) -> tuple[Array, Array]:
    """F and Q of :func:`predict_constant_velocity` for one step (the box's steps repeat:
    the tracker's period)."""
    f = np.eye(6)
    f[0, 3] = f[1, 4] = f[2, 5] = dt_s
    g = np.zeros((6, 3))
    g[0, 0] = g[1, 1] = g[2, 2] = 0.5 * dt_s**2
    g[3, 0] = g[4, 1] = g[5, 2] = dt_s
    q = g @ np.diag([sigma_acc**2, sigma_acc**2, sigma_alpha**2]) @ g.T
    return _frozen(f), _frozen(q)


def _solve(a: Array, b: Array) -> Array:
    """``np.linalg.solve(a, b)`` for a square ``a`` and a vector ``b`` (same LAPACK call)."""
    if _ula is None:  # pragma: no cover
        return cast(Array, np.linalg.solve(a, b))
    with np.errstate(invalid="call", call=_singular, over="ignore", divide="ignore",
                     under="ignore"):
        r: Array = _ula.solve1(a, b, signature="dd->d")
    return r


def _inv(a: Array) -> Array:
    """``np.linalg.inv(a)`` (same LAPACK call)."""
    if _ula is None:  # pragma: no cover
        return cast(Array, np.linalg.inv(a))
    with np.errstate(invalid="call", call=_singular, over="ignore", divide="ignore",
                     under="ignore"):
        r: Array = _ula.inv(a, signature="d->d")
    return r


def _singular(err: str, flag: int) -> None:
    raise np.linalg.LinAlgError("Singular matrix")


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
    x, y, th = st.x.tolist()
    c, s = math.cos(th), math.sin(th)
    xn = np.array([x + v_mps * dt_s * c, y + v_mps * dt_s * s, wrap_angle(th + omega_radps * dt_s)])
    # flat lists reshaped: the same C-ordered arrays, half the cost of nested ones
    f = np.array([1.0, 0.0, -v_mps * dt_s * s, 0.0, 1.0, v_mps * dt_s * c, 0.0, 0.0, 1.0]
                 ).reshape(3, 3)
    g = np.array([dt_s * c, 0.0, dt_s * s, 0.0, 0.0, dt_s]).reshape(3, 2)
    q = g @ _diag2(sigma_v**2, sigma_omega**2) @ g.T
    return EkfState(xn, f @ st.P @ f.T + q)


def predict_constant_velocity(st: EkfState, dt_s: float, sigma_acc: float,
                              sigma_alpha: float) -> EkfState:
    """Propagate (x, y, theta, vx, vy, omega) at constant velocity.

    >>> s = predict_constant_velocity(init_state(np.array([0, 0, 0, .1, 0, 0.]), np.full(6, .1)), 2.0, .1, .1)
    >>> s.x.round(6).tolist()
    [0.2, 0.0, 0.0, 0.1, 0.0, 0.0]
    """
    # the cache keys by value, and -0.0 == 0.0: a zero step is built afresh, its sign kept
    step = _cv_step if dt_s != 0.0 else _cv_step.__wrapped__
    f, q = step(dt_s, sigma_acc, sigma_alpha)
    xn = f @ st.x
    xn[2] = wrap_angle(xn[2])
    return EkfState(xn, f @ st.P @ f.T + q)


def update_tags(st: EkfState, tags: Array, offsets: Array, sigma_m: float,
                gate: bool = True) -> tuple[EkfState, bool]:
    """EKF update with tag positions; returns (state, accepted).

    >>> s0 = init_state(np.zeros(3), np.array([1.0, 1.0, 0.5]))
    >>> s1, ok = update_tags(s0, np.array([[0.3, 0.25], [0.1, 0.25]]), np.array([[0.1, 0], [-0.1, 0]]), 0.01)
    >>> ok, s1.x.round(2).tolist()
    (True, [0.2, 0.25, 0.0])
    """
    new, ok, _ = update_tags_nis(st, tags, offsets, sigma_m, gate)
    return new, ok


def update_tags_nis(st: EkfState, tags: Array, offsets: Array, sigma_m: float,
                    gate: bool = True) -> tuple[EkfState, bool, float]:
    """:func:`update_tags` that also returns the innovation's NIS (chi-square, 2 dof per tag).

    A rejected measurement leaves the state as it was; its NIS says by how much it missed.

    >>> s0 = init_state(np.zeros(3), np.array([0.1, 0.1, 0.1]))
    >>> offs = np.array([[0.1, 0], [-0.1, 0]])
    >>> _, ok, nis = update_tags_nis(s0, np.array([[0.1, 0.1], [-0.1, 0.1]]), offs, 0.1)
    >>> ok, round(nis, 3)  # 0.1 m off along y: (0.1**2 + 0.1**2) / 0.03 in the (1, 1) direction
    (True, 0.667)
    >>> _, ok, nis = update_tags_nis(s0, np.array([[1.1, 0.0], [0.9, 0.0]]), offs, 0.1)
    >>> ok, round(nis, 1)  # 1 m off: far beyond the 99.9 % gate
    (False, 66.7)
    """
    x0, x1, th = st.x[:3].tolist()
    c, s = math.cos(th), math.sin(th)
    o = offsets.tolist() if isinstance(offsets, np.ndarray) else np.asarray(offsets, float).tolist()
    k = len(o)
    n = len(st.x)
    pad = [0.0] * (n - 3)
    hs: list[float] = []  # H, row by row
    zp: list[float] = []
    for ox, oy in o:
        zp += [x0 + c * ox - s * oy, x1 + s * ox + c * oy]
        hs += [1.0, 0.0, -s * ox - c * oy, *pad, 0.0, 1.0, c * ox - s * oy, *pad]
    h = np.array(hs).reshape(2 * k, n)
    innov = np.asarray(tags, dtype=float).reshape(-1) - np.array(zp)
    r = _noise_eye(2 * k, sigma_m**2)
    s_mat = h @ st.P @ h.T + r
    d2 = float(innov @ _solve(s_mat, innov))
    if gate and d2 > _CHI2_999.get(2 * k, 3.0 * 2 * k):
        return st, False, d2
    gain = st.P @ h.T @ _inv(s_mat)
    x = st.x + gain @ innov
    x[2] = wrap_angle(x[2])
    i_kh = _eye(n) - gain @ h
    p = i_kh @ st.P @ i_kh.T + gain @ r @ gain.T  # Joseph form: stays symmetric PSD
    return EkfState(x, p), True, d2


def update_heading(st: EkfState, z_rad: float, sigma_rad: float,
                   gate: bool = True) -> tuple[EkfState, bool, float]:
    """EKF update with a direct measurement of the heading ``x[2]``; (state, accepted, NIS).

    >>> s0 = init_state(np.array([0.0, 0.0, 0.1, 0.0, 0.0, 0.0]), np.full(6, 0.1))
    >>> s1, ok, nis = update_heading(s0, 0.0, 0.1)  # as sure as the prior: halfway
    >>> ok, round(float(s1.x[2]), 6), round(float(s1.P[2, 2]), 6), round(nis, 3)
    (True, 0.05, 0.005, 0.5)
    """
    innov = wrap_angle(z_rad - float(st.x[2]))
    s_var = float(st.P[2, 2]) + sigma_rad**2
    d2 = innov**2 / s_var
    if gate and d2 > _CHI2_999[1]:
        return st, False, d2
    n = len(st.x)
    gain = st.P[:, 2] / s_var
    x = st.x + gain * innov
    x[2] = wrap_angle(float(x[2]))
    i_kh = np.eye(n)
    i_kh[:, 2] -= gain
    p = i_kh @ st.P @ i_kh.T + np.outer(gain, gain) * sigma_rad**2  # Joseph form
    return EkfState(x, p), True, d2


def face_heading(p1_xy: Array, p2_xy: Array, cov1_xy: Array,
                 cov2_xy: Array) -> tuple[float, float]:
    """The heading of a body (the normal of its face) from two points on that face, and
    its variance [rad^2] from the points' 2x2 covariances.

    Point 1 is on the body's left (+y of its frame), as robot 1 on the pushed face of
    the two-robot cluster, so this is the cluster's theta_c (eq. 6) in the world frame.
    A displacement of either point along the normal turns the line by it over the
    spacing ``L``: var = (n' C1 n + n' C2 n) / L^2.

    >>> h, var = face_heading(np.array([1.0, 0.5]), np.array([1.0, -0.5]), np.eye(2) * 0.01, np.eye(2) * 0.01)
    >>> round(h, 6), round(var, 6)
    (0.0, 0.02)
    """
    p1, p2 = np.asarray(p1_xy, dtype=float), np.asarray(p2_xy, dtype=float)
    dx, dy = float(p2[0] - p1[0]), float(p1[1] - p2[1])
    heading = math.atan2(dx, dy)
    n = np.array([math.cos(heading), math.sin(heading)])
    var = float(n @ np.asarray(cov1_xy) @ n + n @ np.asarray(cov2_xy) @ n) / (dx * dx + dy * dy)
    return heading + 0.0, var


# -- consistency: NEES, NIS and their chi-square bands --------------------------------

def chi2_cdf(x: float, dof: int) -> float:
    """P(X <= x) for X chi-square with ``dof`` degrees of freedom (series of the
    regularised lower incomplete gamma function; exact to ~1e-14).

    >>> round(chi2_cdf(2.0, 2), 6), round(1 - math.exp(-1.0), 6)
    (0.632121, 0.632121)
    """
    if x <= 0.0:
        return 0.0
    a, z = 0.5 * dof, 0.5 * x
    term = total = 1.0 / a
    n = 0
    while term > 1e-17 * total:
        n += 1
        term *= z / (a + n)
        total += term
    return min(1.0, math.exp(a * math.log(z) - z - math.lgamma(a)) * total)


def chi2_quantile(p: float, dof: int) -> float:
    """The ``p`` quantile of the chi-square distribution with ``dof`` degrees of freedom
    (bisection on :func:`chi2_cdf`; scipy's ``chi2.ppf`` without scipy).

    >>> round(chi2_quantile(0.025, 3), 4), round(chi2_quantile(0.975, 3), 3)
    (0.2158, 9.348)
    >>> round(chi2_quantile(0.999, 4), 2)  # the 4-dof gate of update_tags
    18.47
    """
    if not 0.0 < p < 1.0 or dof < 1:
        raise ValueError(f"expected 0 < p < 1 and dof >= 1, got p={p}, dof={dof}")
    lo, hi = 0.0, float(dof)
    while chi2_cdf(hi, dof) < p:
        lo, hi = hi, 2.0 * hi
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if chi2_cdf(mid, dof) < p:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-12 * max(1.0, hi):
            break
    return 0.5 * (lo + hi)


def nees(x_true: Array, st: EkfState) -> float:
    """Normalised estimation error squared of ``st`` against the truth (heading wrapped);
    chi-square with len(x) dof when the filter is consistent.

    >>> round(nees(np.array([0.1, 0.0, 0.0]), init_state(np.zeros(3), np.full(3, 0.1))), 6)
    1.0
    """
    e = np.asarray(x_true, dtype=float) - st.x
    e[2] = wrap_angle(float(e[2]))
    return float(e @ np.linalg.solve(st.P, e))


# -- late measurements: a filter with a history ---------------------------------------

class MotionModel(Protocol):
    """A prediction step: ``u`` is the input in effect over the step (may be empty)."""

    def predict(self, st: EkfState, u: tuple[float, ...], dt_s: float) -> EkfState: ...


@dataclass(frozen=True, slots=True)
class UnicycleModel:
    """:func:`predict_unicycle` with ``u = (v_mps, omega_radps)`` from odometry."""

    sigma_v: float
    sigma_omega: float

    def predict(self, st: EkfState, u: tuple[float, ...], dt_s: float) -> EkfState:
        return predict_unicycle(st, u[0], u[1], dt_s, self.sigma_v, self.sigma_omega)


@dataclass(frozen=True, slots=True)
class ConstantVelocityModel:
    """:func:`predict_constant_velocity`; takes no input."""

    sigma_acc: float
    sigma_alpha: float

    def predict(self, st: EkfState, u: tuple[float, ...], dt_s: float) -> EkfState:
        return predict_constant_velocity(st, dt_s, self.sigma_acc, self.sigma_alpha)


@dataclass(frozen=True, slots=True)
class Checkpoint:
    """The filter just after one event at ``stamp_ns``: the event and the state it left.

    ``kind`` "start" (the prior), "input" (``u`` is the new input), "tags" (``z`` at
    ``offsets``) or "heading" (``z`` = [heading]); ``accepted`` and ``nis`` from the
    update, ``sigma_m`` its noise [m or rad]. ``u`` is the input in effect from here to
    the next checkpoint.
    """

    stamp_ns: int
    kind: Literal["start", "input", "tags", "heading"]
    state: EkfState
    u: tuple[float, ...] = ()
    z: Array | None = None
    offsets: Array | None = None
    sigma_m: float = 0.0
    gate: bool = True
    accepted: bool | None = None
    nis: float | None = None


@dataclass(frozen=True, slots=True)
class MeasurementResult:
    """How one measurement was fused: accepted by the gate, its NIS and the NIS's dof."""

    accepted: bool
    nis: float
    dof: int


class HistoryEkf:
    """An EKF over inputs and tag measurements that may arrive out of stamp order.

    It keeps the checkpoints of at least the last ``horizon_ns`` (before the newest
    stamp). An event stamped before the newest one is inserted after the last
    checkpoint at or before its stamp, and everything after it is re-applied in
    order (predict between stamps with the input in effect, re-gate each
    measurement), so the result is exactly that of a filter that got all events in
    stamp order (equal stamps: in arrival order). An event older than the oldest
    checkpoint is dropped and counted in ``dropped``. :meth:`state_at` predicts a
    copy; nothing but ``add_*`` changes the filter.

    >>> f = HistoryEkf(UnicycleModel(0.05, 0.1), init_state(np.zeros(3), np.full(3, 0.1)), 0, (0.0, 0.0))
    >>> f.add_input(1_000_000_000, (0.5, 0.0))
    True
    >>> f.pose_at(3_000_000_000)
    (1.0, 0.0, 0.0)
    >>> f.add_input(500_000_000, (0.2, 0.0))  # late: in effect from 0.5 s to 1 s
    True
    >>> round(f.pose_at(3_000_000_000)[0], 6)
    1.1
    >>> r = f.add_tags(2_000_000_000, np.array([[0.7, 0.0], [0.5, 0.0]]), np.array([[0.1, 0], [-0.1, 0]]), 0.05)
    >>> r.accepted, round(f.pose_at(2_000_000_000)[0], 2)  # at 2 s: 0.6 predicted, 0.6 seen
    (True, 0.6)
    >>> f.add_input(-1, (0.0, 0.0)), f.dropped  # before the history
    (False, 1)
    """

    def __init__(self, model: MotionModel, st0: EkfState, t0_ns: int,
                 u0: tuple[float, ...] = (), horizon_ns: int = 2_000_000_000) -> None:
        if horizon_ns <= 0:
            raise ValueError(f"horizon_ns: expected > 0, got {horizon_ns}")
        self.model, self.horizon_ns = model, horizon_ns
        self._cps: list[Checkpoint] = [Checkpoint(t0_ns, "start", st0, tuple(u0))]
        self.dropped = 0  # events older than the history
        self.events = 0  # events added (not dropped): a reader's cache key
        self.replayed = 0  # events re-applied after a late one (the cost of lateness)

    @property
    def t_ns(self) -> int:
        """The newest event's stamp."""
        return self._cps[-1].stamp_ns

    @property
    def start_ns(self) -> int:
        """The oldest checkpoint's stamp: events stamped earlier are dropped."""
        return self._cps[0].stamp_ns

    @property
    def checkpoints(self) -> tuple[Checkpoint, ...]:
        return tuple(self._cps)

    def add_input(self, stamp_ns: int, u: tuple[float, ...]) -> bool:
        """A new input in effect from ``stamp_ns``; False if older than the history."""
        return self._insert(Checkpoint(stamp_ns, "input", self._cps[0].state, tuple(u))) is not None

    def add_tags(self, stamp_ns: int, tags: ArrayLike, offsets: ArrayLike, sigma_m: float,
                 gate: bool = True) -> MeasurementResult | None:
        """Tag positions measured at ``stamp_ns`` (k x 2, world frame, and their k x 2
        offsets in the body frame: arrays or nested sequences, copied); None if older
        than the history."""
        z = np.array(tags, dtype=float)
        offs = np.array(offsets, dtype=float)
        cp = Checkpoint(stamp_ns, "tags", self._cps[0].state, (), z, offs, sigma_m, gate)
        return self._result(self._insert(cp), 2 * len(offs))

    def add_heading(self, stamp_ns: int, heading_rad: float, sigma_rad: float,
                    gate: bool = True) -> MeasurementResult | None:
        """A measurement of the heading ``x[2]`` at ``stamp_ns``; None if older than the history."""
        cp = Checkpoint(stamp_ns, "heading", self._cps[0].state, (), np.array([heading_rad]),
                        None, sigma_rad, gate)
        return self._result(self._insert(cp), 1)

    @staticmethod
    def _result(done: Checkpoint | None, dof: int) -> MeasurementResult | None:
        if done is None:
            return None
        assert done.accepted is not None and done.nis is not None
        return MeasurementResult(done.accepted, done.nis, dof)

    def state_at(self, t_ns: int) -> EkfState:
        """The estimate at ``t_ns`` (predicted from the last checkpoint at or before it;
        no earlier than the history's start), a new object: the filter is not changed."""
        i = max(0, bisect_right(self._cps, t_ns, key=_stamp) - 1)
        cp = self._cps[i]
        return self.model.predict(cp.state, cp.u, max(0, t_ns - cp.stamp_ns) * 1e-9)

    def pose_at(self, t_ns: int) -> tuple[float, float, float]:
        """(x, y, theta) of :meth:`state_at`."""
        x = self.state_at(t_ns).x
        return float(x[0]), float(x[1]), float(x[2])

    def _insert(self, ev: Checkpoint) -> Checkpoint | None:
        """Insert, re-apply from there, let go of what is older than the horizon;
        the event as applied, or None if it was older than the history."""
        cps = self._cps
        if ev.stamp_ns < cps[0].stamp_ns:
            self.dropped += 1
            return None
        self.events += 1
        if ev.stamp_ns >= cps[-1].stamp_ns:  # the newest: bisect's answer without its calls
            i = len(cps)
        else:
            i = bisect_right(cps, ev.stamp_ns, key=_stamp)  # after equal stamps: arrival order
        cps.insert(i, ev)
        for j in range(i, len(cps)):
            cps[j] = self._apply(cps[j - 1], cps[j])
        self.replayed += len(cps) - 1 - i
        done = cps[i]
        oldest = cps[-1].stamp_ns - self.horizon_ns
        if len(cps) > 2 and cps[1].stamp_ns <= oldest:  # else nothing to cut (cut <= 0)
            cut = bisect_right(cps, oldest, key=_stamp) - 1
            del cps[:cut]  # keep the last checkpoint at or before the horizon as the base
        return done

    def _apply(self, prev: Checkpoint, ev: Checkpoint) -> Checkpoint:
        st = self.model.predict(prev.state, prev.u, (ev.stamp_ns - prev.stamp_ns) * 1e-9)
        # Checkpoint(...) in full, not dataclasses.replace: ~6 us less on every event
        if ev.kind in ("start", "input"):
            return Checkpoint(ev.stamp_ns, ev.kind, st, ev.u, ev.z, ev.offsets, ev.sigma_m,
                              ev.gate, ev.accepted, ev.nis)
        assert ev.z is not None
        if ev.kind == "heading":
            new, ok, nis = update_heading(st, float(ev.z[0]), ev.sigma_m, ev.gate)
        else:
            assert ev.offsets is not None
            new, ok, nis = update_tags_nis(st, ev.z, ev.offsets, ev.sigma_m, ev.gate)
        return Checkpoint(ev.stamp_ns, ev.kind, new, prev.u, ev.z, ev.offsets, ev.sigma_m,
                          ev.gate, ok, nis)


def _stamp(cp: Checkpoint) -> int:
    return cp.stamp_ns
