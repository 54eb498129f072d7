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

import bisect
import heapq
import io
import json
import math
from dataclasses import dataclass, field, replace
from typing import Any

from testbed.codec import decode, encode, to_dict
from testbed.config import parse_value
from testbed.core import SIM_EPOCH, DriverCore
from testbed.mcaplog import read_metadata, read_records
from testbed.messages import LinkDecision, NodeJournal
from testbed.nodes import build_node
from testbed.scenario import (
    Scenario,
    for_trial,
    node_names,
    parse_scenario,
    scenario_from_metadata,
)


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
    # outputs after the end of a journal the recorder did not get whole (no "stop"
    # entry: it stopped before the node's last batch): not compared, counted here
    uncovered: int = 0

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


def resim(data: bytes, node_name: str, overrides: list[str] | None = None,
          module: str | None = None) -> ResimReport:
    """Re-run ``node_name`` on the log's inputs; ``module`` runs another implementation of
    its role (a plugin name or module path) to see how it would have answered them."""
    if read_metadata(io.BytesIO(data)).get("runtime") == "zenoh":
        return _resim_journal(data, node_name, overrides, module)
    sc, pose = scenario_of(data, overrides)
    if node_name not in node_names(sc):
        raise ValueError(f"the log has no node {node_name!r} (its nodes: "
                         f"{', '.join(sorted(node_names(sc)))})")
    node = build_node(node_name, sc, pose, module)
    core = DriverCore(node, sc.run.run_id, sc.trust)  # the same checks the driver made
    payloads: dict[tuple[str, int, int], bytes] = {}  # (topic, publisher session, seq)
    # (sent, delivered, order, key, msg_seq, sender)
    deliveries: list[tuple[int, int, int, str, int, str]] = []
    restarts: dict[str, list[int]] = {}  # node -> when the driver restarted it
    peers: list[tuple[int, str, bool]] = []  # the driver's kills and restarts, as watchers saw
    recorded: dict[str, list[tuple[int, bytes]]] = {}
    skipped = 0
    stop_ns: int | None = None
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
                sender = d.link.split("->", 1)[0]
                deliveries.append((d.stamp_ns, at, d.order, d.key, d.msg_seq, sender))
            continue
        payloads[(rec.topic, rec.epoch, rec.sequence)] = rec.data
        if rec.publisher == node_name:
            if rec.epoch in (0, SIM_EPOCH):  # a restarted node is another object: not this one
                recorded.setdefault(rec.topic, []).append((rec.log_time_ns, rec.data))
        elif rec.schema == "tb.RunEvent" and rec.topic.endswith("/events/driver"):
            ev = decode(rec.data)
            if ev.kind == "trial" and ev.detail.startswith("end"):
                stop_ns = ev.stamp_ns  # when the driver stopped the nodes
            elif ev.kind == "process" and ev.detail.endswith(" (scenario event)"):
                name, what = ev.detail.split()[:2]
                peers.append((ev.stamp_ns, name, what == "restarted"))
                if what == "restarted":
                    restarts.setdefault(name, []).append(ev.stamp_ns)
    deliveries.sort()
    # the node's last output, not its driver's (the driver reports its totals at stop), nor
    # its run events at the stop: on_stop's summary (a boat agent's) is stamped then, and
    # would have the replay run the timers due at that instant, which the driver did not
    end_ns = max((t for k, outs in recorded.items() if not k.endswith(".driver")
                  for t, _ in outs if not ("/events/" in k and t == stop_ns)), default=0)
    # replay: deliveries before timers at equal times (the simulation driver's rule)
    def epoch(sender: str, sent_ns: int) -> int:  # the session that published at sent_ns
        return SIM_EPOCH + bisect.bisect_right(restarts.get(sender, []), sent_ns)

    heap: list[tuple[int, int, int, Any]] = [(t, 0, order, (key, seq, sender, epoch(sender, sent)))
                                             for sent, t, order, key, seq, sender in deliveries]
    for i, tm in enumerate(node.timers()):
        heap.append((tm.phase_ns, 1, i, tm))
    killed_ns = min((t for t, name, alive in peers if name == node_name and not alive),
                    default=None)
    for i, (t, name, alive) in enumerate(peers):  # scheduled calls: after deliveries, timers
        if name in node.watched_peers():
            heap.append((t, 2, i, (name, alive)))
    heapq.heapify(heap)
    produced: dict[str, list[tuple[int, bytes]]] = {}

    def emit(outs: Any, t: int) -> None:
        for key, msg in outs or []:
            produced.setdefault(key, []).append((t, encode(msg)))

    emit(core.call("on_start", 0, node.on_start, 0), 0)
    n_in = 0
    t_stop = end_ns if stop_ns is None else stop_ns
    if killed_ns is not None:  # the node was killed: what it did ends there, without a stop
        t_stop = end_ns = min(end_ns, killed_ns)
    # what the driver ran: everything before its stop, and at the instant of the node's last
    # output (a trial that ended at the end of the path stops right after that tick)
    while heap and (heap[0][0] < t_stop or heap[0][0] <= end_ns):
        t, kind, order, item = heapq.heappop(heap)
        if kind == 0:
            key, seq, sender, ep = item
            raw = payloads.get((key, ep, seq & 0xFFFFFFFF))
            if raw is None:
                continue
            msg = core.check(key, raw, sender, ep, t)
            if msg is None:
                continue
            n_in += 1
            emit(core.deliver(key, msg, t), t)
        elif kind == 2:
            name, alive = item
            emit(core.call("on_peer", t, node.on_peer, name, alive, t), t)
        else:
            heapq.heappush(heap, (t + item.period_ns, 1, order, item))
            emit(core.call("on_timer", t, node.on_timer, item.name, t), t)
    if killed_ns is None:
        emit(core.call("on_stop", t_stop, node.on_stop, t_stop) + core.take_events(t_stop), t_stop)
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


