"""kill -9 of the recorder mid-run, then `testbed recover`: a valid file missing at most ~1 s."""

import subprocess
import sys
import time

from testbed import keys
from testbed.launch import ZenohSystem
from testbed.mcaplog import read_records


def test_killed_recorder_is_recoverable(tmp_path):
    out = tmp_path / "rec.mcap"
    with ZenohSystem("deploy/scenarios/paper.toml", [], 0, None, tmp_path) as zs:
        zs.start_recorder(out)
        zs.start(["plant"])
        t0 = time.time_ns()
        time.sleep(4.0)
        zs.kill("recorder")  # SIGKILL
        t_kill = time.time_ns()
    fixed = tmp_path / "fixed.mcap"
    r = subprocess.run([sys.executable, "-m", "testbed.cli", "recover", str(out), str(fixed)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    with open(fixed, "rb") as f:
        recs = [rec for rec in read_records(f) if rec.topic == keys.truth("paper-t0")]
    assert recs, "nothing recovered"
    last = max(rec.log_time_ns for rec in recs)
    lost_s = (t_kill - last) * 1e-9
    print(f"recorder killed: recovered {len(recs)} truth messages, last {lost_s:.2f} s before the kill")
    assert lost_s < 1.3  # flushed every second (+ scheduling slack)
    assert len(recs) > 60 * ((t_kill - t0) * 1e-9 - 2.5)
    # the original, unfinished file has no summary; the fixed one is a complete, indexed MCAP
    from mcap.reader import make_reader

    with open(fixed, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics.message_count >= len(recs)
