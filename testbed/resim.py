"""Re-simulation: run one node again on exactly the inputs it received in a log.

For logs of the simulation driver: every delivery to the node is in the log
(``link/<sender>-><node>`` decisions with the message's seq, its delay and
the driver's delivery order), so the node sees the same messages at the same
virtual times in the same order, and its timers fire as before. Identical
configuration -> identical output bytes (checked); changed parameters -> a
report of where and by how much the outputs differ.

Copies corrupted in flight are not in the log (only their fate is); they
are skipped, as the original node most likely skipped them too.

For logs of the Zenoh runtime: each node's driver journals every call it
made into the node with the time it passed (``tb/<run>/admin/<node>/journal``:
start with how the node was built, timers, deliveries by key and seq, peer
changes, live parameters, stop), so the node is rebuilt and called exactly as
it was; its outputs are compared, per key in seq order, with what the
recorder received from it.
"""

from __future__ import annotations

import heapq
import io
import json
import math
from dataclasses import dataclass, field, replace
from typing import Any

from testbed.codec import DecodeError, decode, encode, to_dict
from testbed.config import parse_value
from testbed.mcaplog import read_metadata, read_records
from testbed.messages import LinkDecision, NodeJournal
from testbed.nodes import build_node
from testbed.scenario import Scenario, for_trial, parse_scenario, scenario_from_metadata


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
    if read_metadata(io.BytesIO(data)).get("runtime") == "zenoh":
        return _resim_journal(data, node_name, overrides)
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
    return ResimReport(node_name, n_in, sum(len(v) for v in produced.values()), skipped,
                       _compare(recorded, produced, times=True))


def _compare(recorded: dict[str, list[tuple[int, bytes]]], produced: dict[str, list[tuple[int, bytes]]],
             times: bool, t0_ns: int = 0) -> dict[str, KeyDiff]:
    report: dict[str, KeyDiff] = {}
    for key in sorted(set(recorded) | set(produced)):
        a, b = recorded.get(key, []), produced.get(key, [])
        kd = KeyDiff(compared=min(len(a), len(b)), missing=abs(len(a) - len(b)))
        for (ta, pa), (tb, pb) in zip(a, b):
            if pa == pb and (ta == tb or not times):
                kd.identical += 1
                continue
            if kd.first_diff_s is None:
                kd.first_diff_s = (ta - t0_ns) * 1e-9
            _numeric_diffs(to_dict(decode(pa)), to_dict(decode(pb)), "", kd.max_abs)
        report[key] = kd
    return report


_DRIVER_SCHEMAS = {"tb.LinkStats", "tb.LinkDecision", "tb.LinkDecisions", "tb.NodeJournal"}


def _resim_journal(data: bytes, node_name: str, overrides: list[str] | None) -> ResimReport:
    """Zenoh-runtime logs: call the node exactly as its driver did (see the module doc)."""
    batches: list[NodeJournal] = []
    payloads: dict[tuple[str, int], bytes] = {}
    recorded: dict[str, list[tuple[int, int, bytes]]] = {}  # key -> (seq, log time, bytes)
    t0_ns = None
    for rec in read_records(io.BytesIO(data)):
        t0_ns = rec.log_time_ns if t0_ns is None else t0_ns
        if rec.schema == "tb.NodeJournal":
            j = decode(rec.data)
            if j.node == node_name:
                batches.append(j)
            continue
        payloads[(rec.topic, rec.sequence)] = rec.data
        if rec.publisher == node_name and rec.schema not in _DRIVER_SCHEMAS:
            if rec.schema == "tb.RunEvent" and decode(rec.data).kind == "clock":
                continue  # the driver's, not the node's
            recorded.setdefault(rec.topic, []).append((rec.sequence, rec.log_time_ns, rec.data))
    entries = [e for j in sorted(batches, key=lambda j: j.seq) for e in j.entries]
    if not entries or entries[0].kind != "start":
        raise ValueError(f"resim: the log has no journal of {node_name!r} from its start "
                         "(made by an older version, or the recorder started late)")
    start = json.loads(entries[0].value)
    o = start["origin"]
    sc, pose = for_trial(parse_scenario(o["scenario"], list(o["overrides"]) + list(overrides or []),
                                        "journal"), int(o["trial"]), o["seed"])
    node = build_node(node_name, sc, pose)
    node.restore_seq_counters(start["seq"])  # what the driver had used before on_start
    produced: dict[str, list[tuple[int, bytes]]] = {}

    def emit(outs: Any, t: int) -> None:
        for key, msg in outs or []:
            produced.setdefault(key, []).append((t, encode(msg)))

    n_in = skipped = 0
    for e in entries:
        if e.kind == "start":
            emit(node.on_start(e.now_ns), e.now_ns)
        elif e.kind == "timer":
            emit(node.on_timer(e.name, e.now_ns), e.now_ns)
        elif e.kind == "message":
            raw = payloads.get((e.name, e.seq & 0xFFFFFFFF)) if e.seq >= 0 else None
            if raw is None:
                skipped += 1  # altered in flight, or not in the log
                continue
            n_in += 1
            emit(node.on_message(e.name, decode(raw), e.now_ns), e.now_ns)
        elif e.kind == "peer":
            emit(node.on_peer(e.name, bool(e.seq), e.now_ns), e.now_ns)
        elif e.kind == "param":
            node.on_param(e.name, parse_value(e.value))
        elif e.kind == "stop":
            emit(node.on_stop(e.now_ns), e.now_ns)
    ordered = {k: [(t, d) for _, t, d in sorted(v)] for k, v in recorded.items()}
    return ResimReport(node_name, n_in, sum(len(v) for v in produced.values()), skipped,
                       _compare(ordered, produced, times=False, t0_ns=t0_ns or 0))
