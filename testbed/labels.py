"""Words and units for the names on a figure's axes: scenario keys and metrics.

The table beside the key table (:mod:`testbed.keys`): :mod:`testbed.keys` names what
travels on the network, this one names what a sweep varies (dotted scenario keys, as in
``--set``) and what it measures (the metrics of :mod:`testbed.analysis` and the columns of
a sweep's ``summary.csv``). A figure's axis reads ``label(key)``, e.g.
``radio one-way delay [s]``. A ``<name>`` segment in a table key stands for any one
segment of a dotted key (a link profile's name, a node role) and its text replaces
``{name}`` in the words. A key the table does not know still gets a readable label
(:func:`fallback`), so a new key never breaks a figure.
"""

from __future__ import annotations

from typing import NamedTuple


class Label(NamedTuple):
    words: str
    unit: str  # "" for counts, fractions, flags and categories

    def __str__(self) -> str:
        return f"{self.words} [{self.unit}]" if self.unit else self.words


# the cluster vector c = (x_c, y_c, theta_c, d, phi_1, phi_2) of Sec. III, which indexes
# the hybrid law's gain lists (controller.hybrid.kp_force.2 is theta_c's force gain)
CLUSTER = ("x_c", "y_c", "theta_c", "d", "phi_1", "phi_2")
_LINEAR = (True, True, False, True, False, False)  # a length (else an angle)

SCENARIO: dict[str, Label] = {
    "run.duration_s": Label("trial duration limit", "s"),
    # a link profile, e.g. links.profiles.radio.delay_s (testbed/impair.py LinkProfile)
    "links.profiles.<profile>.delay_s": Label("{profile} one-way delay", "s"),
    "links.profiles.<profile>.jitter_s": Label("{profile} delay jitter", "s"),
    "links.profiles.<profile>.delay_correlation": Label("{profile} jitter correlation", ""),
    "links.profiles.<profile>.loss": Label("{profile} loss probability", ""),
    "links.profiles.<profile>.loss_correlation": Label("{profile} loss correlation", ""),
    "links.profiles.<profile>.ge_p": Label("{profile} burst-loss P(good to bad)", ""),
    "links.profiles.<profile>.ge_r": Label("{profile} burst-loss P(bad to good)", ""),
    "links.profiles.<profile>.ge_loss_bad": Label("{profile} loss probability, bad state", ""),
    "links.profiles.<profile>.ge_loss_good": Label("{profile} loss probability, good state", ""),
    "links.profiles.<profile>.duplicate": Label("{profile} duplication probability", ""),
    "links.profiles.<profile>.corrupt": Label("{profile} corruption probability", ""),
    "links.profiles.<profile>.reorder": Label("{profile} reordering probability", ""),
    "links.profiles.<profile>.rate_bps": Label("{profile} bandwidth cap", "bit/s"),
    "links.profiles.<profile>.queue_limit": Label("{profile} queue limit", "messages"),
    "tracker.sigma_m": Label("UWB position noise sigma", "m"),
    "marine.env.current_mps.mean": Label("mean current speed", "m/s"),
    "tracker.rate_hz": Label("UWB tracker rate", "Hz"),
    "tracker.dropout": Label("UWB dropout probability", ""),
    "tracker.outlier_prob": Label("UWB outlier probability", ""),
    "tracker.outlier_m": Label("UWB outlier size", "m"),
    "controller.rate_hz": Label("controller rate", "Hz"),
    "controller.stale_after_s": Label("controller hold after silence", "s"),
    "controller.path.k_ct": Label("path gain k_CT", "rad/m"),
    "controller.path.k_h": Label("heading gain k_h", "N m/rad"),
    "controller.path.f_obj_n": Label("push force F_obj", "N"),
    "controller.path.lookahead_m": Label("path look-ahead", "m"),
    "controller.path.end_tolerance_m": Label("end-of-path tolerance", "m"),
    "controller.hybrid.object_motion_ff": Label("box-motion feed-forward (ride-along)", ""),
    "controller.hybrid.theta_rate_max_radps": Label("theta_c rate limit", "rad/s"),
    "controller.hybrid.theta_c_max_rad": Label("theta_c bound", "rad"),
    "controller.estimator.kind": Label("pose estimator", ""),
    "controller.robot.v_max_mps": Label("robot speed limit", "m/s"),
    "controller.robot.omega_max_radps": Label("robot turn-rate limit", "rad/s"),
    "controller.robot.k_heading": Label("robot heading gain", "1/s"),
    "controller.robot.k_omega_ff": Label("robot turn-rate feed-forward", ""),
    "robot_agent.watchdog_s": Label("robot command watchdog", "s"),
    "robot_agent.sensor.noise_n": Label("force sensor noise", "N"),
    "robot_agent.sensor.bias_n": Label("force sensor bias", "N"),
    "robot_agent.sensor.bias_spread_n": Label("force sensor bias spread", "N"),
    "robot_agent.sensor.lpf_hz": Label("force sensor low-pass cut-off", "Hz"),
    "robot_agent.sensor.rate_hz": Label("force sensor rate", "Hz"),
    "controller.module": Label("controller implementation", ""),
    "<role>.module": Label("{role} implementation", ""),
}
for _i, (_c, _lin) in enumerate(zip(CLUSTER, _LINEAR)):
    # force law (eq. 17): cdot = kp (tau_d - tau_m) + kff tau_d, per cluster coordinate
    _per_force = "(m/s)/N" if _lin else "(rad/s)/(N m)"
    SCENARIO[f"controller.hybrid.kp_force.{_i}"] = Label(f"force gain on {_c}", _per_force)
    SCENARIO[f"controller.hybrid.kff.{_i}"] = Label(f"force feed-forward gain on {_c}", _per_force)
    SCENARIO[f"controller.hybrid.kp_pos.{_i}"] = Label(f"position gain on {_c}", "1/s")
    SCENARIO[f"controller.hybrid.ki_pos.{_i}"] = Label(f"integral position gain on {_c}", "1/s^2")
    SCENARIO[f"controller.c_d.{_i}"] = Label(f"set point of {_c}", "m" if _lin else "rad")

