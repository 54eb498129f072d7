"""Clock offsets across hosts, measured the way NTP does it.

Latency across hosts compares a sender's ``stamp_ns`` with the receiver's
clock, so each process measures its offset to the routers' clocks when it
starts (every router answers ``tb/clock/<router>`` with its wall clock) and
records it as a ``clock`` run event. From a request sent at ``t0``, answered
with the router's time ``t1`` and received at ``t2``: offset = t1 - (t0 + t2)/2,
uncertain by at most half the round trip; the sample with the shortest round
trip is kept.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class ClockOffset:
    reference: str
    offset_ns: int  # reference clock minus ours
    rtt_ns: int  # the offset is exact to within rtt_ns / 2
    samples: int

    def detail(self) -> str:
        return f"ref={self.reference} offset_ns={self.offset_ns} rtt_ns={self.rtt_ns} n={self.samples}"


def offset_from_samples(reference: str, samples: list[tuple[int, int, int]]) -> ClockOffset:
    """``(t0, t1, t2)`` exchanges -> the offset of the shortest round trip.

    >>> offset_from_samples("r", [(0, 5_000_100, 400), (1000, 5_001_060, 1100)])
    ClockOffset(reference='r', offset_ns=5000010, rtt_ns=100, samples=2)
    """
    if not samples:
        raise ValueError("offset_from_samples: no samples")
    t0, t1, t2 = min(samples, key=lambda s: s[2] - s[0])
    return ClockOffset(reference, t1 - (t0 + t2) // 2, t2 - t0, len(samples))


def parse_detail(detail: str) -> ClockOffset:
    """The inverse of :meth:`ClockOffset.detail` (for logs).

    >>> parse_detail("ref=router-a offset_ns=-12 rtt_ns=300 n=8").offset_ns
    -12
    """
    f = dict(kv.split("=", 1) for kv in detail.split())
    return ClockOffset(f["ref"], int(f["offset_ns"]), int(f["rtt_ns"]), int(f["n"]))
