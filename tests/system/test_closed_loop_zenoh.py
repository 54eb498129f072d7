"""Real processes over real Zenoh sessions on loopback (tcp/127.0.0.1, no scouting)."""

import io
import time

import numpy as np
import pytest

from testbed import keys
from testbed.analysis import series_from_truth, truths_from_log
from testbed.clocks import parse_detail
from testbed.codec import decode, encode
from testbed.launch import ZenohSystem, run_zenoh_trial
from testbed.mcaplog import read_messages, read_metadata
from testbed.messages import ControllerStatus, RunEvent, VelocityCommand
from testbed.transport.zenoh import Subscriber

SCENARIO = "deploy/scenarios/paper.toml"
SHORT = ["path.segments=[{kind = \"line\", length_m = 7.0}]", "run.duration_s=70.0"]


@pytest.fixture(scope="module")
def trial(tmp_path_factory):
    out = tmp_path_factory.mktemp("zenoh") / "trial.mcap"
    return run_zenoh_trial(SCENARIO, SHORT, 1, None, out)


def test_box_converges_onto_the_path(trial):
    assert trial.deaths == []
    assert trial.ended == "end of path"
    m = trial.metrics
    assert m.reached and m.converged
    with open(trial.mcap, "rb") as f:
        s = series_from_truth(truths_from_log(f), _scenario())
    settled = s.t_s > m.t_reach_s + 5.0
    assert np.all(np.abs(s.e_ct_m[settled]) < 0.3 + 0.2)  # settles within 0.3 m (+ noise margin)
    assert np.mean(np.abs(s.e_ct_m[settled])) < 0.3
    assert np.all(np.abs(s.d_m - 0.5) < 0.5)


def _scenario():
    from testbed.scenario import for_trial, load_scenario

    return for_trial(load_scenario(SCENARIO, SHORT), 1)[0]