METRICS: dict[str, Label] = {
    # per trial (testbed/analysis.py TrialMetrics, the columns of results.csv)
    "reached": Label("reached the path", ""),
    "converged": Label("converged (settled and travelled)", ""),
    "settled": Label("settled on the path", ""),
    "travelled": Label("travelled the path", ""),
    "t_reach_s": Label("time to reach the path", "s"),
    "mean_ect_m": Label("mean cross-track error e_CT", "m"),
    "rms_ect_m": Label("RMS cross-track error e_CT", "m"),
    "final_ect_m": Label("final cross-track error e_CT", "m"),
    "d_offset_m": Label("mean error of cluster size d", "m"),
    "d_rms_m": Label("RMS error of cluster size d", "m"),
    "yc_offset_m": Label("mean cluster-centre offset y_c", "m"),
    "progress_m": Label("progress along the path", "m"),
    "progress_frac": Label("fraction of the path covered", ""),
    "duration_s": Label("trial duration", "s"),
    "start_s_m": Label("start along the path", "m"),
    "final_s_m": Label("end along the path", "m"),
    "path_length_m": Label("path length", "m"),
    # per point (summary.csv); <metric>_mean and <metric>_ci95 follow from the metric's entry
    "runs": Label("trials per point", ""),
    "converged_frac": Label("fraction of trials converged", ""),
    "target_met": Label("CI target met", ""),
    # time series of the paper-style figures (testbed/plots.py)
    "t_s": Label("time t", "s"),
    "x_m": Label("x", "m"),
    "y_m": Label("y", "m"),
    "e_ct_m": Label("cross-track error e_CT", "m"),
    "d_m": Label("cluster size d", "m"),
    "y_c_m": Label("cluster-centre offset y_c", "m"),
    "v_cmd_mps": Label("forward velocity command v", "m/s"),
    "f_x_n": Label("cluster force f_x", "N"),
    "t_c_nm": Label("cluster torque T_c", "N m"),
    "latency_ms": Label("delivered latency", "ms"),
    "messages": Label("messages", ""),
    "lost_pct": Label("messages lost", "%"),
}

