"""The off-board controller: estimators + the paper's Fig. 2 at the control rate.

Holds (zero commands, ``holding = true`` in the status) when any input is
older than ``stale_after_s`` or a watched peer's liveliness is lost, and
resumes by itself when fresh data returns. An input's age counts from its
stamp but never from later than its arrival, so it is never negative and a
stamp from a clock running ahead cannot keep data fresh; a message already
older than ``stale_after_s`` when it arrives (a stamp of 0, a clock far
behind) is not used at all. When a lost peer comes back, what it fed is
forgotten: a restarted robot's pose estimator and force reading, every pose
estimator for a restarted tracker.

It also holds when the push stalls (:mod:`control.progress`): pushing at
F_obj or more with no progress for ``stall.window_s``. Then it tries again
after ``stall.backoff_s`` (doubled each time) at most ``stall.retries``
times, and after that stays held for the rest of the run, so a box too heavy
to move is not jolted for the whole trial.

And it holds the push while a robot that has lost the face
(:func:`control.robot_level.contact_step`: no plate force for a while, or
its estimate off the face's end or behind it) backs off to its slot and
drives in again (:func:`control.robot_level.reapproach_velocity`); the other
robots stand still meanwhile. The hold's reason is ``contact lost: robot_<i>
(<why>)``; ``contact`` run events say when each robot lost and re-engaged.
"""

from __future__ import annotations

import dataclasses
from dataclasses import replace
from typing import Any

import numpy as np

from control.architecture import ArchitectureState, architecture_tick, robots_in_object_frame
from control.cluster import SingularConfigurationError
from control.formation import spread_gains
from control.geometry import to_frame
from control.hybrid import HybridState
from control.progress import StallDetector, StallParams
from control.robot_level import (
    ContactState,
    FaceSlot,
    contact_step,
    reapproach_velocity,
    robot_level,
)
from control.setpoints import InfeasiblePushError
from offboard_controller.estimation import BodyEstimator, fuse_contact_heading
from offboard_controller.task_runner import TaskRunner
from testbed import keys
from testbed.config import ConfigError
from testbed.messages import (
    ControllerStatus,
    ForceReading,
    HolonomicCommand,
    Odometry,
    RunEvent,
    TrackedPose,
    VelocityCommand,
    WrenchCommand,
)
from testbed.node import Node, Out, Timer, log, period_ns
from testbed.placement import formation_for, formation_of, origin_pose, replanned_contacts
from testbed.scenario import Scenario, build_path
from testbed.shapes import BODY_NAMES, object_masses, object_pose


def vec(a: Any) -> tuple[float, ...]:
    """A cluster vector (an array, a tuple) as the status's tuple of floats."""
    return tuple(float(v) for v in a)


def input_age_s(now_ns: int, stamp_ns: int, arrival_ns: int) -> float:
    """Age of an input [s]: from its stamp, but at most from its arrival, never < 0.

    A stamp ahead of the receiver's clock (skew, a bad clock) counts as if
    stamped on arrival, so the data still goes stale ``stale_after_s`` after
    it came.

    >>> input_age_s(10_000_000_000, 9_000_000_000, 9_040_000_000)   # stamped 1 s ago
    1.0
    >>> input_age_s(10_000_000_000, 99_000_000_000, 9_500_000_000)  # stamped in the future
    0.5
    """
    return max(0.0, (now_ns - min(stamp_ns, arrival_ns)) * 1e-9)


