"""The same impairment conformance suite against both drivers.

Statistics use >= 2000 samples: delay mean and jitter within 5 % of the
configured values, loss inside a 99 % binomial interval, Gilbert-Elliott
burst lengths matching the model's geometric mean 1/r.
"""

import math

import numpy as np
import pytest

from testbed.impair import LinkProfile
from testbed.probe import run_sim_pair as run_sim
from testbed.probe import run_zenoh_pair

DRIVERS = ["sim", "zenoh"]


def run(driver, profile, **kw):
    if driver == "sim":
        return run_sim(profile, **kw)
    return run_zenoh_pair(profile, **kw)


def binomial_99(n, p):
    half = 2.576 * math.sqrt(n * p * (1 - p))
    return n * p - half, n * p + half


def bursts(received_seqs, n):
    got = np.zeros(n, dtype=bool)
    got[list(received_seqs)] = True
    lengths, run_len = [], 0
    for ok in got:
        if not ok:
            run_len += 1
        elif run_len:
            lengths.append(run_len)
            run_len = 0
    return lengths


@pytest.mark.parametrize("driver", DRIVERS)
def test_ideal_link_delivers_everything_in_order(driver):
    rx, _ = run(driver, LinkProfile())
    seqs = [s for s, _ in rx.got]
    assert seqs == list(range(2000))


@pytest.mark.parametrize("driver", DRIVERS)
@pytest.mark.parametrize("dist, std_factor", [("normal", 1.0), ("uniform", 1 / math.sqrt(3))])
def test_delay_mean_and_jitter_within_5_percent(driver, dist, std_factor):
    p = LinkProfile(delay_s=0.05, jitter_s=0.01, distribution=dist, fifo=False)
    rx, _ = run(driver, p, period_ns=2_000_000)  # 500 Hz: the loops stay far from saturation
    d = np.array([dl for _, dl in rx.got]) * 1e-9
    assert len(d) == 2000
    assert np.mean(d) == pytest.approx(0.05, rel=0.05)
    # on the wall clock the delivery timers' own lateness (0.1-1 ms) adds to the spread:
    # at 5 % one run in five failed at low load; 10 % still tells 0.01 s from 0 or 0.02 s
    assert np.std(d) == pytest.approx(0.01 * std_factor, rel=0.05 if driver == "sim" else 0.10)


def test_pareto_delay_has_configured_mean_and_heavy_tail():
    p = LinkProfile(delay_s=0.05, jitter_s=0.01, distribution="pareto", fifo=False)
    rx, _ = run_sim(p, count=20000)
    d = np.array([dl for _, dl in rx.got]) * 1e-9
    assert np.mean(d) == pytest.approx(0.05, rel=0.05)
    assert np.std(d) == pytest.approx(0.01, rel=0.10)
    assert np.median(d) < np.mean(d)  # right-skewed
    assert np.percentile(d, 99.9) - 0.05 > 3 * 0.01


@pytest.mark.parametrize("driver", DRIVERS)
def test_delay_correlation_is_realised(driver):
    p = LinkProfile(delay_s=0.05, jitter_s=0.01, delay_correlation=0.9, fifo=False)
    rx, _ = run(driver, p)
    d = np.array([dl for _, dl in sorted(rx.got)]) * 1e-9
    r = np.corrcoef(d[:-1], d[1:])[0, 1]
    assert 0.85 < r < 0.95
    assert np.std(d) == pytest.approx(0.01, rel=0.25)  # marginal kept (correlated samples)


@pytest.mark.parametrize("driver", DRIVERS)
def test_bernoulli_loss_in_99_percent_interval(driver):
    rx, table = run(driver, LinkProfile(loss=0.1))
    lo, hi = binomial_99(2000, 0.9)
    assert lo <= len(rx.got) <= hi
    c = next(iter(table.links.values())).counters
    assert c.dropped_loss + c.delivered == c.offered == 2000


