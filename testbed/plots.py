"""Figures in the style of the paper (Figs. 5-7) plus forces and the network.

Each function returns a matplotlib Figure built from arrays the caller can
check (tests read the plotted lines back); :func:`write_all` saves PNGs.
Every figure names the log(s) it shows and their trials (trial k as
``testbed run`` counts them, from 1; run id ``<run>-t<k-1>``; seed), and is
laid out with constrained layout, so no label falls off its edge. Axes are named in
words and units from the label table (:mod:`testbed.labels`).
"""

from __future__ import annotations

import io
import re
import textwrap
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only: no display needed
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.lines import Line2D

from testbed.analysis import Series, d_setpoint, series_from_truth
from testbed.labels import label
from testbed.mcaplog import read_messages, read_metadata
from testbed.messages import (
    ControllerStatus,
    LinkDecision,
    LinkStats,
    RunEvent,
    TruthState,
    VelocityCommand,
)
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
    phases: list[tuple[str, float]] = field(default_factory=list)  # task phase, start [s]
    run_id: str = ""  # e.g. paper-t1: the keys' tb/<run>/ prefix
    trial: int | None = None  # from 1, as `testbed run` counts (run id suffix -t<k> is k + 1)
    seed: str = ""

    def _parts(self, seed: bool) -> list[str]:
        out = [] if self.trial is None else [f"trial {self.trial}"]
        out += [f"run {self.run_id}"] if self.run_id else []
        return out + ([f"seed {self.seed}"] if seed and self.seed else [])

    @property
    def short(self) -> str:
        """For legends: the log's name, and its trial unless the name says it (trial<k>)."""
        if self.trial is None or self.name == f"trial{self.trial}":
            return self.name
        return f"{self.name} (trial {self.trial})"

    @property
    def title(self) -> str:
        """For titles: the log, its trial, run id and seed."""
        return " · ".join([f"log {self.name}", *self._parts(seed=True)])


def _names(logs: list[LogData]) -> str:
    """Every log of a figure with its trial and run, wrapped to the figure's width."""
    if len(logs) == 1:
        return logs[0].title
    text = "logs " + ", ".join(f"{lg.name} ({', '.join(lg._parts(seed=False))})"
                               if lg._parts(seed=False) else lg.name for lg in logs)
    return textwrap.fill(text, 110)


def load_log(name: str, data: bytes, sc: Scenario) -> LogData:
    truths: list[TruthState] = []
    out = LogData(name, series_from_truth([], sc))
    md = read_metadata(io.BytesIO(data))
    out.run_id, out.seed = md.get("run_id", ""), md.get("seed", "")
    t0: int | None = None
    stats: dict[str, LinkStats] = {}
    for rec, msg in read_messages(io.BytesIO(data)):
        if t0 is None:
            t0 = rec.log_time_ns
        if not out.run_id and rec.topic.startswith("tb/"):  # Zenoh logs: the keys say it
            out.run_id = rec.topic.split("/")[1]
        if isinstance(msg, TruthState):
            truths.append(msg)
        elif isinstance(msg, VelocityCommand):
            out.cmd_t[msg.robot_id].append((rec.log_time_ns - t0) * 1e-9)
            out.cmd_v[msg.robot_id].append(msg.v_mps)
        elif isinstance(msg, ControllerStatus):
            out.status.append(msg)
        elif (isinstance(msg, RunEvent) and msg.kind == "task" and "->" in msg.detail
              and rec.publisher == "controller"):
            phase = msg.detail.split("->", 1)[1].split(":")[0].strip()
            out.phases.append((phase, msg.stamp_ns))  # made relative to the truth's t0 below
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
    t_truth = truths[0].stamp_ns if truths else 0  # the series' time origin
    out.phases = [(p, (ns - t_truth) * 1e-9) for p, ns in out.phases]
    m = re.fullmatch(r".*-t(\d+)", out.run_id)
    out.trial = int(m.group(1)) + 1 if m else None
    return out


def fig_paths(logs: list[LogData], sc: Scenario) -> Any:
    """Fig. 5: box paths against the desired path, trials overlaid; each box path
    starts at a circle and ends at a square of its own colour."""
    fig, ax = plt.subplots(figsize=(8, 4), layout="constrained")
    path = build_path(sc.path)
    s = np.linspace(0.0, path.length_m, 200)
    pts = np.array([path.point_at(v) for v in s])
    ax.plot(pts[:, 0], pts[:, 1], "k--", label="desired path")
    marked = False
    for lg in logs:
        box = lg.series.box
        (line,) = ax.plot(box[:, 0], box[:, 1], label=lg.short)
        if len(box):
            c = line.get_color()
            ax.plot(box[:1, 0], box[:1, 1], "o", color=c, ms=6,
                    label="_start" if marked else "start")
            ax.plot(box[-1:, 0], box[-1:, 1], "s", color=c, ms=6,
                    label="_end" if marked else "end")
            marked = True
    ax.set_xlabel(label("x_m"))
    ax.set_ylabel(label("y_m"))
    ax.set_aspect("equal", adjustable="datalim")
    # the legend shows the marks once, in grey, after the trials
    keep = [(h, lab) for h, lab in zip(*ax.get_legend_handles_labels()) if lab not in ("start", "end")]
    if marked:
        keep += [(Line2D([], [], color="0.35", marker=m, ls="none", ms=6), lab)
                 for m, lab in (("o", "start"), ("s", "end"))]
    ax.legend([h for h, _ in keep], [lab for _, lab in keep], fontsize=8)
    ax.set_title(f"Box paths (Fig. 5)\n{_names(logs)}", fontsize=10)
    return fig


