"""Replay timing (issue 6): median absolute error of delivery time against the
recorded timing, at rate 1 and rate 10, over Zenoh between two sessions."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from testbed.launch import free_port, run_sim_trial
from testbed.replay import Player, ReplayOptions, load, select
from testbed.scenario import for_trial, load_scenario
from testbed.transport.zenoh import Subscriber, ZenohArgs, open_session


def main() -> None:
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "t.mcap"
        sc, pose = for_trial(load_scenario("deploy/scenarios/paper.toml", ["run.duration_s=10.0"]), 0)
        run_sim_trial(sc, pose, out)
        for rate in (1.0, 10.0):
            o = ReplayOptions(rate=rate, exclude=["tb/*/link/**"])
            recs = select(load(str(out)), o)
            ep = f"tcp/127.0.0.1:{free_port()}"
            with open_session(ZenohArgs(mode="peer", listen=(ep,))) as rx, \
                    open_session(ZenohArgs(mode="peer", connect=(ep,))) as tx:
                sub = Subscriber(rx, "tb/paper-t0/**")
                time.sleep(0.5)
                t0 = time.time_ns()
                Player(tx, recs, o).play()
                time.sleep(0.3)
                got = sub.drain()
                sub.close()
            t_log0 = recs[0].log_time_ns
            n = min(len(got), len(recs))
            err = np.array([((got[i][0] - t0) - (recs[i].log_time_ns - t_log0) / rate) * 1e-6
                            for i in range(n)])
            err -= np.median(err)  # constant start-up offset
            print(f"rate {rate:4.1f}: {len(got)}/{len(recs)} messages, median |error| "
                  f"{np.median(np.abs(err)):.3f} ms, p99 |error| {np.percentile(np.abs(err), 99):.3f} ms "
                  f"(goal: median < 1 ms)")


if __name__ == "__main__":
    main()
