"""The trial report from an MCAP stream: progress, converged vs settled, deaths, holds, end."""

import io
from pathlib import Path

import pytest

from testbed.analysis import TABLE_HEADER, TrialMetrics, metrics_table, trial_report
from testbed.mcaplog import McapLog
from testbed.messages import BodyState, RunEvent, TruthState
from testbed.scenario import for_trial, parse_scenario, robot_start_poses

TEXT = Path("deploy/scenarios/paper.toml").read_text()
PREFIX = "tb/paper-t0"


def body(name, pose):
    return BodyState(name, pose[0], pose[1], pose[2], 0.0, 0.0, 0.0)


def log(box_x, events, duration_s=100.0):
    """A log whose box sits on the line at x = box_x(t) (robots in formation behind it)."""
    sc = parse_scenario(TEXT)
    buf = io.BytesIO()
    mlog = McapLog(buf, {"scenario": TEXT, "overrides": ""})
    for k in range(int(duration_s * 10) + 1):
        t_ns = k * 100_000_000
        box = (box_x(k / 10), 0.0, 0.0)
        robots = robot_start_poses(sc, box)
        mlog.write_msg(f"{PREFIX}/plant/truth", TruthState(t_ns, k, (
            body("box", box), body("robot_1", robots[0]), body("robot_2", robots[1]))), t_ns)
    for t_s, source, kind, detail in events:
        t_ns = round(t_s * 1e9)
        mlog.write_msg(f"{PREFIX}/events/{source}", RunEvent(t_ns, 0, kind, detail), t_ns)
    mlog.close()
    buf.seek(0)
    return buf


START = [(0.0, "driver", "trial", "start"), (0.0, "controller", "hold", "stale: box"),
         (0.2, "controller", "resume", "")]


def test_a_trial_that_travelled_the_path_is_converged_with_no_holds():
    rep = trial_report(log(lambda t: 1.0 + 0.107 * t, [*START,
                                                      (100.0, "driver", "trial", "end: end of path")]))
    m = rep.metrics
    assert m.settled and m.travelled and m.converged
    assert m.progress_m == pytest.approx(10.7) and m.progress_frac == pytest.approx(10.7 / 11)
    assert m.start_s_m == pytest.approx(1.0) and m.path_length_m == 12.0
    ev = rep.events
    assert ev.end == "end of path" and ev.holds == 0 and ev.held_s == 0.0 and ev.deaths == ()
    assert not rep.stalled


def test_a_box_that_stayed_put_is_settled_but_not_converged():
    rep = trial_report(log(lambda t: 1.0 + 0.002 * t, [
        *START, (6.0, "controller", "hold", "stalled: no progress at 142 N for 5.0 s"),
        (16.0, "controller", "resume", ""),
        (21.0, "controller", "hold", "stalled: no progress at 139 N for 5.0 s (no more retries)"),
        (100.0, "driver", "trial", "end: timeout")]))
    m = rep.metrics
    assert m.settled and not m.converged and not m.travelled
    assert m.progress_m == pytest.approx(0.2) and m.progress_frac < 0.02
    ev = rep.events
    assert ev.holds == 2 and ev.held_s == pytest.approx(10.0 + 79.0)
    assert ev.hold_kinds == ("stalled", "stalled") and ev.held_at_end.startswith("stalled")
    assert rep.stalled and ev.end == "timeout"


def test_deaths_restarts_and_what_follows_the_end():
    rep = trial_report(log(lambda t: 1.0 + 0.107 * t, [
        *START,
        (20.0, "driver", "process", "robot_1 killed (scenario event)"),
        (20.0, "controller", "hold", "peer lost: robot_1"),
        (20.4, "recorder", "process", "robot_1 lost"),
        (32.0, "driver", "process", "robot_1 restarted (scenario event)"),
        (32.1, "controller", "hold", "stale: force_1"),
        (32.5, "controller", "resume", ""),
        (50.0, "launcher", "death", "tracker lost (liveliness)"),
        (100.0, "launcher", "trial", "end: end of path"),
        (100.5, "recorder", "process", "plant lost")]))  # processes stopping after the end
    ev = rep.events
    assert ev.deaths == ("robot_1", "tracker") and ev.back == ("robot_1",)
    assert ev.holds == 1 and ev.held_s == pytest.approx(12.5) and ev.hold_kinds == ("peer lost",)
    assert ev.end == "end of path" and ev.held_at_end == ""


def test_scenario_comes_from_the_log_or_the_caller():
    buf = log(lambda t: 1.0, START, duration_s=5.0)
    sc, _ = for_trial(parse_scenario(TEXT, ['path.segments=[{kind = "line", length_m = 3.0}]']), 0)
    assert trial_report(buf, sc).metrics.path_length_m == 3.0
    buf.seek(0)
    assert trial_report(buf).metrics.path_length_m == 12.0


def test_table_rows_fit_the_header_and_rms_has_no_sign():
    stall = trial_report(log(lambda t: 1.0, [
        *START, (6.0, "controller", "hold", "stalled: no progress at 142 N for 5.0 s"),
        (10.0, "driver", "process", "robot_2 killed (scenario event)"),
        (30.0, "driver", "trial", "end: timeout")], duration_s=30.0))
    bare = TrialMetrics(False, False, *[float("nan")] * 8, 0.0)
    rows = metrics_table([("t1", stall), ("t2", bare)])
    assert all(len(r) == len(TABLE_HEADER) for r in rows)
    col = dict(zip(TABLE_HEADER, rows[1]))
    assert not col["RMS e_CT [m]"].startswith("+") and not col["RMS d err [m]"].startswith("+")
    assert col["mean e_CT [m]"].startswith(("+", "-"))
    assert col["progress [m] (%)"] == "0.0 (0%)"
    assert col["settled"] == "yes" and col["converged"] == "NO"
    assert col["holds (held [s])"] == "1 (24.0): stalled"
    assert col["deaths"] == "robot_2" and col["end"] == "timeout; held: stalled"
    assert rows[0][2] == "0.21" and rows[0][1] == "-0.17"  # the paper's row
    assert dict(zip(TABLE_HEADER, rows[2]))["deaths"] == "—"


def test_metrics_of_a_start_the_built_in_controller_cannot_make_a_formation_of():
    """A scenario for a controller of the user's own may start where the built-in one has
    no formation (robots placed in the world frame, one robot): the metrics still run, the
    object's path metrics with them, d and y_c nan."""
    import math

    from testbed.analysis import OnlineMetrics, d_setpoint
    from testbed.scenario import load_scenario

    world = ['placement.mode="explicit"', 'placement.frame="world"',
             "robot_start=[{x_m = -1.0, y_m = 0.5}, {x_m = -1.0, y_m = -0.5}]"]
    for ov in (world, ["robots=1", 'placement.mode="explicit"', "robot_start=[{x_m = -1.0}]"]):
        sc = load_scenario("deploy/scenarios/paper.toml", ov)
        acc = OnlineMetrics(sc)  # the built-in placement.formation_for refuses these
        assert math.isnan(d_setpoint(sc))
        assert acc.metrics().path_length_m == 12.0