def fig_time(logs: list[LogData], sc: Scenario) -> Any:
    """Fig. 6: e_CT, d and the cluster-centre offset y_c over time."""
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True, layout="constrained")
    for lg in logs:
        axes[0].plot(lg.series.t_s, lg.series.e_ct_m, label=lg.short)
        axes[1].plot(lg.series.t_s, lg.series.d_m, label=lg.short)
        axes[2].plot(lg.series.t_s, lg.series.y_c_m, label=lg.short)
    axes[1].axhline(d_setpoint(sc), color="k", ls="--", lw=0.8)
    for ax, key in zip(axes, ["e_ct_m", "d_m", "y_c_m"]):
        ax.set_ylabel(label(key))
        ax.grid(alpha=0.3)
    _shade_phases(axes, logs)
    axes[0].legend(fontsize=8)
    axes[2].set_xlabel(label("t_s"))
    axes[0].set_title(f"Cross-track error, cluster size, cluster offset (Fig. 6)\n{_names(logs)}",
                      fontsize=10)
    return fig


def _shade_phases(axes: Any, logs: list[LogData]) -> None:
    """The task's phases (the first log that has them) as bands behind the curves, named
    at the top: approach and engage before the push, disengage and park after it."""
    lg = next((g for g in logs if g.phases), None)
    if lg is None:
        return
    end = float(lg.series.t_s[-1]) if len(lg.series.t_s) else lg.phases[-1][1]
    shades = {"TRANSPORT": None, "APPROACH": "#dde8f5", "ENGAGE": "#f5ecd6",
              "REENGAGE": "#f5d6d6", "DISENGAGE": "#e2f0dc", "PARKED": "#eeeeee",
              "FAILED": "#f0c0c0"}
    for k, (phase, t0) in enumerate(lg.phases):
        t1 = lg.phases[k + 1][1] if k + 1 < len(lg.phases) else end
        color = shades.get(phase, "#eeeeee")
        for ax in axes:
            if color:
                ax.axvspan(t0, t1, color=color, lw=0, zorder=0)
        if t1 - t0 > 0.04 * max(end, 1e-9):  # a name only where it fits
            axes[0].text((t0 + t1) / 2, 1.0, phase.lower(), transform=axes[0].get_xaxis_transform(),
                         ha="center", va="bottom", fontsize=7)


def fig_commands(lg: LogData) -> Any:
    """Fig. 7: the robots' forward velocity commands."""
    fig, ax = plt.subplots(figsize=(8, 3.5), layout="constrained")
    for rid in sorted(lg.cmd_t):
        ax.plot(lg.cmd_t[rid], lg.cmd_v[rid], label=f"robot {rid}")
    ax.set_xlabel(label("t_s"))
    ax.set_ylabel(label("v_cmd_mps"))
    ax.legend()
    ax.set_title(f"Forward velocity commands (Fig. 7)\n{lg.title}", fontsize=10)
    return fig


def fig_forces(lg: LogData) -> Any:
    """Desired and measured cluster force f_x and torque T_c."""
    st = [s for s in lg.status if not s.holding]
    t = np.array([s.stamp_ns for s in st], dtype=float)
    t = (t - t[0]) * 1e-9 if len(t) else t
    fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True, layout="constrained")
    axes[0].plot(t, [s.tau_d[0] for s in st], label="f_x desired")
    axes[0].plot(t, [s.tau_m[0] for s in st], label="f_x measured")
    axes[1].plot(t, [s.tau_d[2] for s in st], label="T_c desired")
    axes[1].plot(t, [s.tau_m[2] for s in st], label="T_c measured")
    axes[0].set_ylabel(label("f_x_n"))
    axes[1].set_ylabel(label("t_c_nm"))
    axes[1].set_xlabel(label("t_s"))
    for ax in axes:
        ax.legend(fontsize=8)
    axes[0].set_title(f"Cluster forces\n{lg.title}", fontsize=10)
    return fig


def fig_network(lg: LogData) -> Any:
    """Delivered latency histogram and loss per link."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), layout="constrained")
    for link, d in sorted(lg.delays.items()):
        if any(x > 0 for x in d):
            axes[0].hist(np.array(d) * 1e3, bins=40, histtype="step", label=link)
    axes[0].set_xlabel(label("latency_ms"))
    axes[0].set_ylabel(label("messages"))
    axes[0].legend(fontsize=6)
    links = sorted(lg.fate)
    loss = [100.0 * sum(v for k, v in lg.fate[lk].items() if k.startswith("dropped"))
            / max(1, sum(lg.fate[lk].values())) for lk in links]
    axes[1].barh(links, loss)
    axes[1].set_xlabel(label("lost_pct"))
    axes[1].tick_params(axis="y", labelsize=6)
    fig.suptitle(f"Network: delivered latency and loss per link\n{lg.title}", fontsize=10)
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
