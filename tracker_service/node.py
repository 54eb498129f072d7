"""The UWB tracker: samples truth at its rate, two noisy tags per body.

Tags sit as far apart as the body allows: the box's at the ends of its
pushed face, a robot's at its front and back, any other object's body (a
polygon, an L, each part of a hinged object: ``box`` and ``box_b``) at its two
most distant corners, inset (:func:`testbed.shapes.tag_offsets_m`), about the
body's centre of mass, the point truth reports. Each tag gets isotropic
Gaussian noise ``sigma_m``; with probability ``dropout`` a body's sample is
lost and with ``outlier_prob`` a tag jumps by ``outlier_m`` in a random
direction (multipath). The pose is the tags' midpoint and the heading their
bearing: two tags ``L`` apart give a heading noise of about
sqrt(2)*sigma/L rad (0.7 rad for 0.4 m and 0.2 m).

GPS-class trackers (the marine plant) add an error common to a body's antennas:
per axis a first-order Gauss-Markov process b_k+1 = phi b_k + sqrt(1 - phi^2)
bias_sigma_m n_k, phi = exp(-dt / bias_tau_s), which moves the pose and not the
heading, as a receiver's slowly varying atmospheric and orbit errors do. Marine
tags are two antennas at the bow and stern of each hull.
"""

from __future__ import annotations

import math
from typing import Any

from testbed import keys
from testbed.config import replace_path
from testbed.impair import stable_seed
from testbed.messages import BodyState, TrackedPose, TruthState
from testbed.node import Node, Out, Timer, period_ns
from testbed.scenario import Scenario
from testbed.shapes import body_shapes, tag_offsets_m

XY = tuple[float, float]


class TrackerNode(Node):
    name = "tracker"

    def __init__(self, sc: Scenario) -> None:
        super().__init__()
        self.sc, self.run, self.cfg = sc, sc.run.run_id, sc.tracker
        self.rng = stable_seed(sc.run.seed, "tracker")
        self.truth: TruthState | None = None
        inset = self.cfg.tag_inset_m
        half_face = sc.box.width_m / 2 - inset
        half_robot = sc.robot.length_m / 2 - inset
        self.tags: dict[str, tuple[XY, ...]] = {"box": ((0.0, half_face), (0.0, -half_face))}
        if sc.object is not None:  # any other object: each body's two most distant corners
            self.tags = {b.name: tag_offsets_m(b.parts_m, inset) for b in body_shapes(sc.object)}
        for i in sc.robot_ids:
            self.tags[f"robot_{i}"] = ((half_robot, 0.0), (-half_robot, 0.0))
        if sc.plant.kind == "marine":  # bow and stern of each hull, about its CG (the origin)
            for name, h in [("box", sc.marine.barge)] + [(f"robot_{i}", sc.marine.boat)
                                                          for i in sc.robot_ids]:
                half = h.length_m / 2 - inset
                self.tags[name] = ((half - h.xg_m, 0.0), (-half - h.xg_m, 0.0))
        self.bias: dict[str, tuple[float, float, int]] = {}  # body -> (b_x, b_y, stamp_ns)
        self._keys: dict[str, str] = {}  # body -> its tracked key, built once

    def subscriptions(self) -> list[str]:
        return [keys.truth(self.run)]

    def on_param(self, key: str, value: Any) -> bool:
        """Live: ``tracker.sigma_m``, ``.dropout``, ``.outlier_prob``, ``.outlier_m``."""
        parts = key.split(".")
        if parts[0] != "tracker" or len(parts) < 2 or parts[1:] == ["rate_hz"]:
            return False
        self.cfg = replace_path(self.cfg, parts[1:], value, key)
        return True

    def timers(self) -> list[Timer]:
        return [Timer("sample", period_ns(self.cfg.rate_hz))]

    def on_message(self, key: str, msg: Any, now_ns: int) -> list[Out]:
        if isinstance(msg, TruthState):
            self.truth = msg
        return []

    def _bias(self, name: str, stamp_ns: int) -> XY:
        """The body's Gauss-Markov error at ``stamp_ns`` (drawn at first from its stationary
        distribution); no draws at all when ``bias_sigma_m`` is 0."""
        sig = self.cfg.bias_sigma_m
        if sig <= 0.0:
            return 0.0, 0.0
        n1, n2 = float(self.rng.standard_normal()), float(self.rng.standard_normal())
        old = self.bias.get(name)
        if old is None:
            bx, by = sig * n1, sig * n2
        else:
            phi = math.exp(-max(0, stamp_ns - old[2]) * 1e-9 / self.cfg.bias_tau_s)
            k = sig * math.sqrt(1.0 - phi * phi)
            bx, by = phi * old[0] + k * n1, phi * old[1] + k * n2
        self.bias[name] = (bx, by, stamp_ns)
        return bx, by

    def _measure(self, b: BodyState, offsets: tuple[XY, ...]) -> tuple[XY, ...]:
        c, s = math.cos(b.heading_rad), math.sin(b.heading_rad)
        bx, by = self._bias(b.name, self.truth.stamp_ns if self.truth else 0)
        out = []
        for ox, oy in offsets:
            x = b.x_m + bx + c * ox - s * oy + self.cfg.sigma_m * float(self.rng.standard_normal())
            y = b.y_m + by + s * ox + c * oy + self.cfg.sigma_m * float(self.rng.standard_normal())
            if self.cfg.outlier_prob and self.rng.random() < self.cfg.outlier_prob:
                a = float(self.rng.uniform(-math.pi, math.pi))
                x, y = x + self.cfg.outlier_m * math.cos(a), y + self.cfg.outlier_m * math.sin(a)
            out.append((x, y))
        return tuple(out)

    def on_timer(self, name: str, now_ns: int) -> list[Out]:
        if self.truth is None:
            return []
        out: list[Out] = []
        for b in self.truth.bodies:
            offsets = self.tags.get(b.name)
            if offsets is None:
                continue
            if self.cfg.dropout and self.rng.random() < self.cfg.dropout:
                continue
            (x1, y1), (x2, y2) = tags = self._measure(b, offsets)
            (ox1, oy1), (ox2, oy2) = offsets
            heading = math.atan2(y1 - y2, x1 - x2) - math.atan2(oy1 - oy2, ox1 - ox2)
            heading = math.remainder(heading, 2 * math.pi)
            k = self._keys.get(b.name) or self._keys.setdefault(b.name, keys.tracked(self.run, b.name))
            # stamp = when the truth was sampled, so receivers see the tracker's own lag
            out.append((k, TrackedPose(self.truth.stamp_ns, self.next_seq(k), b.name,
                                       0.5 * (x1 + x2), 0.5 * (y1 + y2), heading, tags, offsets)))
        return out


def build(sc: Scenario, box_pose: tuple[float, float, float], robot_id: int | None) -> Node:
    return TrackerNode(sc)
