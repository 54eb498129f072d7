"""A two-node probe for measuring links: a pinger and a sink.

Used by the transport conformance tests and the latency benchmarks, under
either driver. Under Zenoh the pinger runs in its own OS process (spawned,
never forked) and the sink in the caller's, peer to peer over
``tcp/127.0.0.1``, so the figures are those of two real processes.
"""

from __future__ import annotations

import multiprocessing as mp
import threading
import time
from typing import Any

from testbed.impair import LinkProfile, LinkRule, LinksConfig, LinkTable
from testbed.messages import ForceReading
from testbed.node import Node, Out, Timer
from testbed.sim import SimDriver

PROBE_RUN = "probe"
PROBE_KEY = f"tb/{PROBE_RUN}/robot/1/force"


class Pinger(Node):
    """Publishes ``count`` messages, one per ``period_ns``, stamped when due; named as the
    robot whose key it uses, since receivers take a key only from its owner."""

    name = "robot_1"

    def __init__(self, count: int, period_ns: int) -> None:
        super().__init__()
        self.count, self.period_ns = count, period_ns
        self.sent = 0

    def timers(self) -> list[Timer]:
        return [Timer("tx", self.period_ns)]

    def on_timer(self, name: str, now_ns: int) -> list[Out]:
        if self.sent >= self.count:
            return []
        self.sent += 1
        return [(PROBE_KEY, ForceReading(now_ns, self.next_seq(PROBE_KEY), 1, 1.0))]


class Sink(Node):
    """Records ``(seq, delivered_ns - stamp_ns)`` of every delivery."""

    name = "rx"
    checks_order = False  # it measures the link: reordered and duplicated copies count

    def __init__(self, on_first: Any = None) -> None:
        """``on_first(stamp_ns)``: called with the first delivery's stamp (its send time)."""
        super().__init__()
        self.got: list[tuple[int, int]] = []
        self.on_first = on_first

    def subscriptions(self) -> list[str]:
        return [PROBE_KEY]

    def on_message(self, key: str, msg: Any, now_ns: int) -> list[Out]:
        if not self.got and self.on_first is not None:
            self.on_first(msg.stamp_ns)
        self.got.append((msg.seq, now_ns - msg.stamp_ns))
        return []


def links_for(profile: LinkProfile) -> LinksConfig:
    return LinksConfig(profiles={"p": profile}, rules=(LinkRule(Pinger.name, "rx", "**", "p"),))


def run_sim_pair(profile: LinkProfile, count: int = 2000, period_ns: int = 1_000_000,
                 seed: int = 7) -> tuple[Sink, LinkTable]:
    tx, rx = Pinger(count, period_ns), Sink()
    table = LinkTable(links_for(profile), seed)
    SimDriver([tx, rx], table).run_until(count * period_ns + 5_000_000_000)
    return rx, table


def _pinger_process(endpoint: str, count: int, period_ns: int, linger_s: float) -> None:
    from testbed.transport.zenoh import ZenohArgs, ZenohRunner, open_session

    with open_session(ZenohArgs(mode="peer", connect=(endpoint,))) as s:
        time.sleep(0.3)  # connected and the sink's subscription known before sending
        runner = ZenohRunner(Pinger(count, period_ns), s, LinkTable(LinksConfig(), 0), PROBE_RUN)
        threading.Timer(count * period_ns * 1e-9 + linger_s, runner.request_stop).start()
        runner.run(install_signals=False)


def run_zenoh_pair(profile: LinkProfile, count: int = 2000, period_ns: int = 1_000_000,
                   seed: int = 7, during: Any = None) -> tuple[Sink, LinkTable]:
    """Pinger in a spawned process -> sink here, through the Zenoh driver.

    ``during(endpoint)``, if given, runs in a thread once sending starts
    (e.g. a live ``testbed inject`` against the sink's endpoint).
    """
    from testbed.launch import free_port
    from testbed.transport.zenoh import ZenohArgs, ZenohRunner, open_session

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    # no outage before the first send is seen (the epoch far ahead): the child may take
    # seconds to start on a loaded machine
    links = LinkTable(links_for(profile), seed, time.time_ns() + 10**18)

    def first_send(stamp_ns: int) -> None:
        # outages count from the first send, whatever the child took to start (seconds,
        # on a loaded machine); an outage never starts at 0, so the first copy is not in it
        links.epoch_ns = stamp_ns
        for lk in links.links.values():  # the link of that first copy already exists
            lk.epoch_ns = stamp_ns

    rx = Sink(first_send)
    with open_session(ZenohArgs(mode="peer", listen=(endpoint,))) as s:
        runner = ZenohRunner(rx, s, links, PROBE_RUN)
        th = threading.Thread(target=runner.run, kwargs={"install_signals": False})
        th.start()
        ctx = mp.get_context("spawn")
        proc = ctx.Process(target=_pinger_process, args=(endpoint, count, period_ns, 0.2))
        proc.start()
        side = threading.Thread(target=during, args=(endpoint,)) if during else None
        if side:
            side.start()
        proc.join(60 + count * period_ns * 1e-9)
        if side:
            side.join(30)
        wait_s = profile.delay_s + 6 * profile.jitter_s + 0.5
        time.sleep(wait_s)
        runner.request_stop()
        th.join(10)
    return rx, links


def _raw_pinger_process(endpoint: str, count: int, period_ns: int) -> None:
    """Bare zenoh-python: put the send time, paced like the pinger."""
    from testbed.transport.zenoh import ZenohArgs, open_session

    with open_session(ZenohArgs(mode="peer", connect=(endpoint,))) as s:
        pub = s.declare_publisher(PROBE_KEY)
        time.sleep(0.3)
        t = time.perf_counter()
        for _ in range(count):
            pub.put(time.time_ns().to_bytes(8, "little"))
            t += period_ns * 1e-9
            while True:
                left = t - time.perf_counter()
                if left <= 0:
                    break
                time.sleep(min(left, 0.0005))
        time.sleep(0.2)


def run_raw_pair(count: int = 2000, period_ns: int = 1_000_000) -> list[int]:
    """One-way latencies [ns] of bare zenoh put -> callback between two processes."""
    import sys

    from testbed.launch import free_port
    from testbed.transport.zenoh import ZenohArgs, open_session

    sys.setswitchinterval(0.0005)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    lat: list[int] = []
    with open_session(ZenohArgs(mode="peer", listen=(endpoint,))) as s:
        sub = s.declare_subscriber(
            PROBE_KEY, lambda smp: lat.append(time.time_ns() - int.from_bytes(smp.payload.to_bytes(), "little")))
        proc = mp.get_context("spawn").Process(target=_raw_pinger_process,
                                               args=(endpoint, count, period_ns))
        proc.start()
        proc.join(60 + count * period_ns * 1e-9)
        time.sleep(0.2)
        sub.undeclare()
    return lat
