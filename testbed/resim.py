"""Re-simulation: run one node again on exactly the inputs it received in a log.

For logs of the simulation driver: every delivery to the node is in the log
(``link/<sender>-><node>`` decisions with the message's seq, its delay and
the driver's delivery order), so the node sees the same messages at the same
virtual times in the same order, and its timers fire as before. Identical
configuration -> identical output bytes (checked); changed parameters -> a
report of where and by how much the outputs differ.

Copies corrupted in flight are not in the log (only their fate is); they
are skipped, as the original node most likely skipped them too.
"""

from __future__ import annotations

import heapq
import io
import json
import math
from dataclasses import dataclass, field, replace
from typing import Any

from testbed.codec import DecodeError, decode, encode, to_dict
from testbed.mcaplog import read_metadata, read_records
from testbed.messages import LinkDecision
from testbed.nodes import build_node
from testbed.scenario import Scenario, scenario_from_metadata


@dataclass
class KeyDiff:
    compared: int = 0
    identical: int = 0
    first_diff_s: float | None = None
    max_abs: dict[str, float] = field(default_factory=dict)
    missing: int = 0  # in the log but not produced, or the reverse


@dataclass
class ResimReport:
    node: str
    inputs: int
    outputs: int
    skipped_corrupted: int
    keys: dict[str, KeyDiff]

    @property
    def identical(self) -> bool:
        return all(k.identical == k.compared and k.missing == 0 for k in self.keys.values())


def scenario_of(data: bytes, overrides: list[str] | None = None) -> tuple[Scenario, tuple[float, float, float]]:
    md = read_metadata(io.BytesIO(data))
    if md.get("runtime") != "sim" or "box_pose" not in md:
        raise ValueError("resim needs a log of the simulation driver (runtime = sim)")
    sc = scenario_from_metadata(md, overrides)
    sc = replace(sc, run=replace(sc.run, seed=int(md["seed"]), run_id=md["run_id"]))
    x, y, h = json.loads(md["box_pose"])
    return sc, (float(x), float(y), float(h))


def _numeric_diffs(a: Any, b: Any, prefix: str, out: dict[str, float]) -> None:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in a:
            if k not in ("stamp_ns", "seq"):
                _numeric_diffs(a[k], b.get(k), f"{prefix}{k}", out)
    elif isinstance(a, list) and isinstance(b, list):
        for i, (x, y) in enumerate(zip(a, b)):
            _numeric_diffs(x, y, f"{prefix}[{i}]", out)
    elif isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        d = abs(float(a) - float(b))
        if d > 0 and math.isfinite(d):
            out[prefix] = max(out.get(prefix, 0.0), d)


def resim(data: bytes, node_name: str, overrides: list[str] | None = None) -> ResimReport:
    sc, pose = scenario_of(data, overrides)
    node = build_node(node_name, sc, pose)
    payloads: dict[tuple[str, int], bytes] = {}
    deliveries: list[tuple[int, int, str, int]] = []  # (t, order, key, msg_seq)
    recorded: dict[str, list[tuple[int, bytes]]] = {}
    skipped = 0
    suffix = f"->{node_name}"
    for rec in read_records(io.BytesIO(data)):
        if rec.schema == "tb.LinkDecision":
            if not rec.topic.split("/link/", 1)[-1].split("[", 1)[0].endswith(suffix):
                continue
            d = decode(rec.data)
            assert isinstance(d, LinkDecision)
            if d.action == "corrupted":
                skipped += 1
            elif d.action in ("delivered", "duplicated"):
                at = max(d.stamp_ns + round(d.delay_s * 1e9), d.stamp_ns + 1)  # the driver's 1 ns floor
                deliveries.append((at, d.order, d.key, d.msg_seq))
            continue
        payloads[(rec.topic, rec.sequence)] = rec.data
        if rec.publisher == node_name:
            recorded.setdefault(rec.topic, []).append((rec.log_time_ns, rec.data))
    deliveries.sort()
    end_ns = max((t for outs in recorded.values() for t, _ in outs), default=0)
    # replay: deliveries before timers at equal times (the simulation driver's rule)
    heap: list[tuple[int, int, int, Any]] = [(t, 0, order, (key, seq)) for t, order, key, seq in deliveries]
    for i, tm in enumerate(node.timers()):
        heap.append((tm.phase_ns, 1, i, tm))
    heapq.heapify(heap)
    produced: dict[str, list[tuple[int, bytes]]] = {}

    def emit(outs: Any, t: int) -> None:
        for key, msg in outs or []:
            produced.setdefault(key, []).append((t, encode(msg)))

    emit(node.on_start(0), 0)
    n_in = 0
    while heap and heap[0][0] <= end_ns:
        t, kind, order, item = heapq.heappop(heap)
        if kind == 0:
            key, seq = item
            raw = payloads.get((key, seq & 0xFFFFFFFF))
            if raw is None:
                continue
            try:
                msg = decode(raw)
            except DecodeError as exc:
                node.note_decode_error(key, exc)
                continue
            n_in += 1
            emit(node.on_message(key, msg, t), t)
        else:
            heapq.heappush(heap, (t + item.period_ns, 1, order, item))
            emit(node.on_timer(item.name, t), t)
    report: dict[str, KeyDiff] = {}
    for key in sorted(set(recorded) | set(produced)):
        a, b = recorded.get(key, []), produced.get(key, [])
        kd = KeyDiff(compared=min(len(a), len(b)), missing=abs(len(a) - len(b)))
        for (ta, pa), (tb, pb) in zip(a, b):
            if ta == tb and pa == pb:
                kd.identical += 1
                continue
            if kd.first_diff_s is None:
                kd.first_diff_s = ta * 1e-9
            _numeric_diffs(to_dict(decode(pa)), to_dict(decode(pb)), "", kd.max_abs)
        report[key] = kd
    return ResimReport(node_name, n_in, sum(len(v) for v in produced.values()), skipped, report)
