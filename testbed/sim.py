"""The deterministic simulation driver: every node in one process.

A virtual clock and an event heap; each published message is encoded, run
through the same :class:`~testbed.impair.LinkTable` as under Zenoh, and
decoded at its delivery time. Ties are broken by insertion order, so a run
is a pure function of the nodes, the scenario and the seed.
"""

from __future__ import annotations

import heapq
import logging
from collections.abc import Callable, Iterable
from typing import Any, Protocol

from testbed.codec import encode
from testbed.core import SIM_EPOCH, DriverCore, Rejected, apply_impairment
from testbed.impair import LinkTable
from testbed.keys import keyexpr_matches
from testbed.messages import ImpairmentUpdate
from testbed.node import Node, Out
from testbed.scenario import TrustConfig

log = logging.getLogger(__name__)

_DELIVER, _TIMER, _CALL = 0, 1, 2


class Sink(Protocol):
    """What the driver tells a recorder: every publish and, if it records them
    (``record_decisions``, read when the driver is built), every link decision."""

    record_decisions: bool

    def on_publish(self, key: str, payload: bytes, msg: Any, sender: str, now_ns: int,
                   epoch: int | None = None) -> None: ...

    def on_decision(self, link: str, key: str, action: str, delay_s: float, now_ns: int,
                    msg_seq: int, order: int) -> None: ...


