"""The recorder process: every key of a run into one MCAP file.

Subscribes ``tb/<run>/**``; writes each sample with ``log_time`` = its
arrival on the wall clock. Liveliness changes of the nodes become
``process`` events. The open chunk is flushed every ``flush_s`` (1 s), so a
``kill -9`` loses at most that much; ``testbed recover`` repairs the file.
"""

from __future__ import annotations

import argparse
import logging
import os
import platform
import signal
import sys
import threading
import time
from importlib import metadata as importlib_metadata
from typing import Any

from testbed import keys
from testbed.codec import DecodeError, decode, encode, schema_name
from testbed.mcaplog import McapLog
from testbed.messages import LinkDecisions

log = logging.getLogger("recorder")


def run_metadata(scenario_text: str, seed: int, overrides: list[str], runtime: str) -> dict[str, str]:
    md = {"scenario": scenario_text, "seed": str(seed), "overrides": "\n".join(overrides),
          "runtime": runtime}
    for pkg in ("coop-transport-testbed", "eclipse-zenoh", "pymunk", "numpy", "mcap", "msgpack"):
        try:
            md[f"version.{pkg}"] = importlib_metadata.version(pkg)
        except importlib_metadata.PackageNotFoundError:
            md[f"version.{pkg}"] = "unknown"
    if runtime != "sim":  # host facts vary between machines: keep sim logs reproducible
        md["host"] = platform.node()
        md["python"] = sys.version.split()[0]
        md["git_revision"] = _git_revision()
    return md


def _git_revision() -> str:
    import subprocess

    try:
        here = os.path.dirname(os.path.abspath(__file__))
        return subprocess.run(["git", "-C", here, "rev-parse", "HEAD"], capture_output=True,
                              text=True, timeout=5).stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _write(mlog: McapLog, prefix: str, key: str, payload: bytes, t_ns: int, sender: str) -> None:
    """One sample into the log; a node's decision batch into per-link channels."""
    msg = decode(payload)
    if isinstance(msg, LinkDecisions):  # as the simulation driver writes them
        for d in msg.decisions:
            mlog.write(f"{prefix}/link/{d.link}", encode(d), "tb.LinkDecision", d.stamp_ns,
                       d.stamp_ns, d.seq, msg.node)
        return
    mlog.write(key, payload, schema_name(msg), t_ns, msg.stamp_ns, msg.seq, sender)


def record(session: Any, run_id: str, out_path: str, md: dict[str, str],
           stop: threading.Event, flush_s: float = 1.0) -> McapLog:
    """Record until ``stop`` is set; returns the (closed) log for its counters."""
    import queue

    import zenoh

    q: queue.SimpleQueue[tuple[int, str, bytes | None, Any]] = queue.SimpleQueue()

    def on_sample(sample: Any) -> None:
        att = sample.attachment
        sender = att.to_bytes().decode("utf-8", "replace") if att is not None else ""
        q.put((time.time_ns(), str(sample.key_expr), sample.payload.to_bytes(), sender))

    def on_alive(sample: Any) -> None:
        q.put((time.time_ns(), str(sample.key_expr), None, sample.kind == zenoh.SampleKind.PUT))

    prefix = keys.run_prefix(run_id)
    with open(out_path, "wb") as f:
        mlog = McapLog(f, md)
        sub = session.declare_subscriber(keys.everything(run_id), on_sample)
        alive = session.liveliness().declare_subscriber(f"{prefix}/alive/*", on_alive, history=True)
        token = session.liveliness().declare_token(keys.alive(run_id, "recorder"))
        malformed = 0
        next_flush = time.monotonic() + flush_s
        try:
            while not stop.is_set():
                try:
                    t_ns, key, payload, extra = q.get(timeout=0.05)
                except queue.Empty:
                    t_ns = 0
                if t_ns:
                    if payload is None:
                        node = key.rsplit("/", 1)[-1]
                        mlog.event(prefix, "process", f"{node} {'up' if extra else 'lost'}", t_ns,
                                   "recorder")
                    else:
                        try:
                            _write(mlog, prefix, key, payload, t_ns, extra)
                        except DecodeError as exc:
                            malformed += 1
                            if malformed <= 10:
                                log.warning("malformed sample on %s: %s", key, exc)
                            mlog.event(prefix, "malformed", f"{key}: {exc}", t_ns, "recorder")
                if time.monotonic() >= next_flush:
                    mlog.flush()
                    next_flush += flush_s
        finally:
            token.undeclare()
            alive.undeclare()
            sub.undeclare()
            while True:  # what already arrived is kept
                try:
                    t_ns, key, payload, extra = q.get_nowait()
                except queue.Empty:
                    break
                if payload is not None:
                    try:
                        _write(mlog, prefix, key, payload, t_ns, extra)
                    except DecodeError:
                        pass
            mlog.close()
    return mlog


def main(argv: list[str] | None = None) -> int:
    from testbed.scenario import load_scenario
    from testbed.transport.zenoh import add_zenoh_args, open_session, zenoh_args_from

    p = argparse.ArgumentParser(prog="testbed record", description="record a run to MCAP")
    p.add_argument("--run", required=True, help="run id (the key prefix tb/<run>)")
    p.add_argument("--out", required=True)
    p.add_argument("--scenario", default=None, help="scenario file, stored in the metadata")
    p.add_argument("--set", dest="overrides", action="append", default=[])
    p.add_argument("--seed", type=int, default=0)
    add_zenoh_args(p)
    args = p.parse_args(argv)
    logging.basicConfig(level="WARNING", format="%(asctime)s recorder: %(message)s")
    text = ""
    if args.scenario:
        text = load_scenario(args.scenario, args.overrides).text
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    with open_session(zenoh_args_from(args)) as session:
        record(session, args.run, args.out, run_metadata(text, args.seed, args.overrides, "zenoh"),
               stop)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
