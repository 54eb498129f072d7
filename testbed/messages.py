"""Every message the system exchanges, as frozen slotted dataclasses.

Frames: ``*_world`` is the fixed floor frame (x east, y north, angles CCW
from +x); ``*_object`` is the box frame {O} of the paper (origin at the box
centre, +x the push direction). Times are integer nanoseconds; ``stamp_ns``
is when the content was true, ``seq`` counts per publisher and key.

The codec in :mod:`testbed.codec` derives encoding and validation from the
type hints below, so a field added here is serialised and checked at once.
"""

from __future__ import annotations

from dataclasses import dataclass

Vec6 = tuple[float, float, float, float, float, float]
XY = tuple[float, float]


@dataclass(frozen=True, slots=True)
class BodyState:
    """Ground-truth planar state of one rigid body, world frame."""

    name: str
    x_m: float
    y_m: float
    heading_rad: float
    vx_mps: float
    vy_mps: float
    omega_radps: float


@dataclass(frozen=True, slots=True)
class TruthState:
    """Plant -> tracker/recorder: ground truth of every body at one instant."""

    stamp_ns: int
    seq: int
    bodies: tuple[BodyState, ...]


@dataclass(frozen=True, slots=True)
class PlateForce:
    """Plant -> robot agent: force perpendicular to a robot's hinged plate.

    ``force_n`` >= 0 pushes the box; ``plate_angle_rad`` is the hinge
    deflection relative to the robot's heading.
    """

    stamp_ns: int
    seq: int
    robot_id: int
    force_n: float
    plate_angle_rad: float
    in_contact: bool


@dataclass(frozen=True, slots=True)
class Odometry:
    """Wheel odometry of one robot (drifts), world-aligned odometry frame."""

    stamp_ns: int
    seq: int
    robot_id: int
    x_m: float
    y_m: float
    heading_rad: float
    v_mps: float
    omega_radps: float


@dataclass(frozen=True, slots=True)
class ForceReading:
    """Robot agent -> controller: the force sensor's reading after its model."""

    stamp_ns: int
    seq: int
    robot_id: int
    force_n: float


@dataclass(frozen=True, slots=True)
class TrackedPose:
    """Tracker -> controller: noisy pose of one body from its UWB tags."""

    stamp_ns: int
    seq: int
    body: str
    x_m: float
    y_m: float
    heading_rad: float
    tags_world_m: tuple[XY, ...]
    tag_offsets_body_m: tuple[XY, ...]


@dataclass(frozen=True, slots=True)
class VelocityCommand:
    """Controller -> robot agent: unicycle command (forward, turn rate)."""

    stamp_ns: int
    seq: int
    robot_id: int
    v_mps: float
    omega_radps: float


@dataclass(frozen=True, slots=True)
class HolonomicCommand:
    """Controller -> robot agent (on-board mode): desired world velocity."""

    stamp_ns: int
    seq: int
    robot_id: int
    vx_world_mps: float
    vy_world_mps: float


@dataclass(frozen=True, slots=True)
class WheelCommand:
    """Robot agent -> plant: left/right wheel surface speed set points."""

    stamp_ns: int
    seq: int
    robot_id: int
    left_mps: float
    right_mps: float


@dataclass(frozen=True, slots=True)
class ControllerStatus:
    """Controller internals, every tick (paper's symbols in the names)."""

    stamp_ns: int
    seq: int
    e_ct_m: float
    theta_p_rad: float
    theta_d_rad: float
    progress_m: float
    path_done: bool
    tau_d: Vec6
    tau_m: Vec6
    c: Vec6
    c_d: Vec6
    cdot_f: Vec6
    cdot_p: Vec6
    selection: Vec6
    box_world: tuple[float, float, float]
    holding: bool
    hold_reason: str
    input_ages_s: tuple[float, ...]


@dataclass(frozen=True, slots=True)
class Heartbeat:
    """Any node -> all: liveness and a wall-clock sample for offset checks."""

    stamp_ns: int
    seq: int
    node: str


@dataclass(frozen=True, slots=True)
class LinkStats:
    """Counters of one directed link's impairment decisions (cumulative)."""

    stamp_ns: int
    seq: int
    link: str
    offered: int
    delivered: int
    dropped_loss: int
    dropped_outage: int
    dropped_queue: int
    duplicated: int
    corrupted: int
    delay_mean_s: float


