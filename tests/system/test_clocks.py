"""Clock offsets to the routers, measured over real Zenoh on loopback."""

import time

from testbed.clocks import parse_detail
from testbed.launch import free_port
from testbed.transport.zenoh import Router, ZenohArgs, measure_clock_offsets, open_session


def test_a_router_clock_five_seconds_ahead_is_measured_within_half_a_round_trip():
    ep_a, ep_b = f"tcp/127.0.0.1:{free_port()}", f"tcp/127.0.0.1:{free_port()}"
    ahead_ns = 5_000_000_000
    with Router((ep_a,), name="router-a", clock=lambda: time.time_ns() + ahead_ns), \
            Router((ep_b,), connect=(ep_a,), name="router-b"):
        with open_session(ZenohArgs(mode="client", connect=(ep_b,))) as s:
            time.sleep(1.0)
            offsets = {o.reference: o for o in measure_clock_offsets(s)}
    assert set(offsets) == {"router-a", "router-b"}
    a, b = offsets["router-a"], offsets["router-b"]
    assert a.samples == 8 and 0 < a.rtt_ns < 1_000_000_000
    assert abs(a.offset_ns - ahead_ns) <= a.rtt_ns // 2 + 1
    assert abs(b.offset_ns) <= b.rtt_ns // 2 + 1
    assert parse_detail(a.detail()) == a


def test_without_a_router_there_is_no_reference():
    ep = f"tcp/127.0.0.1:{free_port()}"
    with open_session(ZenohArgs(mode="peer", listen=(ep,))) as s:
        assert measure_clock_offsets(s) == []  # (a hang would trip pytest's timeout)