def test_recording_has_every_node_and_the_run_metadata(trial):
    data = trial.mcap.read_bytes()
    md = read_metadata(io.BytesIO(data))
    assert md["runtime"] == "zenoh" and "host" in md and md["seed"] == "2"
    topics = {}
    events = []
    clocks = {}
    for rec, msg in read_messages(io.BytesIO(data)):
        topics[rec.topic] = topics.get(rec.topic, 0) + 1
        if isinstance(msg, RunEvent):
            events.append((msg.kind, msg.detail))
            if msg.kind == "clock":
                clocks[rec.topic.rsplit("/", 1)[-1]] = parse_detail(msg.detail)
    run = "paper-t1"
    for k in [keys.truth(run), keys.status(run), keys.cmd(run, 1), keys.force(run, 2),
              keys.tracked(run, "box"), keys.wheels(run, 1), keys.plate(run, 2)]:
        assert topics.get(k, 0) > 10, k
    assert ("trial", "start") in events
    # every node measured its clock against the router's (one kernel clock here: ~0)
    assert set(clocks) >= {"plant", "tracker", "controller", "robot_1", "robot_2"}, clocks
    assert all(abs(c.offset_ns) <= c.rtt_ns // 2 + 1 for c in clocks.values())
    assert any(kind == "process" and "controller up" in d for kind, d in events)
    # every message published was recorded: count per key == the publisher's own counter
    seqs = {}
    for rec, msg in read_messages(io.BytesIO(data)):
        if rec.topic.startswith(f"tb/{run}/") and "/events/" not in rec.topic:
            seqs.setdefault(rec.topic, []).append(msg.seq)
    for topic, s in seqs.items():
        assert sorted(s) == list(range(max(s) + 1)), topic
    # every impairment decision of every node, per link, as the simulation driver logs them
    cmd_seqs = {m.seq for r, m in read_messages(io.BytesIO(data)) if r.topic == keys.cmd(run, 1)}
    dec = [m for r, m in read_messages(io.BytesIO(data))
           if r.topic == f"tb/{run}/link/controller->robot_1"]
    assert len(dec) > 100
    delivered = [d for d in dec if d.action == "delivered"]
    lost = [d for d in dec if d.action == "dropped_loss"]
    assert {d.msg_seq for d in dec} <= cmd_seqs and all(d.key == keys.cmd(run, 1) for d in dec)
    assert 0 < len(lost) < 0.06 * len(dec)  # radio: 2 % loss
    delays = np.array([d.delay_s for d in delivered])
    assert abs(delays.mean() - 0.04) < 0.004 and 0.007 < delays.std() < 0.013  # 40 +- 10 ms
    assert any(r.topic == f"tb/{run}/link/plant->robot_2" for r, _ in read_messages(io.BytesIO(data)))


def test_watchdog_stops_a_robot_when_commands_stop(tmp_path):
    with ZenohSystem(SCENARIO, [], 0, None, tmp_path) as zs:
        zs.start(["plant", "robot_1", "robot_2"])
        wheels = Subscriber(zs.session, keys.wheels(zs.run_id, 1))
        k = keys.cmd(zs.run_id, 1)
        for i in range(20):  # 2 s of commands at 10 Hz
            zs.session.put(k, encode(VelocityCommand(time.time_ns(), i, 1, 0.2, 0.0)),
                           attachment=b"controller")
            time.sleep(0.1)
        t_last = time.time_ns()
        time.sleep(2.0)
        samples = [(t, decode(p)) for t, _, p, _ in wheels.drain()]
        wheels.close()
    before = [w for t, w in samples if t < t_last]
    assert before and max(w.left_mps for w in before) > 0.15  # it was driving
    watchdog_s, accel = 0.5, 0.3
    moving_after = [t for t, w in samples if t > t_last and w.left_mps > 0.19]
    assert moving_after, "expected it to keep going until the watchdog trips"
    assert (max(moving_after) - t_last) * 1e-9 < watchdog_s + 0.15
    stopped = [t for t, w in samples if t > t_last and w.left_mps == 0.0 and w.right_mps == 0.0]
    assert stopped
    stop_s = (min(stopped) - t_last) * 1e-9
    print(f"watchdog: stop command reached zero {stop_s:.2f} s after the last command")
    assert stop_s < watchdog_s + 0.2 / accel + 0.2


def test_controller_holds_when_the_tracker_is_killed(tmp_path):
    with ZenohSystem(SCENARIO, [], 0, None, tmp_path) as zs:
        status = Subscriber(zs.session, keys.status(zs.run_id))
        zs.start(["plant", "tracker", "robot_1", "robot_2", "controller"])
        time.sleep(6.0)
        before = [decode(p) for _, _, p, _ in status.drain()]
        t_kill = time.time_ns()
        zs.kill("tracker")
        time.sleep(2.0)
        after = [(t, decode(p)) for t, _, p, _ in status.drain()]
        cmds = Subscriber(zs.session, keys.cmd(zs.run_id, 1))
        time.sleep(0.5)
        held_cmds = [decode(p) for _, _, p, _ in cmds.drain()]
        cmds.close()
        zs.procs = [p for p in zs.procs if p.name != "tracker"]
        zs.start(["tracker"])  # it comes back: the controller must resume by itself
        time.sleep(3.0)
        resumed = [decode(p) for _, _, p, _ in status.drain()]
        status.close()
    assert any(not s.holding for s in resumed[-10:]), "the controller did not resume"
    assert any(not s.holding for s in before), "the controller was running before the kill"
    holding = [t for t, s in after if isinstance(s, ControllerStatus) and s.holding]
    assert holding, "the controller never held"
    detect_s = (min(holding) - t_kill) * 1e-9
    print(f"tracker killed: controller held after {detect_s * 1000:.0f} ms")
    assert detect_s < 0.5  # liveliness: well before the 1 s staleness limit
    assert any("tracker" in s.hold_reason for t, s in after if s.holding)
    assert held_cmds and all(c.v_mps == 0.0 and c.omega_radps == 0.0 for c in held_cmds)


@pytest.mark.parametrize("node", ["controller", "robot_1", "tracker", "plant"])
def test_resim_of_a_zenoh_log_is_bit_identical(trial, node):
    from testbed.resim import resim

    rep = resim(trial.mcap.read_bytes(), node)
    assert rep.outputs > 100 and rep.inputs > 10
    bad = {k: d for k, d in rep.keys.items() if d.identical != d.compared or d.missing}
    assert rep.identical, bad


def test_resim_of_a_zenoh_log_reports_a_changed_gain(trial):
    from testbed.resim import resim

    rep = resim(trial.mcap.read_bytes(), "controller", ["controller.path.k_ct=0.5"])
    assert not rep.identical
    cmd = rep.keys[keys.cmd("paper-t1", 1)]
    assert cmd.compared > 100 and cmd.identical < cmd.compared and cmd.first_diff_s is not None
