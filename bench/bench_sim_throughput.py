"""Simulation driver event throughput (issue 2c) and a whole trial's real-time factor."""

from __future__ import annotations

import time

from testbed.impair import LinkProfile, LinkTable
from testbed.launch import run_sim_trial
from testbed.probe import Pinger, Sink, links_for
from testbed.scenario import for_trial, load_scenario
from testbed.sim import SimDriver


def main() -> None:
    n = 200_000
    tx, rx = Pinger(n, 1_000_000), Sink()
    drv = SimDriver([tx, rx], LinkTable(links_for(LinkProfile()), 1))
    t0 = time.perf_counter()
    drv.run_until(n * 1_000_000 + 1)
    dt = time.perf_counter() - t0
    print(f"probe pair (encode + ideal link + decode per message): "
          f"{drv.events_processed / dt:,.0f} events/s ({drv.events_processed} events)")
    tx, rx = Pinger(n, 1_000_000), Sink()
    drv = SimDriver([tx, rx], LinkTable(links_for(LinkProfile(delay_s=0.05, jitter_s=0.01, loss=0.1)), 1))
    t0 = time.perf_counter()
    drv.run_until(n * 1_000_000 + 10**9)
    dt = time.perf_counter() - t0
    print(f"probe pair through an impaired link: {drv.events_processed / dt:,.0f} events/s")
    sc, pose = for_trial(load_scenario("deploy/scenarios/paper.toml"), 0)
    t0 = time.perf_counter()
    res = run_sim_trial(sc, pose, None)
    dt = time.perf_counter() - t0
    print(f"paper trial 1 (all nodes, pymunk, MCAP in memory): {res.sim_s:.1f} s simulated in "
          f"{dt:.2f} s wall = real-time factor {res.sim_s / dt:.1f}")


if __name__ == "__main__":
    main()