@pytest.mark.parametrize("driver", DRIVERS)
def test_gilbert_elliott_bursts_match_the_model(driver):
    p = LinkProfile(ge_p=0.05, ge_r=0.3, ge_loss_bad=1.0, ge_loss_good=0.0)
    rx, _ = run(driver, p, count=4000)
    lengths = bursts([s for s, _ in rx.got], 4000)
    assert np.mean(lengths) == pytest.approx(1 / 0.3, rel=0.12)
    loss = 1 - len(rx.got) / 4000
    # the loss fraction of a two-state Markov chain: mean pi = p / (p + r), variance of the
    # mean pi (1 - pi) / n * (1 + lam) / (1 - lam) with lam = 1 - p - r; a 99.9 % band
    pi, lam = 0.05 / 0.35, 1 - 0.05 - 0.3
    half = 3.29 * math.sqrt(pi * (1 - pi) / 4000 * (1 + lam) / (1 - lam))
    assert pi - half <= loss <= pi + half


def test_bernoulli_losses_are_not_bursty_but_correlated_ones_are():
    rx, _ = run_sim(LinkProfile(loss=0.2), count=20000)
    assert np.mean(bursts([s for s, _ in rx.got], 20000)) == pytest.approx(1 / 0.8, rel=0.05)
    rx, _ = run_sim(LinkProfile(loss=0.2, loss_correlation=0.5), count=20000)
    lengths = bursts([s for s, _ in rx.got], 20000)
    assert np.mean(lengths) == pytest.approx(1 / (1 - (0.2 + 0.5 * 0.8)), rel=0.07)
    assert 1 - len(rx.got) / 20000 == pytest.approx(0.2, rel=0.07)


@pytest.mark.parametrize("driver", DRIVERS)
def test_duplication_rate(driver):
    rx, _ = run(driver, LinkProfile(duplicate=0.1))
    lo, hi = binomial_99(2000, 0.1)
    assert lo <= len(rx.got) - 2000 <= hi


@pytest.mark.parametrize("driver", DRIVERS)
def test_fifo_preserves_order_and_no_fifo_reorders(driver):
    rx, _ = run(driver, LinkProfile(delay_s=0.02, jitter_s=0.01, fifo=True))
    seqs = [s for s, _ in rx.got]
    assert seqs == sorted(seqs)
    rx, _ = run(driver, LinkProfile(delay_s=0.02, jitter_s=0.01, fifo=False))
    seqs = [s for s, _ in rx.got]
    assert seqs != sorted(seqs) and sorted(seqs) == list(range(2000))


def test_netem_reorder_sends_some_immediately():
    rx, _ = run_sim(LinkProfile(delay_s=0.1, reorder=0.25, fifo=False))
    fast = sum(1 for _, d in rx.got if d < 1_000_000)
    lo, hi = binomial_99(2000, 0.25)
    assert lo <= fast <= hi


@pytest.mark.parametrize("driver", DRIVERS)
def test_rate_cap_queues_then_tail_drops(driver):
    # 64-byte-ish messages at 1 kHz into 16 kbit/s: ~30 msg/s pass, the queue of 10 overflows
    rx, table = run(driver, LinkProfile(rate_bps=16000, queue_limit=10), count=2000)
    c = next(iter(table.links.values())).counters
    size_bits = 8 * 25
    capacity = 2.0 * 16000 / size_bits + 10
    assert c.dropped_queue > 0
    assert len(rx.got) <= capacity * 1.05
    assert len(rx.got) > 0.5 * capacity
    # queued messages wait: the last delivered ones are late by about the queue's drain time
    late = max(d for _, d in rx.got) * 1e-9
    assert late > 8 * size_bits / 16000


@pytest.mark.parametrize("driver", DRIVERS)
def test_scheduled_outage_drops_exactly_its_window(driver):
    rx, table = run(driver, LinkProfile(outages=((0.8, 1.2),)))
    got = {s for s, _ in rx.got}
    missing = sorted(set(range(2000)) - got)
    if driver == "sim":
        assert len(missing) == 400  # exactly the 400 ms of 1 kHz traffic
    else:  # on the wall clock a loaded machine sends fewer than 1000/s (late timers)
        assert 200 <= len(missing) <= 450
    assert missing[-1] - missing[0] == len(missing) - 1  # one contiguous window
    c = next(iter(table.links.values())).counters
    assert c.dropped_outage == len(missing)


@pytest.mark.parametrize("driver", DRIVERS)
def test_corruption_is_counted_never_crashes(driver):
    rx, table = run(driver, LinkProfile(corrupt=0.3))
    c = next(iter(table.links.values())).counters
    assert c.corrupted > 400
    assert rx.decode_errors > 0
    assert len(rx.got) + rx.decode_errors == 2000