class SimDriver:
    """Runs nodes on a virtual clock; ``now_ns`` starts at ``start_ns``."""

    def __init__(self, nodes: Iterable[Node], links: LinkTable, sink: Sink | None = None,
                 start_ns: int = 0, run_id: str = "sim", trust: TrustConfig | None = None) -> None:
        self.nodes: dict[str, Node] = {}
        for n in nodes:
            if n.name in self.nodes:
                raise ValueError(f"two nodes named {n.name!r}")
            self.nodes[n.name] = n
        self.run_id, self.trust = run_id, trust or TrustConfig()
        self.cores = {name: DriverCore(n, run_id, self.trust) for name, n in self.nodes.items()}
        self.epochs: dict[str, int] = {}  # publisher sessions: SIM_EPOCH until a restart
        admin = [f"tb/{run_id}/admin/set", f"tb/{run_id}/admin/impair"]
        self.links = links
        self.sink = sink
        # no hooks: no per-message calls, and no message seq or order to note for them
        self._hooked = sink is not None and sink.record_decisions
        if self._hooked:
            links.hook = self._on_decision
            for lk in links.links.values():
                lk.hook = self._on_decision
        self._cur_seq = -1
        self._next_order = 0
        self.now_ns = start_ns
        self._heap: list[tuple[int, int, int, Any]] = []
        self._counter = 0
        self._routes: dict[str, list[Node]] = {}
        self._subs = {name: [*n.subscriptions(), *admin] for name, n in self.nodes.items()}
        self.events_processed = 0
        self.dead: set[str] = set()
        self.killed: set[str] = set()  # every node killed so far (restarted or not)
        self._started = False

    # -- scheduling ------------------------------------------------------
    def _push(self, t_ns: int, kind: int, item: Any) -> None:
        # at equal times: deliveries, then timers, then scheduled calls; then insertion order
        self._counter += 1
        heapq.heappush(self._heap, (t_ns, kind, self._counter, item))

    def _on_decision(self, link: str, key: str, action: str, delay_s: float, now_ns: int) -> None:
        order = -1
        if action in ("delivered", "duplicated", "corrupted"):
            self._next_order += 1  # the counter its delivery event is about to get
            order = self._next_order
        assert self.sink is not None
        self.sink.on_decision(link, key, action, delay_s, now_ns, self._cur_seq, order)

    def call_at(self, t_ns: int, fn: Callable[[int], list[Out] | None], sender: str = "driver") -> None:
        """Schedule ``fn(now_ns)`` (e.g. a scenario event); its outputs are published."""
        self._push(t_ns, _CALL, (fn, sender))

    def kill(self, name: str) -> None:
        """Stop a node now (its timers and deliveries cease) and tell watchers."""
        self.dead.add(name)
        self.killed.add(name)
        for other in self.nodes.values():
            if other.name not in self.dead and name in other.watched_peers():
                self._publish(other.name, self.cores[other.name].call(
                    "on_peer", self.now_ns, other.on_peer, name, False, self.now_ns))

    def restart(self, node: Node) -> None:
        """Start a fresh node in place of a killed one of the same name (a new publisher
        session: its seqs start again, its epoch is newer), and tell watchers."""
        name = node.name
        self.dead.discard(name)
        self.nodes[name] = node
        self.epochs[name] = self.epochs.get(name, SIM_EPOCH) + 1
        self.cores[name] = DriverCore(node, self.run_id, self.trust)
        self._routes.clear()  # routes hold node objects
        for t in node.timers():
            self._push(self.now_ns + t.phase_ns, _TIMER, (node, t))
        self._publish(name, self.cores[name].call("on_start", self.now_ns, node.on_start,
                                                  self.now_ns))
        for other in self.nodes.values():
            if other.name not in self.dead and name in other.watched_peers():
                self._publish(other.name, self.cores[other.name].call(
                    "on_peer", self.now_ns, other.on_peer, name, True, self.now_ns))

    def _receivers(self, key: str) -> list[Node]:
        r = self._routes.get(key)
        if r is None:
            r = [self.nodes[n] for n, pats in self._subs.items()
                 if any(keyexpr_matches(p, key) for p in pats)]
            self._routes[key] = r
        return r

    def _publish(self, sender: str, outs: list[Out] | None) -> None:
        if not outs:
            return
        sink, links, now, hooked = self.sink, self.links, self.now_ns, self._hooked
        dead, heap, push, routes = self.dead, self._heap, heapq.heappush, self._routes
        epoch = self.epochs.get(sender, SIM_EPOCH)
        for key, msg in outs:
            payload = encode(msg)
            if sink is not None:  # the session names the payload (restarts reuse seqs)
                sink.on_publish(key, payload, msg, sender, now, epoch)
            if hooked:
                self._cur_seq = int(getattr(msg, "seq", -1))
            if type(msg) is ImpairmentUpdate:  # one link table here: applied once, at once
                try:
                    apply_impairment(links, msg)
                except Rejected as r:
                    log.warning("impairment update from %s ignored: %s", sender, r)
            receivers = routes.get(key)
            if receivers is None:
                receivers = self._receivers(key)
            for node in receivers:
                name = node.name
                if dead and name in dead:
                    continue
                link = links.link(sender, name, key)
                if hooked:
                    self._next_order = self._counter
                for at_ns, data in link.submit(now, key, payload):
                    # >= 1 ns in flight: a delivery never ties with the instant that caused it,
                    # so "deliveries before timers at equal times" is a total, replayable order
                    self._counter += 1
                    push(heap, (at_ns if at_ns > now else now + 1, _DELIVER, self._counter,
                                (node, key, data, sender, epoch)))

    def publish(self, sender: str, outs: list[Out]) -> None:
        """Inject messages from outside the nodes (tests, scripted events)."""
        self._publish(sender, outs)

    def start(self) -> None:
        if self._started:
            return
        self._started = True
        for node in self.nodes.values():
            for t in node.timers():
                self._push(self.now_ns + t.phase_ns, _TIMER, (node, t))
        for node in self.nodes.values():
            self._publish(node.name, self.cores[node.name].call(
                "on_start", self.now_ns, node.on_start, self.now_ns))

    # -- running -----------------------------------------------------------
    def step(self) -> bool:
        """Process one event; False when nothing is left."""
        if not self._heap:
            return False
        self._event(heapq.heappop(self._heap))
        return True

    def _event(self, ev: tuple[int, int, int, Any]) -> None:
        t_ns, kind, _, item = ev
        self.now_ns = t_ns
        self.events_processed += 1
        if kind == _DELIVER:
            node, key, data, sender, epoch = item
            name = node.name
            if self.nodes[name] is not node or (self.dead and name in self.dead):
                return  # to a dead process, or to the one a restart replaced
            core = self.cores[name]
            msg = core.check(key, data, sender, epoch, t_ns)
            if msg is not None:
                outs = core.deliver(key, msg, t_ns)
                if outs:
                    self._publish(name, outs)
        elif kind == _TIMER:
            node, timer = item
            name = node.name
            if self.nodes[name] is not node or (self.dead and name in self.dead):
                return
            self._counter += 1
            heapq.heappush(self._heap, (t_ns + timer.period_ns, _TIMER, self._counter,
                                        (node, timer)))
            outs = self.cores[name].call("on_timer", t_ns, node.on_timer, timer.name, t_ns)
            if outs:
                self._publish(name, outs)
        else:
            fn, sender = item
            self._publish(sender, fn(t_ns))

    def run_until(self, t_end_ns: int, stop: Callable[[], bool] | None = None) -> int:
        """Run events with time < ``t_end_ns`` (or until ``stop()``); returns now."""
        self.start()
        heap, pop, event = self._heap, heapq.heappop, self._event
        if stop is None:
            while heap and heap[0][0] < t_end_ns:
                event(pop(heap))
            self.now_ns = max(self.now_ns, t_end_ns)
            return self.now_ns
        while heap and heap[0][0] < t_end_ns:
            event(pop(heap))
            if stop():
                break
        else:
            self.now_ns = max(self.now_ns, t_end_ns)
        return self.now_ns

    def stop(self) -> None:
        for node in self.nodes.values():
            if node.name not in self.dead:
                core = self.cores[node.name]
                self._publish(node.name, core.call("on_stop", self.now_ns, node.on_stop, self.now_ns)
                              + core.take_events(self.now_ns))
