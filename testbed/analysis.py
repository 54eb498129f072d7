"""The paper's metrics from a log: e_CT, d and the cluster-centre offset.

Computed from ground truth (``plant/truth``), not from the controller's
estimates, so a bad estimator cannot flatter itself. Definitions follow
Sec. VI: statistics are taken after the box first reaches the line (|e_CT|
below ``reach_band_m`` or a sign change). ``converged`` means it reached the
line and the mean |e_CT| over the last ``settle_window_s`` stayed within the
scenario's ``trial.converge_band_m``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import IO, Any

import numpy as np

from control.architecture import robots_in_object_frame
from control.cluster import SingularConfigurationError, TwoRobotCluster
from testbed.mcaplog import read_messages
from testbed.messages import TruthState
from testbed.scenario import Scenario, build_path

# The paper's trial 1 (Sec. VI)
PAPER_TRIAL1 = {"mean_ect_m": -0.17, "rms_ect_m": 0.21, "d_offset_m": 0.13, "d_rms_m": 0.17,
                "yc_offset_m": 0.47}


@dataclass(frozen=True, slots=True)
class Series:
    t_s: np.ndarray
    e_ct_m: np.ndarray
    d_m: np.ndarray
    y_c_m: np.ndarray
    progress_m: np.ndarray
    box: np.ndarray  # (n, 3) world poses


@dataclass(frozen=True, slots=True)
class TrialMetrics:
    reached: bool
    converged: bool
    t_reach_s: float
    mean_ect_m: float
    rms_ect_m: float
    d_offset_m: float
    d_rms_m: float
    yc_offset_m: float
    final_ect_m: float
    progress_m: float
    duration_s: float

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def series_from_truth(truths: list[TruthState], sc: Scenario) -> Series:
    path = build_path(sc.path)
    cluster = TwoRobotCluster()
    names = [f"robot_{i}" for i in sc.robot_ids]
    rows = []
    t0 = truths[0].stamp_ns if truths else 0
    for ts in truths:
        by = {b.name: b for b in ts.bodies}
        box = by["box"]
        pose = (box.x_m, box.y_m, box.heading_rad)
        proj = path.project(box.x_m, box.y_m)
        try:
            c = cluster.forward(robots_in_object_frame(
                [(by[n].x_m, by[n].y_m, by[n].heading_rad) for n in names], pose))
        except SingularConfigurationError:
            continue
        rows.append(((ts.stamp_ns - t0) * 1e-9, proj.e_ct_m, c[3], c[1], proj.s_m, *pose))
    a = np.array(rows) if rows else np.zeros((0, 8))
    return Series(a[:, 0], a[:, 1], a[:, 2], a[:, 3], a[:, 4], a[:, 5:8])


def metrics(s: Series, sc: Scenario, reach_band_m: float = 0.05,
            settle_window_s: float = 10.0) -> TrialMetrics:
    nan = math.nan
    if len(s.t_s) == 0:
        return TrialMetrics(False, False, nan, nan, nan, nan, nan, nan, nan, nan, 0.0)
    e = s.e_ct_m
    sign0 = np.sign(e[0])
    hit = np.nonzero((np.abs(e) < reach_band_m) | (np.sign(e) != sign0))[0]
    d_set = sc.controller.c_d[3]
    duration = float(s.t_s[-1])
    if len(hit) == 0:
        return TrialMetrics(False, False, nan, nan, nan, nan, nan, nan, float(e[-1]),
                            float(s.progress_m[-1]), duration)
    k = int(hit[0])
    after = slice(k, None)
    window = s.t_s >= s.t_s[-1] - settle_window_s
    converged = bool(np.mean(np.abs(e[window])) <= sc.trial.converge_band_m)
    d_err = s.d_m[after] - d_set
    return TrialMetrics(
        True, converged, float(s.t_s[k]), float(np.mean(e[after])),
        float(np.sqrt(np.mean(e[after] ** 2))), float(np.mean(d_err)),
        float(np.sqrt(np.mean(d_err**2))), float(np.mean(s.y_c_m[after])), float(e[-1]),
        float(s.progress_m[-1]), duration)


def truths_from_log(stream: IO[bytes], run_prefix: str | None = None) -> list[TruthState]:
    out = []
    for rec, msg in read_messages(stream):
        if isinstance(msg, TruthState) and rec.topic.endswith("/plant/truth"):
            if run_prefix is None or rec.topic.startswith(run_prefix):
                out.append(msg)
    return out


def metrics_table(rows: list[tuple[str, TrialMetrics]]) -> list[list[str]]:
    """Rows for printing: the paper's trial 1 first, then each trial."""
    def f(v: float) -> str:
        return "—" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:+.2f}"

    p = PAPER_TRIAL1
    table = [["paper trial 1", f(p["mean_ect_m"]), f(p["rms_ect_m"]), f(p["d_offset_m"]),
              f(p["d_rms_m"]), f(p["yc_offset_m"]), "yes", "—"]]
    for name, m in rows:
        table.append([name, f(m.mean_ect_m), f(m.rms_ect_m), f(m.d_offset_m), f(m.d_rms_m),
                      f(m.yc_offset_m), "yes" if m.converged else "NO", f"{m.t_reach_s:.1f}"
                      if m.reached else "—"])
    return table


TABLE_HEADER = ["trial", "mean e_CT [m]", "RMS e_CT [m]", "d offset [m]", "RMS d err [m]",
                "y_c offset [m]", "converged", "t reach [s]"]
