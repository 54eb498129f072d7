"""``base = "other.toml"``: a scenario stating only what differs from another."""

from __future__ import annotations

from dataclasses import replace

import pytest

from testbed.config import ConfigError
from testbed.scenario import load_scenario, parse_scenario


def test_a_base_merges_tables_key_by_key_and_replaces_arrays(tmp_path):
    (tmp_path / "b.toml").write_text(
        '[run]\nrun_id = "b"\nseed = 4\n[box]\nmass_kg = 20.0\nwidth_m = 1.6\n'
        '[path]\nsegments = [{ kind = "line", length_m = 12.0 }]\n')
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "c.toml").write_text(
        'base = "../b.toml"\n[box]\nmass_kg = 30.0\n'
        '[path]\nsegments = [{ kind = "line", length_m = 5.0 }]\n')
    sc = load_scenario(tmp_path / "sub" / "c.toml", ["run.seed=9"])
    assert (sc.run.run_id, sc.run.seed, sc.box.mass_kg, sc.box.width_m) == ("b", 9, 30.0, 1.6)
    assert [s.length_m for s in sc.path.segments] == [5.0]  # replaced, not appended
    # the stored text (logs keep it) is the merged document: it needs no base file
    (tmp_path / "b.toml").unlink()
    again = parse_scenario(sc.text, ["run.seed=9"])
    assert again == sc
    assert "base" not in sc.text.split("\n", 1)[1]


def test_a_shipped_scenario_on_the_paper_base_has_the_papers_controller():
    paper = load_scenario("deploy/scenarios/paper.toml")
    three = load_scenario("deploy/scenarios/three_long_box.toml")
    # its own tuned gains (deploy/tune/three_long_box.toml); every other key of the table
    # is the base's: the tables merge, they are not replaced
    ph, th = paper.controller.hybrid, three.controller.hybrid
    assert (th.kp_force, th.kp_pos) != (ph.kp_force, ph.kp_pos)
    assert replace(th, kp_force=ph.kp_force, kp_pos=ph.kp_pos) == ph
    assert replace(three.controller.robot, k_heading=paper.controller.robot.k_heading) \
        == paper.controller.robot
    assert three.robot == paper.robot and three.links == paper.links
    assert (three.robots, three.box.width_m) == (3, 2.4)


def test_a_missing_or_circular_base_fails_at_load_naming_it(tmp_path):
    (tmp_path / "a.toml").write_text('base = "nope.toml"\n')
    with pytest.raises(ConfigError, match=r"base of .*a\.toml .*nope\.toml"):
        load_scenario(tmp_path / "a.toml")
    (tmp_path / "x.toml").write_text('base = "y.toml"\n')
    (tmp_path / "y.toml").write_text('base = "x.toml"\n')
    with pytest.raises(ConfigError, match=r"^base: 'x\.toml' includes itself"):
        load_scenario(tmp_path / "x.toml")
    (tmp_path / "z.toml").write_text("base = 3\n")
    with pytest.raises(ConfigError, match=r"^base: expected the path of a scenario file"):
        load_scenario(tmp_path / "z.toml")
