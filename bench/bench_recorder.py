"""Recorder throughput with zero loss against offered load (issue 6), as a ratio
to the bare mcap writer in the same run; and max-speed replay in msg/s."""

from __future__ import annotations

import io
import multiprocessing as mp
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from testbed.codec import encode
from testbed.launch import free_port
from testbed.mcaplog import McapLog, read_records
from testbed.messages import ForceReading

KEY = "tb/bench/robot/1/force"


def bare_writer(n: int = 100_000) -> float:
    log = McapLog(io.BytesIO())
    payloads = [encode(ForceReading(i, i, 1, 1.0)) for i in range(n)]
    t0 = time.perf_counter()
    for i, p in enumerate(payloads):
        log.write(KEY, p, "tb.ForceReading", i, i, i)
    log.close()
    return n / (time.perf_counter() - t0)


def _publisher(endpoint: str, rate: float, seconds: float) -> None:
    from testbed.transport.zenoh import ZenohArgs, open_session

    with open_session(ZenohArgs(mode="peer", connect=(endpoint,))) as s:
        pub = s.declare_publisher(KEY)
        time.sleep(0.5)
        n = int(rate * seconds)
        t = time.perf_counter()
        batch = max(1, int(rate / 1000))  # 1 ms pacing
        for i in range(0, n, batch):
            for j in range(i, min(n, i + batch)):
                pub.put(encode(ForceReading(time.time_ns(), j, 1, 1.0)), attachment=b"bench")
            t += batch / rate
            while time.perf_counter() < t:
                pass
        time.sleep(0.5)


def recorder_at(rate: float, seconds: float = 3.0) -> tuple[int, int]:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "r.mcap"
        rec = subprocess.Popen([sys.executable, "-m", "testbed.recorder", "--run", "bench", "--out",
                                str(out), "--mode", "peer", "--listen", endpoint])
        time.sleep(1.5)
        p = mp.get_context("spawn").Process(target=_publisher, args=(endpoint, rate, seconds))
        p.start()
        p.join()
        time.sleep(1.0)
        rec.terminate()
        rec.wait(30)
        with open(out, "rb") as f:
            got = sum(1 for r in read_records(f) if r.topic == KEY)
    return int(rate * seconds), got


def replay_speed() -> float:
    from testbed.replay import Player, ReplayOptions
    from testbed.transport.zenoh import ZenohArgs, open_session

    buf = io.BytesIO()
    log = McapLog(buf)
    for i in range(50_000):
        log.write(KEY, encode(ForceReading(i * 1000, i, 1, 1.0)), "tb.ForceReading", i * 1000, i * 1000, i)
    log.close()
    buf.seek(0)
    recs = list(read_records(buf))
    with open_session(ZenohArgs(mode="peer", listen=(f"tcp/127.0.0.1:{free_port()}",))) as s:
        player = Player(s, recs, ReplayOptions(rate=1e9))
        t0 = time.perf_counter()
        n = player.play()
        return n / (time.perf_counter() - t0)


def main() -> None:
    bare = bare_writer()
    print(f"bare mcap writer (our McapLog, zstd chunks): {bare:,.0f} msg/s")
    best = 0.0
    for rate in (5_000, 10_000, 20_000, 30_000, 40_000):
        sent, got = recorder_at(rate)
        lossless = got == sent
        print(f"recorder over Zenoh, offered {rate:>6,} msg/s: recorded {got}/{sent}"
              f" {'(zero loss)' if lossless else '(LOSS)'}")
        if lossless:
            best = rate
    print(f"highest zero-loss offered load: {best:,.0f} msg/s = {best / bare:.2f} of the bare writer")
    print(f"max-speed replay: {replay_speed():,.0f} msg/s published")


if __name__ == "__main__":
    main()
