"""LinkTable.update narrowed by a key expression must not leak into the pair's other keys.

Issue 11, item 10: one Link is shared by every key of a node pair that resolves to the
same rule pattern, so mutating it in place gave ``.../odom`` the profile meant for
``.../plate``, or not, depending on whether the link had been used before the update.
"""

from __future__ import annotations

import pytest

from testbed.impair import Link, LinkProfile, LinkRule, LinksConfig, LinkTable

PLATE = "tb/r/plant/robot/1/plate"
ODOM = "tb/r/plant/robot/1/odom"
BASE = LinkProfile(delay_s=0.01)
DEAD = LinkProfile(loss=1.0)


def table() -> LinkTable:
    cfg = LinksConfig(profiles={"base": BASE}, rules=(LinkRule("plant", "robot_*", "**", "base"),))
    return LinkTable(cfg, seed=3)


# which keys were sent on before the update: every order must give the same answer
ORDERS = [(), (PLATE,), (ODOM,), (PLATE, ODOM), (ODOM, PLATE)]


@pytest.mark.parametrize("used_before", ORDERS, ids=lambda o: "+".join(k.rsplit("/", 1)[1] for k in o) or "none")
def test_narrowed_update_changes_only_the_narrowed_key(used_before: tuple[str, ...]) -> None:
    t = table()
    before = {k: t.link("plant", "robot_1", k) for k in used_before}
    n = t.update("plant", "robot_1", "tb/*/plant/robot/1/plate", DEAD, "dead")
    assert n == (1 if PLATE in used_before else 0)  # the plate key got a link of its own
    plate, odom = t.link("plant", "robot_1", PLATE), t.link("plant", "robot_1", ODOM)
    assert plate.profile == DEAD
    assert plate.name == "plant->robot_1[tb/*/plant/robot/1/plate]"
    assert odom.profile == BASE
    assert odom.name == "plant->robot_1"
    assert plate is not odom
    if ODOM in before:
        assert before[ODOM] is odom  # the shared link (its state) is kept
    # and what the links do: plate messages all lost, odom ones all delivered
    assert all(plate.submit(i * 1000, PLATE, b"x") == [] for i in range(50))
    assert all(len(odom.submit(i * 1000, ODOM, b"x")) == 1 for i in range(50))


def test_narrowed_update_leaves_the_other_robot_alone() -> None:
    t = table()
    other = t.link("plant", "robot_2", "tb/r/plant/robot/2/plate")
    t.link("plant", "robot_1", PLATE)
    assert t.update("plant", "robot_1", "tb/*/plant/robot/1/plate", DEAD, "dead") == 1
    assert t.link("plant", "robot_2", "tb/r/plant/robot/2/plate") is other
    assert other.profile == BASE


def test_wildcard_update_changes_the_shared_link_in_place() -> None:
    t = table()
    lk = t.link("plant", "robot_1", PLATE)
    t.link("plant", "robot_1", ODOM)
    lk.submit(0, PLATE, b"x")
    assert t.update("plant", "robot_*", "**", DEAD, "dead") == 1  # one link, two keys
    assert t.link("plant", "robot_1", PLATE) is lk
    assert t.link("plant", "robot_1", ODOM) is lk
    assert lk.profile == DEAD
    assert lk.counters.offered == 1  # state kept
    assert t.update("plant", "robot_*", "**", DEAD, "dead") == 0  # nothing new to change


def test_second_narrowed_update_with_the_same_pattern_reuses_its_link() -> None:
    t = table()
    t.link("plant", "robot_1", ODOM)
    t.update("plant", "robot_1", "tb/*/plant/robot/1/plate", DEAD, "dead")
    plate = t.link("plant", "robot_1", PLATE)
    plate.submit(0, PLATE, b"x")
    assert t.update("plant", "robot_1", "tb/*/plant/robot/1/plate", BASE, "back") == 1
    assert t.link("plant", "robot_1", PLATE) is plate
    assert plate.profile == BASE and plate.counters.offered == 1
    assert t.link("plant", "robot_1", ODOM).profile == BASE


def test_wildcard_update_after_a_narrowed_one_covers_every_key() -> None:
    t = table()
    t.link("plant", "robot_1", ODOM)
    t.link("plant", "robot_1", PLATE)
    t.update("plant", "robot_1", "tb/*/plant/robot/1/plate", DEAD, "dead")
    # one link (the pair's shared one) now carries it; the plate key moved back onto it
    assert t.update("plant", "robot_1", "**", BASE.replace(delay_s=0.2), "slow") == 1
    assert t.link("plant", "robot_1", PLATE) is t.link("plant", "robot_1", ODOM)
    assert t.link("plant", "robot_1", PLATE).profile.delay_s == 0.2
    assert t.link("plant", "robot_1", ODOM).profile.delay_s == 0.2


def test_a_live_profile_change_keeps_the_link_s_state() -> None:
    """A change of profile (an ImpairmentUpdate, a scheduled impair event) changes what
    comes next, not what is under way: a FIFO link still delivers in order (the copy sent
    after the change waits for the one sent before it) and its queue survives."""
    lk = Link("a->b", LinkProfile(delay_s=0.5), 1)
    (t1, _), = lk.submit(0, "k", b"1")
    lk.profile = LinkProfile(delay_s=0.01)
    (t2, _), = lk.submit(1_000_000, "k", b"2")
    assert t1 == 500_000_000 and t2 >= t1  # not overtaken
    q = Link("a->b", LinkProfile(rate_bps=8_000.0), 1)  # 1 ms per byte
    first = q.submit(0, "k", b"x" * 100)[0][0]
    q.profile = LinkProfile(rate_bps=8_000.0, delay_s=0.0)
    second = q.submit(0, "k", b"y" * 100)[0][0]
    assert second >= first + 100_000_000  # queued behind the first, as before the change
