"""Every message the system exchanges, as frozen slotted dataclasses.

Frames: ``*_world`` is the fixed floor frame (x east, y north, angles CCW
from +x); ``*_object`` is the box frame {O} of the paper (origin at the box
centre, +x the push direction). Times are integer nanoseconds; ``stamp_ns``
is when the content was true, ``seq`` counts per publisher and key.

The codec in :mod:`testbed.codec` derives encoding and validation from the
type hints below, so a field added here is serialised and checked at once.
Every number has a range in its field's metadata (:mod:`testbed.bounds`),
which decode enforces: a field's number keys bound every number inside it (a
scalar, the items of a tuple, the points of a tuple of points); its length
keys bound the outer variable-length tuple. The ranges are physically
generous but finite: they refuse the absurd (1e308, a negative stamp, robot
0), the controller and the agent enforce the tight limits.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from testbed.bounds import LENGTH_KEYS, NUMBER_KEYS

ClusterVec = tuple[float, ...]
"""A cluster-space vector: 3 N entries for N robots (6 for the paper's two)."""
XY = tuple[float, float]

I64_MAX = 2**63 - 1
MAX_ROBOTS = 64  # ids run 1..robots; far more than any cluster here
POS_M = 1e4  # 10 km: any lab floor, or a harbour for the marine plant
ANGLE_RAD = 4 * math.pi  # wrapped angles, with room for an unwrapped initial pose
SPEED_MPS = 10.0  # a Pioneer does 0.7 m/s; vessels and tumbling bodies less than 10
RATE_RADPS = 50.0
FORCE_N = 1e4  # the plate sensor saturates at a few hundred N
DURATION_S = 1e6  # delays, queueing included: far beyond any run
MAX_CLUSTER = 3 * MAX_ROBOTS  # cluster-space entries: 3 per robot
MAX_BATCH = 8192  # entries per driver batch: ~4 s at 2000/s (one is 0.1 s), fits MAX_BYTES


def _range(**b: float) -> dict[str, float]:
    """A field's range, for ``field(metadata=...)``: plain ``field()`` keeps the field
    positional and required, and type checkers see that it has no default."""
    unknown = set(b) - set(NUMBER_KEYS) - set(LENGTH_KEYS)
    if unknown:
        raise TypeError(f"unknown range keys {sorted(unknown)}")
    return b


STAMP = _range(ge=0, le=I64_MAX)  # ns; never negative (MCAP log times are uint64)
COUNT = _range(ge=0, le=I64_MAX)  # seqs and counters
SEQ_OR_NONE = _range(ge=-1, le=I64_MAX)  # -1: none / unknown
ROBOT_ID = _range(ge=1, le=MAX_ROBOTS)
POS = _range(ge=-POS_M, le=POS_M)
ANGLE = _range(ge=-ANGLE_RAD, le=ANGLE_RAD)
SPEED = _range(ge=-SPEED_MPS, le=SPEED_MPS)
RATE = _range(ge=-RATE_RADPS, le=RATE_RADPS)
FORCE = _range(ge=-FORCE_N, le=FORCE_N)
TORQUE = _range(ge=-1e3, le=1e3)  # wheel torques [N m]: a Pioneer's are a few N m
DURATION = _range(ge=0, le=DURATION_S)
CLUSTER_FORCE = _range(ge=-1e5, le=1e5, min_len=6, max_len=MAX_CLUSTER)  # forces [N], torques [N m]
CLUSTER_RATE = _range(ge=-1e3, le=1e3, min_len=6, max_len=MAX_CLUSTER)  # rates [m/s], [rad/s]
CLUSTER_POS = _range(ge=-POS_M, le=POS_M, min_len=6, max_len=MAX_CLUSTER)  # [m], [rad]


@dataclass(frozen=True, slots=True)
class BodyState:
    """Ground-truth planar state of one rigid body, world frame."""

    name: str
    x_m: float = field(metadata=POS)
    y_m: float = field(metadata=POS)
    heading_rad: float = field(metadata=ANGLE)  # the plant wraps pymunk's accumulating angle
    vx_mps: float = field(metadata=SPEED)
    vy_mps: float = field(metadata=SPEED)
    omega_radps: float = field(metadata=RATE)


@dataclass(frozen=True, slots=True)
class TruthState:
    """Plant -> tracker/recorder: ground truth of every body at one instant."""

    stamp_ns: int = field(metadata=STAMP)
    seq: int = field(metadata=COUNT)
    # every robot and the object's two parts; the marine world has ~21
    bodies: tuple[BodyState, ...] = field(metadata=_range(max_len=MAX_ROBOTS + 2))


@dataclass(frozen=True, slots=True)
class PlateForce:
    """Plant -> robot agent: force perpendicular to a robot's hinged plate.

    ``force_n`` >= 0 pushes the box; ``plate_angle_rad`` is the hinge
    deflection relative to the robot's heading.
    """

    stamp_ns: int = field(metadata=STAMP)
    seq: int = field(metadata=COUNT)
    robot_id: int = field(metadata=ROBOT_ID)
    force_n: float = field(metadata=FORCE)
    plate_angle_rad: float = field(metadata=_range(ge=-math.pi, le=math.pi))  # wrapped
    in_contact: bool


@dataclass(frozen=True, slots=True)
class Odometry:
    """Wheel odometry of one robot (drifts), world-aligned odometry frame."""

    stamp_ns: int = field(metadata=STAMP)
    seq: int = field(metadata=COUNT)
    robot_id: int = field(metadata=ROBOT_ID)
    x_m: float = field(metadata=POS)
    y_m: float = field(metadata=POS)
    heading_rad: float = field(metadata=ANGLE)
    v_mps: float = field(metadata=SPEED)
    omega_radps: float = field(metadata=RATE)


@dataclass(frozen=True, slots=True)
class ForceReading:
    """Robot agent -> controller: the force sensor's reading after its model."""

    stamp_ns: int = field(metadata=STAMP)
    seq: int = field(metadata=COUNT)
    robot_id: int = field(metadata=ROBOT_ID)
    force_n: float = field(metadata=FORCE)


@dataclass(frozen=True, slots=True)
class TrackedPose:
    """Tracker -> controller: noisy pose of one body from its UWB tags."""

    stamp_ns: int = field(metadata=STAMP)
    seq: int = field(metadata=COUNT)
    body: str
    x_m: float = field(metadata=POS)
    y_m: float = field(metadata=POS)
    heading_rad: float = field(metadata=ANGLE)
    tags_world_m: tuple[XY, ...] = field(metadata=_range(ge=-POS_M, le=POS_M, max_len=8))
    # up to 8 tags a body; offsets are within the body (a barge: tens of metres)
    tag_offsets_body_m: tuple[XY, ...] = field(metadata=_range(ge=-1e3, le=1e3, max_len=8))


@dataclass(frozen=True, slots=True)
class VelocityCommand:
    """Controller -> robot agent: unicycle command (forward, turn rate)."""

    stamp_ns: int = field(metadata=STAMP)
    seq: int = field(metadata=COUNT)
    robot_id: int = field(metadata=ROBOT_ID)
    v_mps: float = field(metadata=SPEED)
    omega_radps: float = field(metadata=RATE)


@dataclass(frozen=True, slots=True)
class HolonomicCommand:
    """Controller -> robot agent (on-board mode): desired world velocity."""

    stamp_ns: int = field(metadata=STAMP)
    seq: int = field(metadata=COUNT)
    robot_id: int = field(metadata=ROBOT_ID)
    vx_world_mps: float = field(metadata=SPEED)
    vy_world_mps: float = field(metadata=SPEED)


@dataclass(frozen=True, slots=True)
class WheelCommand:
    """Robot agent -> plant: left/right wheel surface speed set points."""

    stamp_ns: int = field(metadata=STAMP)
    seq: int = field(metadata=COUNT)
    robot_id: int = field(metadata=ROBOT_ID)
    left_mps: float = field(metadata=SPEED)
    right_mps: float = field(metadata=SPEED)


@dataclass(frozen=True, slots=True)
class WheelTorqueCommand:
    """Controller -> robot agent, and robot agent -> plant (``robot.command = "torque"``):
    left/right wheel torques [N m], positive driving the robot forward. The agent
    clips them to ``robot.wheel_torque_max_nm`` and holds them until its watchdog."""

    stamp_ns: int = field(metadata=STAMP)
    seq: int = field(metadata=COUNT)
    robot_id: int = field(metadata=ROBOT_ID)
    left_nm: float = field(metadata=TORQUE)
    right_nm: float = field(metadata=TORQUE)


# a boat's thrust [N] and yaw moment [N m]: a model boat has ~2 N, a harbour tug's bollard
# pull is under 1e6 N at a lever of tens of metres
THRUST = _range(ge=-1e6, le=1e6)
THRUST_MOMENT = _range(ge=-1e8, le=1e8)


@dataclass(frozen=True, slots=True)
class WrenchCommand:
    """Controller -> robot agent, and robot agent -> plant (``plant.kind = "marine"``):
    the force and moment a boat's thrusters are to give, body frame at the hull origin
    CO: ``surge_n`` forward, ``sway_n`` to port, ``yaw_nm`` counter-clockwise. The agent
    scales it into what the thrusters can give (direction kept) and holds it until its
    watchdog; the boat's computer allocates it to its thrusters."""

    stamp_ns: int = field(metadata=STAMP)
    seq: int = field(metadata=COUNT)
    robot_id: int = field(metadata=ROBOT_ID)
    surge_n: float = field(metadata=THRUST)
    sway_n: float = field(metadata=THRUST)
    yaw_nm: float = field(metadata=THRUST_MOMENT)


@dataclass(frozen=True, slots=True)
class ControllerStatus:
    """Controller internals, every tick (paper's symbols in the names)."""

    stamp_ns: int = field(metadata=STAMP)
    seq: int = field(metadata=COUNT)
    e_ct_m: float = field(metadata=POS)
    theta_p_rad: float = field(metadata=POS)  # along arcs a path angle may run on unwrapped
    theta_d_rad: float = field(metadata=POS)
    progress_m: float = field(metadata=_range(ge=-1e5, le=1e5))  # a path may wind in the arena
    path_done: bool
    # cluster-space vectors, 3 N entries each (x_c, y_c, theta_c, d, shape..., phi_1..phi_N;
    # control.cluster_n), in the formation's push frame {P} ({O} for the paper's push)
    tau_d: ClusterVec = field(metadata=CLUSTER_FORCE)
    tau_m: ClusterVec = field(metadata=CLUSTER_FORCE)
    c: ClusterVec = field(metadata=CLUSTER_POS)  # cluster pose: positions [m] and angles [rad]
    c_d: ClusterVec = field(metadata=CLUSTER_POS)
    cdot_f: ClusterVec = field(metadata=CLUSTER_RATE)
    cdot_p: ClusterVec = field(metadata=CLUSTER_RATE)
    selection: ClusterVec = field(metadata=_range(ge=0, le=1, min_len=6, max_len=MAX_CLUSTER))
    box_world: tuple[float, float, float] = field(metadata=POS)  # x, y, heading
    holding: bool
    hold_reason: str
    # ages never < 0 (a stamp ahead counts from arrival); an input never seen is 1e9 s old
    input_ages_s: tuple[float, ...] = field(metadata=_range(ge=0, le=1e9, max_len=2 * MAX_ROBOTS + 2))


@dataclass(frozen=True, slots=True)
class Heartbeat:
    """Any node -> all: liveness and a wall-clock sample for offset checks."""

    stamp_ns: int = field(metadata=STAMP)
    seq: int = field(metadata=COUNT)
    node: str


@dataclass(frozen=True, slots=True)
class LinkStats:
    """Counters of one directed link's impairment decisions (cumulative)."""

    stamp_ns: int = field(metadata=STAMP)
    seq: int = field(metadata=COUNT)
    link: str
    offered: int = field(metadata=COUNT)
    delivered: int = field(metadata=COUNT)
    dropped_loss: int = field(metadata=COUNT)
    dropped_outage: int = field(metadata=COUNT)
    dropped_queue: int = field(metadata=COUNT)
    duplicated: int = field(metadata=COUNT)
    corrupted: int = field(metadata=COUNT)
    delay_mean_s: float = field(metadata=DURATION)


@dataclass(frozen=True, slots=True)
class LinkDecision:
    """One impairment decision on a message (``msg_seq``) offered to ``link``.

    ``action``: delivered, duplicated (the extra copy), corrupted (a copy with
    a flipped bit), dropped_loss, dropped_outage, dropped_queue. ``order`` is
    the simulation driver's delivery order (ties at equal times), -1 if none.
    """

    stamp_ns: int = field(metadata=STAMP)
    seq: int = field(metadata=COUNT)
    link: str
    key: str
    msg_seq: int = field(metadata=SEQ_OR_NONE)  # -1: undecodable
    action: str
    delay_s: float = field(metadata=DURATION)
    order: int = field(metadata=SEQ_OR_NONE)  # -1: none


@dataclass(frozen=True, slots=True)
class LinkDecisions:
    """Zenoh runtime, node -> recorder: the node's link decisions since its last batch.

    The recorder unpacks them into the per-link channels the simulation
    driver writes, so logs of both runtimes say what each node received.
    """

    stamp_ns: int = field(metadata=STAMP)
    seq: int = field(metadata=COUNT)
    node: str
    decisions: tuple[LinkDecision, ...] = field(metadata=_range(max_len=MAX_BATCH))


@dataclass(frozen=True, slots=True)
class JournalEntry:
    """One call the Zenoh driver made into a node, with the time it passed.

    ``kind``: start (``value``: how the node was built, JSON), timer (``name``
    = timer), message (``name`` = key, ``seq`` = the message's seq, -1 for a
    copy altered in flight), peer (``seq`` = 1 alive / 0 lost), param
    (``value`` = TOML value), stop.
    """

    kind: str
    now_ns: int = field(metadata=STAMP)
    name: str
    seq: int = field(metadata=SEQ_OR_NONE)  # -1: a copy altered in flight
    value: str


@dataclass(frozen=True, slots=True)
class NodeJournal:
    """Zenoh runtime, node -> recorder: a batch of the node's journal, for resim."""

    stamp_ns: int = field(metadata=STAMP)
    seq: int = field(metadata=COUNT)
    node: str
    entries: tuple[JournalEntry, ...] = field(metadata=_range(max_len=MAX_BATCH))


@dataclass(frozen=True, slots=True)
class ImpairmentUpdate:
    """Admin -> nodes: replace the profile of links matching the patterns.

    ``profile_toml`` is an inline TOML table of :class:`LinkProfile` fields,
    or empty to use the named scenario profile ``profile_name``.
    """

    stamp_ns: int = field(metadata=STAMP)
    seq: int = field(metadata=COUNT)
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

    stamp_ns: int = field(metadata=STAMP)
    seq: int = field(metadata=COUNT)
    key: str
    value_toml: str


@dataclass(frozen=True, slots=True)
class RunEvent:
    """Trial start/end, injections, process deaths: ``detail`` is free text."""

    stamp_ns: int = field(metadata=STAMP)
    seq: int = field(metadata=COUNT)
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
    "tb.WheelTorqueCommand": (WheelTorqueCommand, 1),
    "tb.WrenchCommand": (WrenchCommand, 1),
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

KiB = 1024
# Largest encoded size [bytes] a receiver accepts, per type, checked before parsing
# (testbed.codec.max_bytes). Each is >= 2x the biggest legitimate instance
# (tests/testbed/test_codec_limits.py builds them): ~50 B commands and readings,
# a 21-body truth ~1.5 kB, a status ~0.8 kB; batches of the Zenoh driver (0.1 s
# of a node's traffic, ~200 entries of ~100 B) may grow after a stall.
MAX_BYTES: dict[str, int] = {
    "tb.TruthState": 8 * KiB,
    "tb.PlateForce": 256,
    "tb.Odometry": 256,
    "tb.ForceReading": 256,
    "tb.TrackedPose": 1 * KiB,
    "tb.VelocityCommand": 256,
    "tb.HolonomicCommand": 256,
    "tb.WheelCommand": 256,
    "tb.WheelTorqueCommand": 256,
    "tb.WrenchCommand": 256,
    "tb.ControllerStatus": 32 * KiB,  # 7 cluster vectors of 3 x 64 robots: ~13.6 kB
    "tb.Heartbeat": 256,
    "tb.LinkStats": 512,
    "tb.LinkDecision": 512,
    "tb.LinkDecisions": 1024 * KiB,
    "tb.NodeJournal": 1024 * KiB,  # the start entry carries the scenario's TOML
    "tb.ImpairmentUpdate": 16 * KiB,
    "tb.RunEvent": 16 * KiB,
    "tb.ParamUpdate": 16 * KiB,
}


def _set_slots_init(cls: type) -> None:
    """Give a frozen slotted message type an ``__init__`` that stores each field through
    its slot's descriptor. The dataclass's own goes through ``object.__setattr__`` per
    field (it must get past the frozen ``__setattr__``), about twice as slow, and a
    message is built for every publish and every decode. Same parameters, same stored
    values; a type with defaults, non-init fields or ``__post_init__`` keeps its own."""
    fields = dataclasses.fields(cls)
    if hasattr(cls, "__post_init__") or any(
            f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING
            or not f.init for f in fields):
        return
    names = [f.name for f in fields]
    env = {f"_set_{n}": cls.__dict__[n].__set__ for n in names}
    body = "".join(f"    _set_{n}(self, {n})\n" for n in names) or "    pass\n"
    exec(f"def __init__(self, {', '.join(names)}):\n{body}", env)  # noqa: S102 - field names only
    init = env["__init__"]
    init.__qualname__ = f"{cls.__qualname__}.__init__"
    cls.__init__ = init  # type: ignore[misc]


for _cls in (*(c for c, _ in MESSAGE_TYPES.values()), *NESTED_TYPES):
    _set_slots_init(_cls)
