"""The estimator's fast paths (issue 14, item 4) give the same bits as the plain numpy
formulas they replaced: the simulation's logs depend on every last bit of the filter.

The references below are the filter steps as they were written before (nested arrays,
np.diag, np.linalg.solve and inv, a fresh identity per call); the fast ones must equal
them exactly, not approximately, on random states, inputs and tags.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from control.estimator import (
    EkfState,
    HistoryEkf,
    UnicycleModel,
    init_state,
    predict_constant_velocity,
    predict_unicycle,
    update_tags_nis,
)
from control.geometry import wrap_angle


def ref_predict_unicycle(s: EkfState, v: float, w: float, dt: float, sv: float,
                         sw: float) -> EkfState:
    x, y, th = s.x
    c, sn = math.cos(th), math.sin(th)
    xn = np.array([x + v * dt * c, y + v * dt * sn, wrap_angle(th + w * dt)])
    f = np.array([[1.0, 0.0, -v * dt * sn], [0.0, 1.0, v * dt * c], [0.0, 0.0, 1.0]])
    g = np.array([[dt * c, 0.0], [dt * sn, 0.0], [0.0, dt]])
    q = g @ np.diag([sv**2, sw**2]) @ g.T
    return EkfState(xn, f @ s.P @ f.T + q)


def ref_predict_cv(s: EkfState, dt: float, sa: float, sal: float) -> EkfState:
    f = np.eye(6)
    f[0, 3] = f[1, 4] = f[2, 5] = dt
    xn = f @ s.x
    xn[2] = wrap_angle(xn[2])
    g = np.zeros((6, 3))
    g[0, 0] = g[1, 1] = g[2, 2] = 0.5 * dt**2
    g[3, 0] = g[4, 1] = g[5, 2] = dt
    q = g @ np.diag([sa**2, sa**2, sal**2]) @ g.T
    return EkfState(xn, f @ s.P @ f.T + q)


def ref_update_tags_nis(s: EkfState, tags: np.ndarray, offsets: np.ndarray, sigma: float,
                        gate: bool = True) -> tuple[EkfState, bool, float]:
    th = float(s.x[2])
    c, sn = math.cos(th), math.sin(th)
    o = np.asarray(offsets, dtype=float)
    k, n = len(o), len(s.x)
    h = np.zeros((2 * k, n))
    z_pred = np.zeros(2 * k)
    for i, (ox, oy) in enumerate(o):
        z_pred[2 * i] = s.x[0] + c * ox - sn * oy
        z_pred[2 * i + 1] = s.x[1] + sn * ox + c * oy
        h[2 * i, 0] = h[2 * i + 1, 1] = 1.0
        h[2 * i, 2] = -sn * ox - c * oy
        h[2 * i + 1, 2] = c * ox - sn * oy
    innov = np.asarray(tags, dtype=float).reshape(-1) - z_pred
    r = np.eye(2 * k) * sigma**2
    s_mat = h @ s.P @ h.T + r
    d2 = float(innov @ np.linalg.solve(s_mat, innov))
    gate_at = {2: 13.82, 4: 18.47, 6: 22.46, 8: 26.12}.get(2 * k, 3.0 * 2 * k)
    if gate and d2 > gate_at:
        return s, False, d2
    gain = s.P @ h.T @ np.linalg.inv(s_mat)
    x = s.x + gain @ innov
    x[2] = wrap_angle(x[2])
    i_kh = np.eye(n) - gain @ h
    return EkfState(x, i_kh @ s.P @ i_kh.T + gain @ r @ gain.T), True, d2


def same(a: EkfState, b: EkfState) -> bool:
    return a.x.tobytes() == b.x.tobytes() and a.P.tobytes() == b.P.tobytes()


def random_state(rng: np.random.Generator, n: int) -> EkfState:
    a = rng.normal(size=(n, n)) * rng.uniform(0.01, 0.5)
    x = rng.normal(size=n)
    x[2] = rng.uniform(-math.pi, math.pi)
    return EkfState(x, a @ a.T + 1e-4 * np.eye(n))


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_predictions_are_bit_identical(seed):
    rng = np.random.default_rng(seed)
    s3, s6 = random_state(rng, 3), random_state(rng, 6)
    v, w = rng.normal(0, 0.5), rng.normal(0, 0.5)
    dt = float(rng.choice([0.0, -0.0, 1 / 60, 0.1, rng.uniform(0, 0.3)]))
    sv, sw = rng.uniform(0.001, 0.2, size=2)
    assert same(predict_unicycle(s3, v, w, dt, sv, sw), ref_predict_unicycle(s3, v, w, dt, sv, sw))
    for _ in range(2):  # the second call of a step comes from the cache
        assert same(predict_constant_velocity(s6, dt, sv, sw), ref_predict_cv(s6, dt, sv, sw))


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from([3, 6]), st.integers(1, 4), st.booleans())
def test_tag_updates_are_bit_identical(seed, n, k, gate):
    rng = np.random.default_rng(seed)
    s = random_state(rng, n)
    offsets = rng.normal(0, 0.5, size=(k, 2))
    tags = rng.normal(0, 1.0, size=(k, 2)) * rng.choice([0.01, 0.3, 3.0])
    sigma = float(rng.uniform(0.01, 0.3))
    new, ok, nis = update_tags_nis(s, tags, offsets, sigma, gate)
    ref, ok_ref, nis_ref = ref_update_tags_nis(s, tags, offsets, sigma, gate)
    assert (ok, nis) == (ok_ref, nis_ref) and same(new, ref)
    assert new.P.flags.writeable and new.x.flags.writeable  # never a cache's frozen array


def test_a_history_filter_equals_one_built_from_the_reference_steps():
    """Inputs, late inputs and tags through HistoryEkf, replayed by hand with the
    reference steps in stamp order: the same states to the bit."""
    rng = np.random.default_rng(7)
    model = UnicycleModel(0.05, 0.1)
    s0 = init_state(np.array([0.5, -0.2, 0.3]), np.array([0.2, 0.2, 0.5]))
    f = HistoryEkf(model, s0, 0, (0.0, 0.0))
    offs = np.array([[0.234, 0.0], [-0.234, 0.0]])
    events: list[tuple[int, int, str, object]] = []  # (stamp, arrival order, kind, data)
    for i in range(60):
        t = (i + 1) * 25_000_000
        if i % 3 == 2:
            late = t - int(rng.integers(0, 80_000_000))  # tags come late, after inputs
            z = np.array([[0.5 + 0.01 * i, -0.2], [0.1, -0.2]]) + rng.normal(0, 0.05, (2, 2))
            f.add_tags(late, z, offs, 0.05)
            events.append((late, i, "tags", z))
        else:
            u = (float(rng.normal(0.3, 0.1)), float(rng.normal(0, 0.2)))
            f.add_input(t, u)
            events.append((t, i, "input", u))
    events.sort(key=lambda e: (e[0], e[1]))
    st_, t_prev, u = s0, 0, (0.0, 0.0)
    states = {}
    for t, i, kind, data in events:
        st_ = ref_predict_unicycle(st_, u[0], u[1], (t - t_prev) * 1e-9, 0.05, 0.1)
        if kind == "input":
            u = data  # type: ignore[assignment]
        else:
            st_, _, _ = ref_update_tags_nis(st_, data, offs, 0.05)  # type: ignore[arg-type]
        t_prev = t
        states[(t, i)] = st_
    kept = [cp for cp in f.checkpoints if cp.kind != "start"]  # in stamp order
    assert len(kept) > 20
    for (t, _), cp in zip(sorted(states)[-len(kept):], kept):
        assert cp.stamp_ns == t and same(cp.state, states[(t, _)])