class ControllerNode(Node):
    name = "controller"

    def __init__(self, sc: Scenario, stall: StallParams | None = None) -> None:
        """``stall``: None = the scenario's ``controller.stall`` (defaults if it has none)."""
        super().__init__()
        self.sc, self.run, self.cfg = sc, sc.run.run_id, sc.controller
        if self.cfg.plate_reach_m == 0.0:  # 0: the robot's own, centre to plate hinge (14a)
            self.cfg = replace(self.cfg, plate_reach_m=sc.robot.length_m / 2 + sc.robot.plate_gap_m)
        self.path = build_path(sc.path)
        # where the robots push (testbed.placement.formation_for); the paper's two on the
        # rear face give the laws' numbers of the two-robot code bit for bit
        self.formation = formation_for(sc)
        self.cluster = self.formation.cluster()
        self.cfg = replace(self.cfg, hybrid=spread_gains(self.cfg.hybrid, sc.robots))
        self.zeros: tuple[float, ...] = (0.0,) * self.cluster.dof  # cluster vectors while held
        self.hybrid6 = sc.controller.hybrid  # the gains as given, spread again on a re-plan
        self.active = list(sc.robot_ids)  # robots in the formation (a lost one leaves it)
        self.dropped: set[str] = set()  # peers whose robot left the formation for good
        self.lost_at: dict[str, int] = {}  # peer -> when its liveliness was lost [ns]
        self.state = HybridState()
        # the object's bodies (a hinged one has two; their mass centre is steered), then robots
        self.masses = object_masses(sc.object_spec)
        self.parts = list(BODY_NAMES[:len(self.masses)])
        self.bodies = [*self.parts, *[f"robot_{i}" for i in sc.robot_ids]]
        self.marine: Any = None  # boats: their model and thrusters (offboard_controller.marine)
        if sc.plant.kind == "marine":
            from offboard_controller.marine import MarineController

            self.marine = MarineController(sc)
        self.est = {b: self._estimator(b) for b in self.bodies}
        self.forces: dict[int, ForceReading] = {}
        # input name ("box", "robot_1", "force_1", ...) -> (stamp_ns, arrival_ns) of the last used
        self.arrived: dict[str, tuple[int, int]] = {}
        self.dropped_old = 0  # messages older than stale_after_s on arrival, not used
        self.dead_peers: set[str] = set()
        self.stall_params: StallParams = (stall if stall is not None
                                          else getattr(self.cfg, "stall", StallParams()))
        self.stall = StallDetector(self.stall_params)
        self.stalls = 0  # stall holds since the push last made progress
        self.stall_reason: str | None = None  # set while a stall hold lasts
        self.stall_retry_ns: int | None = None  # when to push again; None: held for good
        self.t0_ns: int | None = None  # first tick: the detector's time origin
        self.path_done = False
        self.held: str | None = "starting"  # current hold reason, None while running
        self.contact = {i: ContactState() for i in sc.robot_ids}
        self.contact_lost: dict[int, tuple[int, str]] = {}  # re-engaging: since [ns], why
        self.slots = self._slots()
        # the task state machine: robots that start away from the object approach it first
        self.task = (TaskRunner(sc, self.cfg.task)
                     if self.cfg.task.enabled or sc.placement.mode == "scattered" else None)

    def _slots(self) -> dict[int, FaceSlot]:
        """Each robot's pushing position in {O}: plate flat on the rear face at y_c +- d."""
        r, box = self.sc.robot, self.sc.box
        x_push = -(box.length_m / 2 + r.plate_gap_m + r.plate_depth_m + r.length_m / 2)
        y_c, d = self.cfg.c_d[1], self.cfg.c_d[3]
        return {i: FaceSlot(x_push, y_c + (d if k == 0 else -d), box.width_m / 2)
                for k, i in enumerate(self.sc.robot_ids)}

    def subscriptions(self) -> list[str]:
        subs = [keys.tracked(self.run, b) for b in self.bodies]
        for i in self.sc.robot_ids:
            subs += [keys.force(self.run, i), keys.odom(self.run, i)]
        return subs

    def timers(self) -> list[Timer]:
        return [Timer("control", period_ns(self.cfg.rate_hz))]

    def watched_peers(self) -> list[str]:
        return ["tracker", *[f"robot_{i}" for i in self.sc.robot_ids]]

    def _estimator(self, body: str) -> BodyEstimator:
        if self.sc.plant.kind == "marine" and body not in BODY_NAMES:
            from offboard_controller.marine import boat_estimator  # a boat drifts sideways

            return boat_estimator(self.cfg, self.sc.tracker.sigma_m)
        return BodyEstimator(self.cfg.estimator, self.sc.tracker.sigma_m, body in BODY_NAMES)

    def on_peer(self, peer: str, alive: bool, now_ns: int) -> list[Out]:
        if not alive:
            self.dead_peers.add(peer)
            self.lost_at.setdefault(peer, now_ns)
        elif peer in self.dead_peers:  # back after a loss: a new process, its old data is void
            self.dead_peers.discard(peer)
            self.lost_at.pop(peer, None)
            self._forget(peer)
        return []

    def _forget(self, peer: str) -> None:
        """Drop what a restarted peer fed; the stale/ready checks then hold until it sends."""
        if peer == "tracker":
            bodies = list(self.bodies)
        elif peer.startswith("robot_") and peer in self.est:
            bodies = [peer]  # its odometry fed this estimator
            rid = int(peer.removeprefix("robot_"))
            self.forces.pop(rid, None)
            self.arrived.pop(f"force_{rid}", None)
            self.contact[rid] = ContactState()  # a new process: armed again by its first push
            self.contact_lost.pop(rid, None)
        else:
            return
        for b in bodies:
            self.est[b] = self._estimator(b)
            self.arrived.pop(b, None)
        # the integral was built on the old estimates; the progress along the path stands
        self.state = ArchitectureState(progress_m=getattr(self.state, "progress_m", None))

    def on_message(self, key: str, msg: Any, now_ns: int) -> list[Out]:
        if isinstance(msg, TrackedPose):
            name = msg.body if msg.body in self.est else None
        elif isinstance(msg, (ForceReading, Odometry)):
            name = f"robot_{msg.robot_id}" if f"robot_{msg.robot_id}" in self.est else None
        else:
            name = None
        if name is None:
            return []
        if now_ns - msg.stamp_ns > round(self.cfg.stale_after_s * 1e9):
            self.dropped_old += 1  # stale on arrival: using it could only make things older
            if self.dropped_old <= 10 or self.dropped_old % 1000 == 0:
                log.warning("controller: not using #%d, %.3g s old on arrival: %s seq %d",
                            self.dropped_old, (now_ns - msg.stamp_ns) * 1e-9, key, msg.seq)
            return []
        if msg.stamp_ns > now_ns:  # from the future: as if stamped on arrival (estimators too)
            msg = dataclasses.replace(msg, stamp_ns=now_ns)
        if isinstance(msg, TrackedPose):
            self.est[name].on_pose(msg)
            self.arrived[name] = (msg.stamp_ns, now_ns)
        elif isinstance(msg, ForceReading):
            self.forces[msg.robot_id] = msg
            self.arrived[f"force_{msg.robot_id}"] = (msg.stamp_ns, now_ns)
        else:
            self.est[name].on_odometry(msg)
        return []

    def _input_names(self) -> list[str]:
        return [*self.parts, *[f"robot_{i}" for i in self.active],
                *[f"force_{i}" for i in self.active]]

    def _ages(self, now_ns: int) -> list[float]:
        """Per input (bodies, then forces) [s]; inf for one never received."""
        ages = []
        for name in self._input_names():
            a = self.arrived.get(name)
            ages.append(float("inf") if a is None else input_age_s(now_ns, *a))
        return ages

    def _commands(self, now_ns: int, cmds: list[tuple[float, float]], rdot: Any) -> list[Out]:
        out: list[Out] = []
        for idx, i in enumerate(self.active):
            k = keys.cmd(self.run, i)
            if self.marine is not None:  # a hold: boats take wrenches, no thrust is a stop
                out.append((k, WrenchCommand(now_ns, self.next_seq(k), i, 0.0, 0.0, 0.0)))
                continue
            if self.cfg.command == "holonomic":
                out.append((k, HolonomicCommand(now_ns, self.next_seq(k), i,
                                                float(rdot[3 * idx]), float(rdot[3 * idx + 1]))))
            else:
                v, w = cmds[idx]
                out.append((k, VelocityCommand(now_ns, self.next_seq(k), i, v, w)))
        return out

    def _transition(self, now_ns: int, reason: str | None) -> list[Out]:
        """A run event when holding starts or ends (its reason's kind changes)."""
        def kind(r: str | None) -> str | None:
            return r.split(":")[0] if r else None

        if kind(reason) == kind(self.held):
            self.held = reason
            return []
        self.held = reason
        k = keys.events(self.run, self.name)
        ev = RunEvent(now_ns, self.next_seq(k), "hold" if reason else "resume", reason or "")
        return [(k, ev)]

    def _object_velocity(self, now_ns: int) -> tuple[float, float, float]:
        """The object's (vx, vy, omega), mass-weighted over its bodies like its pose
        (:func:`testbed.shapes.object_pose`; one body: its own estimate)."""
        if len(self.parts) == 1:
            return self.est[self.parts[0]].velocity(now_ns)
        vs = [self.est[p].velocity(now_ns) for p in self.parts]
        total = sum(self.masses)
        vx, vy, w = (sum(m * v[k] for m, v in zip(self.masses, vs)) / total for k in range(3))
        return vx, vy, w

    def _done(self) -> bool:
        """What the status reports as ``path_done``: the path law's end, and with the task
        the formation parked clear of the object (the launcher ends the trial on it)."""
        return self.path_done and (self.task is None or self.task.phase == "PARKED")

    def _hold(self, now_ns: int, reason: str, ages: list[float],
              cmds: tuple[list[tuple[float, float]], Any] | None = None,
              event: bool = True) -> list[Out]:
        """Hold the push: zero commands, or ``cmds`` (unicycle, holonomic) while re-engaging
        or while the task drives the robots (``event`` False: a phase of the task, reported
        by its own run events, is no hold)."""
        n = len(self.active)
        self.stall.reset()  # a push interrupted by a hold is a new push afterwards
        # the robots stand still: their plates go slack, which is no loss of the face
        self.contact = {i: replace(c, low_since_s=None) for i, c in self.contact.items()}
        out = self._transition(now_ns, reason) if event else []
        v, rdot = cmds if cmds is not None else ([(0.0, 0.0)] * n, np.zeros(3 * n))
        out += self._commands(now_ns, v, rdot)
        k = keys.status(self.run)
        finite = tuple(min(a, 1e9) for a in ages)
        out.append((k, ControllerStatus(now_ns, self.next_seq(k), 0.0, 0.0, 0.0, 0.0,
                                        self._done(), *(self.zeros,) * 6,
                                        vec(self.cfg.hybrid.selection), (0.0, 0.0, 0.0), True,
                                        reason, finite)))
        return out

    def _stalled(self, now_ns: int, force_n: float, span_s: float) -> str:
        """Latch a stall hold; returns its reason."""
        p = self.stall_params
        self.stalls += 1
        reason = f"stalled: no progress at {force_n:.0f} N for {span_s:.1f} s"
        if self.stalls <= p.retries:
            backoff_s = p.backoff_s * 2.0 ** (self.stalls - 1)
            self.stall_retry_ns = now_ns + round(backoff_s * 1e9)
            reason += f" (retry {self.stalls}/{p.retries} in {backoff_s:.0f} s)"
        else:
            self.stall_retry_ns = None
            reason += " (no more retries)"
        self.stall_reason = reason
        return reason

    def _supervise_stall(self, now_ns: int, progress_m: float, e_ct_m: float, force_n: float,
                         demand_n: float, ages: list[float]) -> list[Out] | None:
        """Feed the stall detector (every push law calls this once per tick): the hold when
        the push has stalled, else None (and real progress re-arms every retry)."""
        w = self.stall.update((now_ns - (self.t0_ns or 0)) * 1e-9, progress_m, e_ct_m, force_n,
                              demand_n)
        if w is not None and w.stalled:
            return self._hold(now_ns, self._stalled(now_ns, w.force_n, w.span_s), ages)
        if w is not None and w.gain_m >= self.stall_params.progress_m:
            self.stalls = 0
        return None

    def _supervise_contact(self, now_ns: int, box: tuple[float, float, float],
                           robots: list[tuple[float, float, float]]) -> list[Out]:
        """Update each robot's contact state; ``contact`` run events for what changed."""
        t_s = (now_ns - (self.t0_ns or 0)) * 1e-9
        r_obj = robots_in_object_frame(robots, box)
        out: list[Out] = []
        k = keys.events(self.run, self.name)
        for idx, i in enumerate(self.active):
            st, ev = contact_step(self.contact[i], t_s, self.forces[i].force_n,
                                  float(r_obj[3 * idx]), float(r_obj[3 * idx + 1]), self.slots[i],
                                  self.cfg.contact)
            self.contact[i] = st
            if ev is None or not (ev.startswith("lost") or ev == "re-engaged"):
                continue
            if ev.startswith("lost"):
                self.contact_lost[i] = (now_ns, ev.removeprefix("lost: "))
                detail = f"robot_{i} lost the face: {self.contact_lost[i][1]}"
            else:
                since, _ = self.contact_lost.pop(i, (now_ns, ""))
                detail = f"robot_{i} re-engaged after {(now_ns - since) * 1e-9:.1f} s"
            log.warning("controller: %s", detail)
            out.append((k, RunEvent(now_ns, self.next_seq(k), "contact", detail)))
        return out

    def _reengage(self, now_ns: int, box: tuple[float, float, float],
                  robots: list[tuple[float, float, float]], ages: list[float]) -> list[Out]:
        """Robots off the face drive back to it; the others stand still."""
        n = len(self.active)
        r_obj = robots_in_object_frame(robots, box)
        ch, sh = np.cos(box[2]), np.sin(box[2])
        cmds: list[tuple[float, float]] = [(0.0, 0.0)] * n
        rdot = np.zeros(3 * n)
        lost = []
        for idx, i in enumerate(self.active):
            st = self.contact[i]
            if st.phase == "engaged":
                continue
            lost.append(f"robot_{i} ({self.contact_lost.get(i, (0, st.phase))[1]})")
            u, w = reapproach_velocity(st, float(r_obj[3 * idx]), float(r_obj[3 * idx + 1]),
                                       self.slots[i], self.cfg.contact)
            vx, vy = float(ch * u - sh * w), float(sh * u + ch * w)
            rdot[3 * idx], rdot[3 * idx + 1] = vx, vy
            # docking squares up to the face: its normal is the heading it turns to, forwards
            # (reversing in, a robot that came round the box's end docked with its back)
            rp = self.cfg.robot if st.phase == "approach" else replace(self.cfg.robot,
                                                                       allow_reverse=False)
            cmds[idx] = robot_level(vx, vy, robots[idx][2], rp)
        reason = "contact lost: " + ", ".join(lost)
        return self._hold(now_ns, reason, ages, (cmds, rdot))

    def _replan(self, now_ns: int) -> list[Out]:
        """Robots lost for ``replan_after_s`` leave the formation for good and the others
        re-plan (:func:`testbed.placement.replanned_contacts`, clear of the stretches of
        the faces the lost robots' bodies block): N >= 3 on optimised or scattered
        contacts, gains given as six (spread again). With the task state machine the
        mission starts over for the survivors (those at the face back off and approach
        their new contacts, round the bodies). Until then, and where it cannot, the loss
        holds the push. A ``formation`` run event says what was planned. The re-plan (a
        branch and bound, ~0.1 s) runs inside this tick: under Zenoh that tick is late.
        The metrics keep the start's formation (testbed.analysis: d and y_c after a
        re-plan are of a cluster that includes the lost robot)."""
        after_ns = self.cfg.replan_after_s * 1e9
        gone = [i for i in self.active if f"robot_{i}" in self.dead_peers
                and f"robot_{i}" not in self.dropped  # (a failed re-plan is not retried)
                and now_ns - self.lost_at.get(f"robot_{i}", now_ns) >= after_ns]
        survivors = [i for i in self.active if i not in gone]
        if (not gone or len(survivors) < 2 or len(self.hybrid6.selection) != 6
                or self.sc.placement.mode not in ("optimised", "scattered")):
            return []
        out_ids = sorted({*gone, *(int(p.removeprefix("robot_")) for p in self.dropped)})
        needed = [*self.parts, *(f"robot_{i}" for i in out_ids)]
        if "tracker" in self.dead_peers or not all(self.est[b].ready() for b in needed):
            return []  # where the bodies are is not known yet: the loss holds until it is
        k = keys.events(self.run, self.name)
        box = object_pose([self.est[p].pose(now_ns) for p in self.parts], self.masses)
        o_world = origin_pose(self.sc, box)  # {O}, the plan's frame
        bodies = [self.est[f"robot_{i}"].pose(now_ns) for i in out_ids]  # still tracked
        # the bodies block contacts only if the survivors must drive back to new ones (the
        # task: the object stands still meanwhile); pushing on, the object leaves them behind
        # and sliding the survivors round a body's stretch would only cost the push
        lost_obj = [to_frame(*b, frame=o_world) for b in bodies] if self.task is not None else []
        try:
            planned = replanned_contacts(self.sc, survivors, lost_obj)
            fm = formation_of(self.sc, planned)
        except (InfeasiblePushError, ConfigError) as exc:
            # no plan: stop for good instead (held; the law does not run again)
            self.active = survivors
            self.dropped.update(f"robot_{i}" for i in gone)
            self.stall_reason, self.stall_retry_ns = f"no formation without them: {exc}", None
            return [(k, RunEvent(now_ns, self.next_seq(k), "formation", self.stall_reason))]
        self.active, self.formation, self.cluster = survivors, fm, fm.cluster()
        self.dropped.update(f"robot_{i}" for i in gone)
        self.cfg = replace(self.cfg, hybrid=spread_gains(self.hybrid6, len(survivors)))
        self.zeros = (0.0,) * self.cluster.dof
        self.state = ArchitectureState(progress_m=getattr(self.state, "progress_m", None))
        if self.task is not None:
            self.task = TaskRunner(self.sc, self.cfg.task, survivors, planned,
                                   [(b[0], b[1]) for b in bodies])
        detail = (f"re-planned for {', '.join(f'robot_{i}' for i in survivors)} without "
                  f"{', '.join(f'robot_{i}' for i in gone)}")
        log.warning("controller: %s", detail)
        return [(k, RunEvent(now_ns, self.next_seq(k), "formation", detail))]

    def on_timer(self, name: str, now_ns: int) -> list[Out]:
        if self.t0_ns is None:
            self.t0_ns = now_ns
        replanned = self._replan(now_ns)
        return replanned + self._tick(now_ns)

    def _tick(self, now_ns: int) -> list[Out]:
        ages = self._ages(now_ns)
        dead = sorted(p for p in self.dead_peers if p not in self.dropped)
        if dead:
            return self._hold(now_ns, "peer lost: " + ",".join(dead), ages)
        stale = [n for n, a in zip(self._input_names(), ages) if a > self.cfg.stale_after_s]
        if stale:
            return self._hold(now_ns, "stale: " + ",".join(stale), ages)
        if not all(self.est[b].ready() for b in (*self.parts, *(f"robot_{i}" for i in self.active))):
            return self._hold(now_ns, "estimators not ready", ages)
        if self.stall_reason is not None:
            if self.stall_retry_ns is None or now_ns < self.stall_retry_ns:
                return self._hold(now_ns, self.stall_reason, ages)
            self.stall_reason, self.stall_retry_ns = None, None  # back-off over: push again
        if self.sc.placement.mode == "paper":  # two robots on one face, robot 1 on the left
            fuse_contact_heading(self.est["box"], [self.est[f"robot_{i}"] for i in self.active],
                                 [self.forces[i].force_n for i in self.active], now_ns)
        box = object_pose([self.est[p].pose(now_ns) for p in self.parts], self.masses)
        robots = [self.est[f"robot_{i}"].pose(now_ns) for i in self.active]
        events: list[Out] = []
        scale = 1.0  # the task's force ramp on the hybrid law's demand
        if self.task is not None:
            t_out, texts = self.task.step((now_ns - (self.t0_ns or 0)) * 1e-9, box, robots,
                                          [self.forces[i].force_n for i in self.active],
                                          [f"robot_{i}" not in self.dead_peers for i in self.active],
                                          self.path_done)
            k = keys.events(self.run, self.name)
            events = [(k, RunEvent(now_ns, self.next_seq(k), "task", t)) for t in texts]
            if t_out.phase == "FAILED":
                return events + self._hold(now_ns, f"task failed: {self.task.reason}", ages)
            if any(r.kind != "hybrid" for r in t_out.robots):  # approach, creep, back off, park
                cmds = [r.command or (0.0, 0.0) for r in t_out.robots]
                return events + self._hold(now_ns, f"task {t_out.phase}: {self.task.reason}",
                                           ages, (cmds, np.zeros(self.cluster.dof)), event=False)
            scale = t_out.force_scale
        elif not self.path_done:
            events = self._supervise_contact(now_ns, box, robots)
            if any(c.phase != "engaged" for c in self.contact.values()):
                return events + self._reengage(now_ns, box, robots, ages)
        forces = np.array([self.forces[i].force_n for i in self.active])
        if self.cfg.kind == "dynamic":  # the model-based controller on torque-driven bases
            from offboard_controller.dynamic import dynamic_tick

            return events + dynamic_tick(self, now_ns, box, robots, forces, ages)
        if self.sc.plant.kind == "marine":  # boats: the cluster law, then each hull's velocity law
            from offboard_controller.marine import marine_tick
            return events + marine_tick(self, now_ns, box, robots, forces, ages)
        try:
            # the controller's table is the laws' parameters (ControllerConfig extends them)
            self.state, out = architecture_tick(self.cluster, self.path, self.cfg, self.state,
                                                box, self._object_velocity(now_ns), robots,
                                                forces, 1.0 / self.cfg.rate_hz, self.formation,
                                                scale)
        except SingularConfigurationError as exc:
            return events + self._hold(now_ns, f"singular: {exc}", ages)
        # with the task the end latches: the disengage that follows must not undo it
        self.path_done = out.path.done or (self.task is not None and self.path_done)
        stalled = self._supervise_stall(now_ns, out.path.progress_m, out.path.e_ct_m,
                                        float(out.tau_m[0]), float(out.tau_d[0]), ages)
        if stalled is not None:
            return events + stalled
        result = events + self._transition(now_ns, None)
        result += self._commands(now_ns, out.commands, out.r_dot_world)
        k = keys.status(self.run)
        result.append((k, ControllerStatus(
            now_ns, self.next_seq(k), out.path.e_ct_m, out.path.theta_p_rad, out.path.theta_d_rad,
            out.path.progress_m, self._done(), vec(out.tau_d), vec(out.tau_m), vec(out.c),
            vec(out.c_d), vec(out.hybrid.cdot_f), vec(out.hybrid.cdot_p),
            vec(self.cfg.hybrid.selection), box, False, "", tuple(ages))))
        return result


def build(sc: Scenario, box_pose: tuple[float, float, float], robot_id: int | None) -> Node:
    return ControllerNode(sc)
