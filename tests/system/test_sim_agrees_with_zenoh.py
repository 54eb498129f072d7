"""The simulation driver and the Zenoh runtime give statistically agreeing metrics.

Test used: a two-sided exact permutation test on the difference of means
(all splits of the pooled trials), per metric, at alpha = 0.01; plus every
trial converging in both runtimes.
"""

from concurrent.futures import ThreadPoolExecutor
from itertools import combinations

import numpy as np

from testbed.launch import run_sim_trial, run_zenoh_trial
from testbed.scenario import for_trial, load_scenario

SCENARIO = "deploy/scenarios/paper.toml"
SHORT = ["path.segments=[{kind = \"line\", length_m = 7.0}]", "run.duration_s=70.0"]


def permutation_p(a, b):
    pooled = np.concatenate([a, b])
    observed = abs(np.mean(a) - np.mean(b))
    hits = total = 0
    for idx in combinations(range(len(pooled)), len(a)):
        mask = np.zeros(len(pooled), bool)
        mask[list(idx)] = True
        total += 1
        hits += abs(pooled[mask].mean() - pooled[~mask].mean()) >= observed - 1e-12
    return hits / total


def test_permutation_p_detects_a_real_difference():
    assert permutation_p(np.array([1.0, 1.1, 0.9]), np.array([5.0, 5.1, 4.9, 5.2])) < 0.05
    assert permutation_p(np.array([1.0, 2.0, 3.0]), np.array([1.5, 2.5, 2.0, 3.0])) > 0.5


def test_metrics_agree_between_runtimes(tmp_path):
    with ThreadPoolExecutor(3) as pool:
        zen = list(pool.map(lambda k: run_zenoh_trial(SCENARIO, SHORT, k, None,
                                                      tmp_path / f"z{k}.mcap"), range(3)))
    base = load_scenario(SCENARIO, SHORT)
    sim = []
    for seed in (1, 11):
        for k in range(3):
            sc, pose = for_trial(base, k, seed)
            sim.append(run_sim_trial(sc, pose, None, SHORT, record_decisions=False))
    assert all(r.metrics.converged for r in zen), [r.metrics for r in zen]
    assert all(r.metrics.converged for r in sim), [r.metrics for r in sim]
    for name in ("rms_ect_m", "d_rms_m", "yc_offset_m"):
        a = np.array([getattr(r.metrics, name) for r in zen])
        b = np.array([getattr(r.metrics, name) for r in sim])
        p = permutation_p(a, b)
        print(f"{name}: zenoh {a.round(3)} sim {b.round(3)} permutation p = {p:.2f}")
        assert p > 0.01, name
