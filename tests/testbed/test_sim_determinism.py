import hashlib
import io

from testbed.launch import run_sim_trial
from testbed.mcaplog import read_messages, read_metadata
from testbed.messages import LinkDecision, TruthState
from testbed.scenario import for_trial, load_scenario

SHORT = ["run.duration_s=12.0"]


def trial_bytes(tmp_path, name, seed=None, overrides=SHORT):
    sc, pose = for_trial(load_scenario("deploy/scenarios/paper.toml", overrides), 1, seed)
    out = tmp_path / f"{name}.mcap"
    run_sim_trial(sc, pose, out, overrides)
    return out.read_bytes()


def test_same_scenario_and_seed_give_byte_identical_mcap(tmp_path):
    a = trial_bytes(tmp_path, "a")
    b = trial_bytes(tmp_path, "b")
    assert len(a) > 100_000
    assert hashlib.sha256(a).hexdigest() == hashlib.sha256(b).hexdigest()


def test_a_different_seed_gives_a_different_log(tmp_path):
    assert trial_bytes(tmp_path, "a", seed=1) != trial_bytes(tmp_path, "c", seed=2)


def test_log_holds_metadata_messages_and_link_decisions(tmp_path):
    data = trial_bytes(tmp_path, "a")
    md = read_metadata(io.BytesIO(data))
    assert "[controller.path]" in md["scenario"] and md["seed"] == "2"  # trial 1 = seed + 1
    assert md["overrides"] == SHORT[0]
    kinds = {}
    for rec, msg in read_messages(io.BytesIO(data)):
        kinds.setdefault(type(msg).__name__, 0)
        kinds[type(msg).__name__] += 1
        if isinstance(msg, TruthState):
            assert rec.publish_time_ns == msg.stamp_ns and rec.sequence == msg.seq
    assert kinds["TruthState"] == 12 * 60
    decisions = [m for _, m in read_messages(io.BytesIO(data)) if isinstance(m, LinkDecision)]
    actions = {d.action for d in decisions}
    assert "delivered" in actions and "dropped_loss" in actions  # the radio profile loses 2 %
    radio = [d for d in decisions if d.link.startswith("controller->robot") and d.action == "delivered"]
    assert 0.03 < sum(d.delay_s for d in radio) / len(radio) < 0.05


def test_the_marine_scenario_gives_byte_identical_logs(tmp_path):
    """The boats' loop (bounded-least-squares shares, seeded current, wind and waves, the
    long-range radio's bursts) is as reproducible as the ground's: same scenario and seed,
    same bytes."""
    def run(name):
        sc, pose = for_trial(load_scenario("deploy/scenarios/marine.toml", SHORT), 0)
        out = tmp_path / f"{name}.mcap"
        run_sim_trial(sc, pose, out, SHORT)
        return out.read_bytes()
    a, b = run("a"), run("b")
    assert len(a) > 100_000
    assert hashlib.sha256(a).hexdigest() == hashlib.sha256(b).hexdigest()
