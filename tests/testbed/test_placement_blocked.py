"""Re-planning around a lost robot's body (testbed.placement.replanned_contacts with its lost poses)."""

import math

import pytest

from testbed.placement import contact_poses, push_problem, replanned_contacts
from testbed.scenario import load_scenario

SC = load_scenario("deploy/scenarios/four_lose_one.toml")


@pytest.mark.parametrize("lost", [1, 2])
def test_replanned_contacts_around_keep_the_survivors_off_the_lost_robots_body(lost):
    start = contact_poses(SC)  # robots 1..4 at their optimised contacts
    body = start[lost - 1][0]
    survivors = [i for i in SC.robot_ids if i != lost]
    around = replanned_contacts(SC, survivors, [body])
    blind = replanned_contacts(SC, survivors)

    def gap(planned):
        return min(math.dist(p[:2], body[:2]) for p, _ in planned)

    spacing = push_problem(SC).params.spacing_m
    assert gap(blind) < 0.5 <= spacing - 1e-6 <= gap(around)  # task_start's 2 x 0.25 m rule
