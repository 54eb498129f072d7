"""Figures in the style of the paper (Figs. 5-7) plus forces and the network.

Each function returns a matplotlib Figure built from arrays the caller can
check (tests read the plotted lines back); :func:`write_all` saves PNGs.
"""

from __future__ import annotations

import io
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only: no display needed
import matplotlib.pyplot as plt
import numpy as np

from testbed.analysis import Series, series_from_truth
from testbed.mcaplog import read_messages
from testbed.messages import ControllerStatus, LinkDecision, LinkStats, TruthState, VelocityCommand
from testbed.scenario import Scenario, build_path


@dataclass
class LogData:
    """What the figures need from one log."""

    name: str
    series: Series
    cmd_t: dict[int, list[float]] = field(default_factory=lambda: defaultdict(list))
    cmd_v: dict[int, list[float]] = field(default_factory=lambda: defaultdict(list))
    status: list[ControllerStatus] = field(default_factory=list)
    delays: dict[str, list[float]] = field(default_factory=lambda: defaultdict(list))
    fate: dict[str, dict[str, int]] = field(default_factory=lambda: defaultdict(lambda: defaultdict(int)))


def load_log(name: str, data: bytes, sc: Scenario) -> LogData:
    truths: list[TruthState] = []
    out = LogData(name, series_from_truth([], sc))
    t0: int | None = None
    stats: dict[str, LinkStats] = {}
    for rec, msg in read_messages(io.BytesIO(data)):
        if t0 is None:
            t0 = rec.log_time_ns
        if isinstance(msg, TruthState):
            truths.append(msg)
        elif isinstance(msg, VelocityCommand):
            out.cmd_t[msg.robot_id].append((rec.log_time_ns - t0) * 1e-9)
            out.cmd_v[msg.robot_id].append(msg.v_mps)
        elif isinstance(msg, ControllerStatus):
            out.status.append(msg)
        elif isinstance(msg, LinkDecision):
            out.fate[msg.link][msg.action] += 1
            if msg.action in ("delivered", "duplicated", "corrupted"):
                out.delays[msg.link].append(msg.delay_s)
        elif isinstance(msg, LinkStats):
            stats[msg.link] = msg  # cumulative: the last one counts
    for link, s in stats.items():  # Zenoh logs: counters instead of per-message decisions
        if link not in out.fate:
            out.fate[link].update(delivered=s.delivered, dropped_loss=s.dropped_loss,
                                  dropped_outage=s.dropped_outage, dropped_queue=s.dropped_queue)
    out.series = series_from_truth(truths, sc)
    return out


def fig_paths(logs: list[LogData], sc: Scenario) -> Any:
    """Fig. 5: box paths against the desired path, trials overlaid."""
    fig, ax = plt.subplots(figsize=(8, 4))
    path = build_path(sc.path)
    s = np.linspace(0.0, path.length_m, 200)
    pts = np.array([path.point_at(v) for v in s])
    ax.plot(pts[:, 0], pts[:, 1], "k--", label="desired path")
    for lg in logs:
        ax.plot(lg.series.box[:, 0], lg.series.box[:, 1], label=lg.name)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=8)
    ax.set_title("Box paths (Fig. 5)")
    return fig


def fig_time(logs: list[LogData], sc: Scenario) -> Any:
    """Fig. 6: e_CT, d and the cluster-centre offset y_c over time."""
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for lg in logs:
        axes[0].plot(lg.series.t_s, lg.series.e_ct_m, label=lg.name)
        axes[1].plot(lg.series.t_s, lg.series.d_m, label=lg.name)
        axes[2].plot(lg.series.t_s, lg.series.y_c_m, label=lg.name)
    axes[1].axhline(sc.controller.c_d[3], color="k", ls="--", lw=0.8)
    for ax, lab in zip(axes, ["e_CT [m]", "d [m]", "y_c [m]"]):
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[2].set_xlabel("t [s]")
    axes[0].set_title("Cross-track error, cluster size, cluster offset (Fig. 6)")
    return fig


def fig_commands(lg: LogData) -> Any:
    """Fig. 7: the robots' forward velocity commands."""
    fig, ax = plt.subplots(figsize=(8, 3.5))
    for rid in sorted(lg.cmd_t):
        ax.plot(lg.cmd_t[rid], lg.cmd_v[rid], label=f"robot {rid}")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("v command [m/s]")
    ax.legend()
    ax.set_title(f"Forward velocity commands, {lg.name} (Fig. 7)")
    return fig


def fig_forces(lg: LogData) -> Any:
    """Desired and measured cluster force f_x and torque T_c."""
    st = [s for s in lg.status if not s.holding]
    t = np.array([s.stamp_ns for s in st], dtype=float)
    t = (t - t[0]) * 1e-9 if len(t) else t
    fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    axes[0].plot(t, [s.tau_d[0] for s in st], label="f_x desired")
    axes[0].plot(t, [s.tau_m[0] for s in st], label="f_x measured")
    axes[1].plot(t, [s.tau_d[2] for s in st], label="T_c desired")
    axes[1].plot(t, [s.tau_m[2] for s in st], label="T_c measured")
    axes[0].set_ylabel("[N]")
    axes[1].set_ylabel("[N m]")
    axes[1].set_xlabel("t [s]")
    for ax in axes:
        ax.legend(fontsize=8)
    axes[0].set_title(f"Cluster forces, {lg.name}")
    return fig


def fig_network(lg: LogData) -> Any:
    """Delivered latency histogram and loss per link."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for link, d in sorted(lg.delays.items()):
        if any(x > 0 for x in d):
            axes[0].hist(np.array(d) * 1e3, bins=40, histtype="step", label=link)
    axes[0].set_xlabel("delivered latency [ms]")
    axes[0].set_ylabel("messages")
    axes[0].legend(fontsize=6)
    links = sorted(lg.fate)
    loss = [100.0 * sum(v for k, v in lg.fate[lk].items() if k.startswith("dropped"))
            / max(1, sum(lg.fate[lk].values())) for lk in links]
    axes[1].barh(links, loss)
    axes[1].set_xlabel("lost [%]")
    axes[1].tick_params(axis="y", labelsize=6)
    fig.tight_layout()
    return fig


def write_all(logs: list[LogData], sc: Scenario, out_dir: Path) -> list[Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    figs = {"fig5_paths": fig_paths(logs, sc), "fig6_time": fig_time(logs, sc)}
    for lg in logs:
        figs[f"fig7_commands_{lg.name}"] = fig_commands(lg)
        figs[f"forces_{lg.name}"] = fig_forces(lg)
        figs[f"network_{lg.name}"] = fig_network(lg)
    paths = []
    for name, fig in figs.items():
        p = out_dir / f"{name}.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    return paths
