from testbed.launch import run_sim_trial
from testbed.resim import resim
from testbed.scenario import for_trial, load_scenario

SHORT = ["run.duration_s=15.0", "links.profiles.radio.jitter_s=0.03", "links.profiles.radio.fifo=false"]


def log(tmp_path):
    sc, pose = for_trial(load_scenario("deploy/scenarios/paper.toml", SHORT), 1)
    out = tmp_path / "t.mcap"
    run_sim_trial(sc, pose, out, SHORT)
    return out.read_bytes()


def test_resim_with_same_config_is_bit_identical(tmp_path):
    data = log(tmp_path)
    for node in ("controller", "robot_1", "tracker"):
        rep = resim(data, node)
        assert rep.inputs > 100 and rep.outputs > 100, node
        assert rep.identical, (node, {k: v for k, v in rep.keys.items() if v.identical != v.compared})


def test_resim_with_changed_gain_reports_where_and_how_much(tmp_path):
    data = log(tmp_path)
    rep = resim(data, "controller", ["controller.path.k_h=160.0"])
    assert not rep.identical
    status = rep.keys["tb/paper-t1/controller/status"]
    assert status.first_diff_s is not None and status.first_diff_s < 5.0
    assert status.max_abs["tau_d[2]"] > 1.0  # the torque demand doubled
    cmd = rep.keys["tb/paper-t1/robot/1/cmd"]
    assert cmd.max_abs.get("v_mps", 0) > 0 or cmd.max_abs.get("omega_radps", 0) > 0


def test_a_marine_log_re_simulates_every_node_bit_for_bit(tmp_path):
    """The boats' loop is a first-class runtime: its controller (WrenchCommand to the
    boats), a boat agent, the tracker and the marine plant each answer a log's recorded
    inputs with the logged outputs, byte for byte."""
    short = ["run.duration_s=15.0"]
    sc, pose = for_trial(load_scenario("deploy/scenarios/marine.toml", short), 0)
    out = tmp_path / "m.mcap"
    run_sim_trial(sc, pose, out, short)
    data = out.read_bytes()
    for node in ("controller", "robot_2", "tracker", "plant"):
        rep = resim(data, node)
        assert rep.inputs > 100 and rep.outputs > 100, node
        assert rep.identical, (node, {k: v for k, v in rep.keys.items() if v.identical != v.compared})
    rep = resim(data, "controller", ["controller.vessel.torque_priority=0.0"])
    assert not rep.identical  # the shares weigh the torque: without it the wrenches differ
    assert rep.keys["tb/marine-t0/robot/1/cmd"].first_diff_s is not None