# per-point statistics of a metric in summary.csv: rms_ect_m_mean, rms_ect_m_ci95
STATS = {"_mean": "{}, mean", "_ci95": "{}, 95 % CI half-width"}

# unit suffixes of the house's names (DESIGN.md: units in names), longest first
SUFFIXES = [("_radps", "rad/s"), ("_mps2", "m/s^2"), ("_mps", "m/s"), ("_bps", "bit/s"),
            ("_hz", "Hz"), ("_rad", "rad"), ("_ns", "ns"), ("_kg", "kg"), ("_s", "s"),
            ("_m", "m"), ("_n", "N")]


def _match(key: str, table: dict[str, Label]) -> Label | None:
    if key in table:
        return table[key]
    parts = key.split(".")
    for pattern, lab in table.items():
        pat = pattern.split(".")
        if len(pat) != len(parts) or "<" not in pattern:
            continue
        names: dict[str, str] = {}
        for p, k in zip(pat, parts):
            if p.startswith("<") and p.endswith(">"):
                names[p[1:-1]] = k
            elif p != k:
                break
        else:
            return Label(lab.words.format(**names), lab.unit)
    return None


def lookup(key: str) -> Label | None:
    """The table's entry for ``key`` (exact, by pattern, or a metric's statistic), else None.

    >>> str(lookup("links.profiles.radio.delay_s")), str(lookup("rms_ect_m_ci95"))
    ('radio one-way delay [s]', 'RMS cross-track error e_CT, 95 % CI half-width [m]')
    >>> lookup("controller.path.k_nonsense") is None
    True
    """
    found = _match(key, SCENARIO) or _match(key, METRICS)
    if found is not None:
        return found
    for suffix, form in STATS.items():
        base = METRICS.get(key.removesuffix(suffix)) if key.endswith(suffix) else None
        if base is not None:
            return Label(form.format(base.words), base.unit)
    return None


def fallback(key: str) -> Label:
    """A readable label for a key the table lacks: its last part (with the list index of
    ``...kp_pos.3``), underscores as spaces, the unit from the name's suffix.

    >>> str(fallback("plant.drive_rate_hz")), str(fallback("controller.hybrid.kp_pos.3"))
    ('drive rate [Hz]', 'kp pos 3')
    >>> str(fallback("box.mu_kinetic")), str(fallback(""))
    ('mu kinetic', '')
    """
    parts = key.split(".")
    name = parts[-1]
    if name.isdigit() and len(parts) > 1:
        name = f"{parts[-2]}_{name}"
    unit = ""
    for suffix, u in SUFFIXES:
        if name.endswith(suffix) and len(name) > len(suffix):
            name, unit = name[: -len(suffix)], u
            break
    return Label(name.replace("_", " ").strip(), unit)


def get(key: str) -> Label:
    """The table's label for ``key``, or :func:`fallback`'s."""
    return lookup(key) or fallback(key)


def label(key: str) -> str:
    """``words [unit]`` for an axis.

    >>> label("links.profiles.radio.delay_s"), label("converged_frac")
    ('radio one-way delay [s]', 'fraction of trials converged')
    >>> label("controller.hybrid.kp_force.2")
    'force gain on theta_c [(rad/s)/(N m)]'
    """
    return str(get(key))


def is_fraction(key: str) -> bool:
    """A quantity that lives on [0, 1] (its axis and colour scale are drawn on exactly that)."""
    return key.endswith("_frac") or key.removesuffix("_mean").endswith("_frac")
