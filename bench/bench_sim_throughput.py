"""Simulation driver event throughput (issue 2c) and a whole trial's real-time factor
(issue 14): the paper trial with its MCAP built in memory, without any log (metrics
online), and, in the same run, the trial along the path it took before issue 14 as a
baseline, so the ratio holds on a loaded machine too.

The baseline puts back what issue 14 replaced: msgpack-python packing instead of
msgspec, no msgspec decoding (each message refused by it at once, ~1 % of the run, then
the fast path as before), mcap's own ``Writer.add_message``, a LinkDecision built per
decision, and the metrics re-read from the MCAP after the trial. What it cannot put
back (the driver's leaner loop and checks, the messages' faster construction, the
plant's direct chipmunk step, plate reading, friction caps and wheel updates, the
estimator's leaner filter steps) runs in all three, so the ratio understates the gain. Times are the best of ``--rounds`` (default 2), the three
modes interleaved; "cpu" is the process's CPU time, steadier than wall under load.
``--profile``: where a no-log trial's time goes, by part (cProfile tottime, which
inflates many small calls).
"""

from __future__ import annotations

import argparse
import contextlib
import cProfile
import functools
import io
import pstats
import tempfile
import time
from collections import Counter
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import msgpack

from testbed import codec, mcaplog
from testbed.analysis import metrics, series_from_truth, truths_from_log
from testbed.impair import LinkProfile, LinkTable
from testbed.launch import _TrialSink, run_sim_trial
from testbed.messages import LinkDecision
from testbed.probe import Pinger, Sink, links_for
from testbed.scenario import for_trial, load_scenario
from testbed.sim import SimDriver


def _refuse(data: Any) -> Any:
    raise ValueError("msgspec path off (baseline)")


class _NoFastMessages:
    def __init__(self, *args: Any) -> None:
        raise AttributeError("baseline: mcap's add_message")


def _decision_as_before(self: mcaplog.McapSink, link: str, key: str, action: str,
                        delay_s: float, now_ns: int, msg_seq: int = -1, order: int = -1) -> None:
    if not self.record_decisions:
        return
    topic = f"{self.prefix}/link/{link}"
    self.log.write_msg(topic, LinkDecision(now_ns, self.log.next_seq(topic), link, key, msg_seq,
                                           action, delay_s, order), now_ns, publisher="driver")


@contextlib.contextmanager
def before_issue_14() -> Iterator[None]:
    saved = [(codec, "_PACK"), (codec, "_MS_DECODE"), (mcaplog, "_FastMessages"),
             (mcaplog.McapSink, "on_decision"), (_TrialSink, "_read_back")]
    old = [vars(o)[n] for o, n in saved]  # as stored: a staticmethod stays one
    codec._PACK = functools.partial(msgpack.packb, use_bin_type=True)  # type: ignore[assignment]
    codec._MS_DECODE = _refuse
    mcaplog._FastMessages = _NoFastMessages  # type: ignore[misc,assignment]
    mcaplog.McapSink.on_decision = _decision_as_before  # type: ignore[method-assign]
    _TrialSink._read_back = staticmethod(lambda payload: None)  # type: ignore[method-assign,assignment]
    try:
        yield
    finally:
        for (o, n), v in zip(saved, old):
            setattr(o, n, v)


def probes() -> None:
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--profile", action="store_true")
    a = ap.parse_args()
    probes()
    sc, pose = for_trial(load_scenario("deploy/scenarios/paper.toml"), 0)
    tmp = Path(tempfile.mkdtemp()) / "baseline.mcap"

    def logged() -> float:
        return run_sim_trial(sc, pose, None).sim_s

    def no_log() -> float:
        return run_sim_trial(sc, pose, None, log=False).sim_s

    def baseline() -> float:
        with before_issue_14():
            res = run_sim_trial(sc, pose, tmp)
            metrics(series_from_truth(truths_from_log(io.BytesIO(tmp.read_bytes())), sc), sc)
        return res.sim_s

    modes: dict[str, Callable[[], float]] = {
        "MCAP in memory": logged, "no log, metrics online": no_log,
        "before issue 14: MCAP in memory, metrics re-read": baseline}
    best: dict[str, tuple[float, float, float]] = {}
    for _ in range(a.rounds):
        for name, fn in modes.items():
            w, c = time.perf_counter(), time.process_time()
            sim_s = fn()
            w, c = time.perf_counter() - w, time.process_time() - c
            if name not in best or w < best[name][1]:
                best[name] = (sim_s, w, c)
    for name, (sim_s, w, c) in best.items():
        print(f"paper trial 1 ({name}): {sim_s:.1f} s simulated in {w:.2f} s wall = "
              f"real-time factor {sim_s / w:.1f} (cpu {c:.2f} s: {sim_s / c:.1f})")
    base = best["before issue 14: MCAP in memory, metrics re-read"]
    for name in ("MCAP in memory", "no log, metrics online"):
        print(f"  {name}: {base[1] / best[name][1]:.2f}x the baseline's speed in wall time, "
              f"{base[2] / best[name][2]:.2f}x in cpu time")
    if a.profile:
        profile(no_log)


def profile(fn: Callable[[], float]) -> None:
    """cProfile tottime of one trial, summed by part."""
    pr = cProfile.Profile()
    pr.enable()
    fn()
    pr.disable()
    parts: Counter[str] = Counter()
    stats: dict[Any, Any] = pstats.Stats(pr).stats  # type: ignore[attr-defined]
    for (path, _, name), (_, _, tt, _, _) in stats.items():
        if "site-packages/" in path:
            part = path.split("site-packages/")[1].split("/")[0]
        elif path == "~":
            part = "pymunk (C)" if "chipmunk" in name else "builtins"
        elif "/work/" in path or path.startswith(("/", ".")) and "/lib/python" not in path:
            rel = path.split("/")
            part = "/".join(rel[-2:]) if len(rel) > 1 else path
        else:
            part = "stdlib"
        parts[part] += tt
    total = sum(parts.values())
    print(f"no-log trial under cProfile: {total:.2f} s of tottime, by part:")
    for part, tt in parts.most_common(20):
        print(f"  {tt:6.2f} s {100 * tt / total:5.1f} %  {part}")


if __name__ == "__main__":
    main()
