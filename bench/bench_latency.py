"""Zenoh driver latency between two processes on loopback (issue 2, a and b).

(a) one-way delivery latency through the Zenoh driver (ideal link), median
    and p99, next to bare zenoh-python put -> callback in the same run.
(b) how well an injected delay of 50 ms +- 10 ms (normal) is realised:
    error of the median and p99 against the configured distribution.
"""

from __future__ import annotations

import numpy as np

from testbed.impair import LinkProfile
from testbed.probe import run_raw_pair, run_zenoh_pair

N = 3000


def stats_ms(ns: list[int]) -> tuple[float, float]:
    a = np.array(ns) * 1e-6
    return float(np.median(a)), float(np.percentile(a, 99))


def main() -> None:
    raw_med, raw_p99 = stats_ms(run_raw_pair(N))
    rx, _ = run_zenoh_pair(LinkProfile(), N)
    drv_med, drv_p99 = stats_ms([d for _, d in rx.got])
    print(f"(a) one-way latency, {N} msgs at 1 kHz, two processes, tcp/127.0.0.1 peer-to-peer")
    print(f"    bare zenoh-python put->callback: median {raw_med:.3f} ms  p99 {raw_p99:.3f} ms")
    print(f"    testbed Zenoh driver           : median {drv_med:.3f} ms  p99 {drv_p99:.3f} ms")
    print(f"    ratio driver/raw               : median {drv_med / raw_med:.2f}  p99 {drv_p99 / raw_p99:.2f}")
    rx, _ = run_zenoh_pair(LinkProfile(delay_s=0.05, jitter_s=0.01, fifo=False), N)
    med, p99 = stats_ms([d for _, d in rx.got])
    want_med, want_p99 = 50.0, 50.0 + 2.326 * 10.0
    print("(b) injected delay 50 ms +- 10 ms (normal), as realised end to end")
    print(f"    median {med:.2f} ms (configured {want_med:.2f}, error {med - want_med:+.2f} ms)")
    print(f"    p99    {p99:.2f} ms (configured {want_p99:.2f}, error {p99 - want_p99:+.2f} ms)")


if __name__ == "__main__":
    main()