def _resim_journal(data: bytes, node_name: str, overrides: list[str] | None,
                   module: str | None = None) -> ResimReport:
    """Zenoh-runtime logs: call the node exactly as its driver did (see the module doc)."""
    batches: list[NodeJournal] = []
    payloads: dict[tuple[str, int], bytes] = {}  # (topic, seq): logs before publisher sessions
    by_session: dict[tuple[str, str, int, int], bytes] = {}  # (topic, publisher, epoch, seq)
    recorded: dict[str, list[tuple[int, int, bytes]]] = {}  # key -> (seq, log time, bytes)
    t0_ns = None
    journaled: set[str] = set()
    for rec in read_records(io.BytesIO(data)):
        t0_ns = rec.log_time_ns if t0_ns is None else t0_ns
        if rec.schema == "tb.NodeJournal":
            j = decode(rec.data)
            journaled.add(j.node)
            if j.node == node_name:
                batches.append(j)
            continue
        payloads[(rec.topic, rec.sequence)] = rec.data
        by_session[(rec.topic, rec.publisher, rec.epoch, rec.sequence)] = rec.data
        if rec.publisher == node_name and rec.schema not in _DRIVER_SCHEMAS:
            if rec.topic.endswith(".driver") or (
                    rec.schema == "tb.RunEvent" and decode(rec.data).kind == "clock"):
                continue  # the driver's, not the node's
            recorded.setdefault(rec.topic, []).append((rec.sequence, rec.log_time_ns, rec.data))
    entries = [e for j in sorted(batches, key=lambda j: j.seq) for e in j.entries]
    if not batches:
        raise ValueError(f"the log has no node {node_name!r} (nodes with a journal: "
                         f"{', '.join(sorted(journaled)) or 'none'})")
    if not entries or entries[0].kind != "start":
        raise ValueError(f"resim: the log has no journal of {node_name!r} from its start "
                         "(made by an older version, or the recorder started late)")
    start = json.loads(entries[0].value)
    o = start["origin"]
    sc, pose = for_trial(parse_scenario(o["scenario"], list(o["overrides"]) + list(overrides or []),
                                        "journal"), int(o["trial"]), o["seed"])
    node = build_node(node_name, sc, pose, module)
    node.restore_seq_counters(start["seq"])  # what the driver had used before on_start
    core = DriverCore(node, sc.run.run_id, sc.trust)
    produced: dict[str, list[tuple[int, bytes]]] = {}

    def emit(outs: Any, t: int) -> None:
        for key, msg in outs or []:
            if not key.endswith(".driver"):  # the driver's events: not compared (see above)
                produced.setdefault(key, []).append((t, encode(msg)))

    n_in = skipped = 0
    for e in entries:
        t = e.now_ns
        if e.kind == "start":
            emit(core.call("on_start", t, node.on_start, t), t)
        elif e.kind == "timer":
            emit(core.call("on_timer", t, node.on_timer, e.name, t), t)
        elif e.kind == "message":
            raw = None
            if e.seq >= 0:
                sender, _, epoch = e.value.rpartition("@")
                raw = (by_session.get((e.name, sender, int(epoch), e.seq & 0xFFFFFFFF))
                       if epoch.isdigit() else payloads.get((e.name, e.seq & 0xFFFFFFFF)))
            if raw is None:
                skipped += 1  # altered in flight, or not in the log
                continue
            n_in += 1
            emit(core.deliver(e.name, decode(raw), t), t)
        elif e.kind == "peer":
            emit(core.call("on_peer", t, node.on_peer, e.name, bool(e.seq), t), t)
        elif e.kind == "param":  # logs before admin messages went through DriverCore.deliver
            node.on_param(e.name, parse_value(e.value))
        elif e.kind == "stop":
            emit(core.call("on_stop", t, node.on_stop, t), t)
    ordered = {k: [(t, d) for _, t, d in sorted(v)] for k, v in recorded.items()}
    uncovered = 0
    if entries[-1].kind != "stop":
        ordered, uncovered = trim_uncovered(ordered, produced)
    return ResimReport(node_name, n_in, sum(len(v) for v in produced.values()), skipped,
                       _compare(ordered, produced, times=False, t0_ns=t0_ns or 0), uncovered)


def trim_uncovered(recorded: dict[str, list[tuple[int, bytes]]],
                   produced: dict[str, list[tuple[int, bytes]]]
                   ) -> tuple[dict[str, list[tuple[int, bytes]]], int]:
    """A journal without its end: each key's recorded outputs beyond those the replayed
    entries gave came from inputs the log does not hold; drop them and count them.

    >>> trim_uncovered({"k": [(1, b"a"), (2, b"b"), (3, b"c")]}, {"k": [(1, b"a")]})
    ({'k': [(1, b'a')]}, 2)
    """
    out, n = {}, 0
    for key, outs in recorded.items():
        keep = len(produced.get(key, []))
        out[key] = outs[:keep]
        n += max(0, len(outs) - keep)
    return out, n