@dataclass(frozen=True, slots=True)
class LinkDecision:
    """One impairment decision on a message (``msg_seq``) offered to ``link``.

    ``action``: delivered, duplicated (the extra copy), corrupted (a copy with
    a flipped bit), dropped_loss, dropped_outage, dropped_queue. ``order`` is
    the simulation driver's delivery order (ties at equal times), -1 if none.
    """

    stamp_ns: int
    seq: int
    link: str
    key: str
    msg_seq: int
    action: str
    delay_s: float
    order: int


@dataclass(frozen=True, slots=True)
class LinkDecisions:
    """Zenoh runtime, node -> recorder: the node's link decisions since its last batch.

    The recorder unpacks them into the per-link channels the simulation
    driver writes, so logs of both runtimes say what each node received.
    """

    stamp_ns: int
    seq: int
    node: str
    decisions: tuple[LinkDecision, ...]


@dataclass(frozen=True, slots=True)
class JournalEntry:
    """One call the Zenoh driver made into a node, with the time it passed.

    ``kind``: start (``value``: how the node was built, JSON), timer (``name``
    = timer), message (``name`` = key, ``seq`` = the message's seq, -1 for a
    copy altered in flight), peer (``seq`` = 1 alive / 0 lost), param
    (``value`` = TOML value), stop.
    """

    kind: str
    now_ns: int
    name: str
    seq: int
    value: str


@dataclass(frozen=True, slots=True)
class NodeJournal:
    """Zenoh runtime, node -> recorder: a batch of the node's journal, for resim."""

    stamp_ns: int
    seq: int
    node: str
    entries: tuple[JournalEntry, ...]


@dataclass(frozen=True, slots=True)
class ImpairmentUpdate:
    """Admin -> nodes: replace the profile of links matching the patterns.

    ``profile_toml`` is an inline TOML table of :class:`LinkProfile` fields,
    or empty to use the named scenario profile ``profile_name``.
    """

    stamp_ns: int
    seq: int
    sender_pattern: str
    receiver_pattern: str
    key_pattern: str
    profile_name: str
    profile_toml: str


@dataclass(frozen=True, slots=True)
class ParamUpdate:
    """Admin -> nodes: set a live parameter, ``key`` dotted as in ``--set``.

    ``value_toml`` is the TOML text of the value (``0.3``, ``"raw"``). Nodes
    that own the key apply it (e.g. ``tracker.sigma_m``); the rest ignore it.
    """

    stamp_ns: int
    seq: int
    key: str
    value_toml: str


@dataclass(frozen=True, slots=True)
class RunEvent:
    """Trial start/end, injections, process deaths: ``detail`` is free text."""

    stamp_ns: int
    seq: int
    kind: str
    detail: str


# Wire registry: schema name -> (type, version). Bump a version when a type's
# fields change incompatibly; the decoder refuses versions it does not know.
MESSAGE_TYPES: dict[str, tuple[type, int]] = {
    "tb.TruthState": (TruthState, 1),
    "tb.PlateForce": (PlateForce, 1),
    "tb.Odometry": (Odometry, 1),
    "tb.ForceReading": (ForceReading, 1),
    "tb.TrackedPose": (TrackedPose, 1),
    "tb.VelocityCommand": (VelocityCommand, 1),
    "tb.HolonomicCommand": (HolonomicCommand, 1),
    "tb.WheelCommand": (WheelCommand, 1),
    "tb.ControllerStatus": (ControllerStatus, 1),
    "tb.Heartbeat": (Heartbeat, 1),
    "tb.LinkStats": (LinkStats, 1),
    "tb.LinkDecision": (LinkDecision, 1),
    "tb.LinkDecisions": (LinkDecisions, 1),
    "tb.NodeJournal": (NodeJournal, 1),
    "tb.ImpairmentUpdate": (ImpairmentUpdate, 1),
    "tb.RunEvent": (RunEvent, 1),
    "tb.ParamUpdate": (ParamUpdate, 1),
}
NESTED_TYPES: tuple[type, ...] = (BodyState, LinkDecision, JournalEntry)
