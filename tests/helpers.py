"""Shared test harness: a pinger and a sink node, run under either driver."""

from __future__ import annotations

import threading
import time
from typing import Any

from testbed.impair import LinkProfile, LinkRule, LinksConfig, LinkTable
from testbed.messages import ForceReading
from testbed.node import Node, Out, Timer
from testbed.sim import SimDriver

KEY = "tb/conf/robot/1/force"


class Pinger(Node):
    name = "tx"

    def __init__(self, count: int, period_ns: int, padding: int = 0) -> None:
        super().__init__()
        self.count, self.period_ns = count, period_ns
        self.sent = 0

    def timers(self) -> list[Timer]:
        return [Timer("tx", self.period_ns)]

    def on_timer(self, name: str, now_ns: int) -> list[Out]:
        if self.sent >= self.count:
            return []
        self.sent += 1
        return [(KEY, ForceReading(now_ns, self.next_seq(KEY), 1, 1.0))]


class Sink(Node):
    name = "rx"

    def __init__(self) -> None:
        super().__init__()
        self.got: list[tuple[int, int]] = []  # (seq, delay_ns)

    def subscriptions(self) -> list[str]:
        return [KEY]

    def on_message(self, key: str, msg: Any, now_ns: int) -> list[Out]:
        self.got.append((msg.seq, now_ns - msg.stamp_ns))
        return []


def links_for(profile: LinkProfile, seed: int = 7) -> LinksConfig:
    return LinksConfig(profiles={"p": profile}, rules=(LinkRule("tx", "rx", "**", "p"),))


def run_sim(profile: LinkProfile, count: int = 2000, period_ns: int = 1_000_000,
            seed: int = 7) -> tuple[Sink, LinkTable]:
    tx, rx = Pinger(count, period_ns), Sink()
    table = LinkTable(links_for(profile), seed)
    drv = SimDriver([tx, rx], table)
    drv.run_until(count * period_ns + 5_000_000_000)
    return rx, table


class ZenohPair:
    """A router and two ZenohRunners (sender, receiver) in threads of this process."""

    def __init__(self, profile: LinkProfile, count: int = 2000, period_ns: int = 1_000_000,
                 seed: int = 7) -> None:
        self.profile, self.count, self.period_ns, self.seed = profile, count, period_ns, seed

    def run(self, extra_s: float = 1.0, during: Any = None) -> tuple[Sink, LinkTable]:
        from testbed.launch import free_port
        from testbed.transport.zenoh import Router, ZenohArgs, ZenohRunner, open_session

        endpoint = f"tcp/127.0.0.1:{free_port()}"
        tx, rx = Pinger(self.count, self.period_ns), Sink()
        epoch = time.time_ns()
        rx_links = LinkTable(links_for(self.profile), self.seed, epoch)
        tx_links = LinkTable(LinksConfig(), self.seed, epoch)
        client = ZenohArgs(mode="client", connect=(endpoint,))
        with Router((endpoint,)):
            with open_session(client) as s_rx, open_session(client) as s_tx:
                r_rx = ZenohRunner(rx, s_rx, rx_links, "conf")
                th_rx = threading.Thread(target=r_rx.run, kwargs={"install_signals": False})
                th_rx.start()
                time.sleep(0.5)  # subscriber declared and propagated before sending
                rx_links.epoch_ns = time.time_ns()  # outages count from the first send
                r_tx = ZenohRunner(tx, s_tx, tx_links, "conf")
                th_tx = threading.Thread(target=r_tx.run, kwargs={"install_signals": False})
                th_tx.start()
                if during is not None:
                    during(s_tx)
                time.sleep(self.count * self.period_ns * 1e-9 + extra_s)
                r_tx.request_stop()
                r_rx.request_stop()
                th_tx.join(10)
                th_rx.join(10)
        return rx, rx_links
