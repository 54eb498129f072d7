"""The task state machine (:mod:`control.task`) as the controller node runs it.

The mission is the scenario's set-point plan: the object's pushable hull in {O} and each
robot's pose at its contact (:func:`testbed.placement.contact_poses`), robot ids in order.
Each tick the node hands over its estimates; this turns them into :class:`control.task.TaskInputs`
(the object frame {O} in the world from the estimated mass centre; a plate reading
``contact_force_n`` or more is in contact; a robot whose liveliness is lost is not alive)
and the machine's events into ``task`` run events. While any robot is not on the hybrid
law (approaching, creeping, re-engaging, backing off) the node drives it with the
machine's unicycle command; when all are, the hybrid law pushes with its force demand
scaled by the machine's ramp.
"""

from __future__ import annotations

from collections.abc import Sequence

from control.task import Mission, TaskInputs, TaskOutput, TaskState, task_start, task_step
from testbed.placement import contact_poses, origin_pose, push_problem
from testbed.scenario import Scenario, TaskConfig
from testbed.shapes import Pose


class TaskRunner:
    """One mission's state machine (``state`` None until the first :meth:`step`)."""

    def __init__(self, sc: Scenario, params: TaskConfig, ids: Sequence[int] | None = None,
                 contacts: Sequence[tuple[Pose, float]] | None = None,
                 obstacles_world: Sequence[tuple[float, float]] = ()) -> None:
        """``ids``/``contacts``: a re-planned mission's robots and their contacts
        (:func:`testbed.placement.replanned_contacts`); ``obstacles_world``: where robots
        left out of it stand (a lost one's body), planned around."""
        self.p = params
        self.ids = tuple(sc.robot_ids if ids is None else ids)
        planned = contact_poses(sc) if contacts is None else contacts
        self.mission = Mission(self.ids, push_problem(sc).obj.vertices_m,
                               tuple(pose for pose, _ in planned))
        self.obstacles = tuple(obstacles_world)
        self.sc = sc
        self.state: TaskState | None = None

    def object_world(self, com_world: Pose) -> Pose:
        """{O}'s pose in the world from the object's estimated mass-centre pose."""
        return origin_pose(self.sc, com_world)

    def step(self, now_s: float, com_world: Pose, robots_world: Sequence[Pose],
             forces_n: Sequence[float], alive: Sequence[bool],
             path_done: bool) -> tuple[TaskOutput, list[str]]:
        """One tick: the machine's output and its events (the start's reason first)."""
        inp = TaskInputs(now_s, self.object_world(com_world), tuple(robots_world),
                         tuple(f >= self.p.contact_force_n for f in forces_n), tuple(alive),
                         path_done)
        events: list[str] = []
        if self.state is None:
            self.state = task_start(self.mission, inp, self.p, self.obstacles)
            events.append(f"START -> {self.state.phase}: {self.state.transition_reason}")
        self.state, out = task_step(self.state, inp, self.p)
        return out, events + list(out.events)

    @property
    def phase(self) -> str:
        return "START" if self.state is None else self.state.phase

    @property
    def reason(self) -> str:
        return "" if self.state is None else self.state.transition_reason
