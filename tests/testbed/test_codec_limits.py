"""Issue 11, item 5 (size part): a byte limit per message type, declared once,
checked before msgpack sees the payload."""

from __future__ import annotations

import json
from pathlib import Path

import msgpack
import pytest

from testbed import codec
from testbed.codec import MAX_MESSAGE_BYTES, DecodeError, decode, encode, max_bytes
from testbed.messages import (
    MAX_BYTES,
    MESSAGE_TYPES,
    BodyState,
    ControllerStatus,
    ForceReading,
    Heartbeat,
    HolonomicCommand,
    ImpairmentUpdate,
    JournalEntry,
    LinkDecision,
    LinkDecisions,
    LinkStats,
    NodeJournal,
    Odometry,
    ParamUpdate,
    PlateForce,
    RunEvent,
    TrackedPose,
    TruthState,
    VelocityCommand,
    WheelCommand,
    WheelTorqueCommand,
    WrenchCommand,
)

T = 1_760_000_000_123_456_789  # a wall-clock stamp (the Zenoh runtime): 9-byte ints
BIG = 2**62  # counters and seqs that have run for a long time
F = 0.123456789  # msgpack packs every float as 8 bytes; the value does not matter
RUN = "paper-sweep-gains-0042"
PAPER = Path("deploy/scenarios/paper.toml").read_text()


def _decisions(n: int) -> tuple[LinkDecision, ...]:
    return tuple(LinkDecision(T, BIG, "controller->robot_10", f"tb/{RUN}/robot_10/cmd", BIG,
                              "dropped_outage", F, BIG) for _ in range(n))


def _entries(n: int) -> tuple[JournalEntry, ...]:
    start = JournalEntry("start", T, "", 0, json.dumps({"origin": {"scenario": PAPER,
                                                                   "overrides": ["a.b=1"] * 20},
                                                        "seq": {f"k{i}": BIG for i in range(20)}}))
    return (start, *(JournalEntry("message", T, f"tb/{RUN}/tracker/pose/robot_10", BIG, "")
                     for _ in range(n - 1)))


# The biggest legitimate instance of every type. Batches: the Zenoh driver flushes
# every 0.1 s; a busy node sees ~2000 decisions or journal entries a second, so 200 a
# batch; here 2000 (a second's worth, e.g. after a stall).
REALISTIC_MAX = {
    "tb.TruthState": TruthState(T, BIG, tuple(BodyState(f"fender_{i:02d}_starboard", F, F, F, F, F, F)
                                              for i in range(21))),
    "tb.PlateForce": PlateForce(T, BIG, 64, F, F, True),
    "tb.WrenchCommand": WrenchCommand(T, BIG, 64, F, F, F),
    "tb.Odometry": Odometry(T, BIG, 64, F, F, F, F, F),
    "tb.ForceReading": ForceReading(T, BIG, 64, F),
    "tb.TrackedPose": TrackedPose(T, BIG, "robot_10_plate", F, F, F, ((F, F),) * 8, ((F, F),) * 8),
    "tb.VelocityCommand": VelocityCommand(T, BIG, 64, F, F),
    "tb.HolonomicCommand": HolonomicCommand(T, BIG, 64, F, F),
    "tb.WheelCommand": WheelCommand(T, BIG, 64, F, F),
    "tb.WheelTorqueCommand": WheelTorqueCommand(T, BIG, 64, F, F),
    "tb.ControllerStatus": ControllerStatus(  # 64 robots: 192-entry cluster vectors
        T, BIG, F, F, F, F, False, *([(F,) * 192] * 7), (F, F, F), True,
        "stale: box,robot_1,robot_2,robot_3,robot_4,force_1,force_2,force_3,force_4" * 3,
        (F,) * 130),
    "tb.Heartbeat": Heartbeat(T, BIG, "robot_10_onboard_computer"),
    "tb.LinkStats": LinkStats(T, BIG, "controller->robot_10", *([BIG] * 7), F),
    "tb.LinkDecision": _decisions(1)[0],
    "tb.LinkDecisions": LinkDecisions(T, BIG, "controller", _decisions(2000)),
    "tb.NodeJournal": NodeJournal(T, BIG, "controller", _entries(2000)),
    "tb.ImpairmentUpdate": ImpairmentUpdate(
        T, BIG, "controller", "robot_*", f"tb/{RUN}/**", "radio",
        "{ delay_s = 0.04, jitter_s = 0.01, distribution = \"pareto\", loss = 0.02, "
        "outages = [" + ", ".join(f"[{i}.0, {i}.5]" for i in range(100)) + "] }"),
    "tb.ParamUpdate": ParamUpdate(T, BIG, "path.waypoints",
                                  "[" + ", ".join(f"[{i}.125, -{i}.5]" for i in range(300)) + "]"),
    "tb.RunEvent": RunEvent(T, BIG, "death", "robot_1 exited with code -9: " + "x" * 2000),
}


def test_every_type_has_one_limit_and_the_largest_is_the_default():
    assert set(MAX_BYTES) == set(MESSAGE_TYPES) == set(REALISTIC_MAX)
    assert MAX_MESSAGE_BYTES == max(MAX_BYTES.values())
    assert all(max_bytes(n) == MAX_BYTES[n] for n in MESSAGE_TYPES)
    assert max_bytes("tb.Unknown") == MAX_MESSAGE_BYTES  # decode refuses the name anyway


@pytest.mark.parametrize("name", sorted(MESSAGE_TYPES))
def test_the_largest_legitimate_message_fits_with_room(name):
    msg = REALISTIC_MAX[name]
    data = encode(msg)
    assert decode(data) == msg  # valid (in every range) ...
    assert 2 * len(data) <= max_bytes(name), f"{name}: {len(data)} B vs {max_bytes(name)} B"


@pytest.fixture
def msgpack_calls(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    calls: list[int] = []
    real = msgpack.unpackb

    def spy(data: bytes, **kw: object) -> object:
        calls.append(len(data))
        return real(data, **kw)

    monkeypatch.setattr(codec.msgpack, "unpackb", spy)
    return calls


@pytest.mark.parametrize("name", sorted(MESSAGE_TYPES))
def test_one_byte_over_the_limit_is_refused_before_msgpack(name, msgpack_calls):
    data = encode(REALISTIC_MAX[name])
    over = data + b"\xc0" * (max_bytes(name) + 1 - len(data))
    with pytest.raises(DecodeError, match=rf"^{name}: {len(over)} bytes, over its limit of "
                                          rf"{max_bytes(name)}"):
        decode(over)
    assert msgpack_calls == []
    with pytest.raises(DecodeError, match="not msgpack"):  # at the limit: msgpack is asked
        decode(over[:-1])
    assert msgpack_calls == [len(over) - 1]


def test_an_explicit_limit_is_checked_first(msgpack_calls):
    data = encode(VelocityCommand(0, 0, 1, 0.1, 0.0))
    with pytest.raises(DecodeError, match=rf"^message: {len(data)} bytes, over the limit of 10$"):
        decode(data, max_bytes=10)
    assert msgpack_calls == []
    assert decode(data, max_bytes=len(data)) == VelocityCommand(0, 0, 1, 0.1, 0.0)


def test_anything_over_the_largest_limit_is_refused_before_msgpack(msgpack_calls):
    with pytest.raises(DecodeError, match="over the limit of"):
        decode(b"\x00" * (MAX_MESSAGE_BYTES + 1))
    with pytest.raises(DecodeError, match="over the limit of"):
        decode(memoryview(b"\x93\xa7tb.Nope" + b"\x00" * MAX_MESSAGE_BYTES))
    assert msgpack_calls == []


def test_an_unusual_encoding_of_the_name_does_not_dodge_its_limit():
    """msgpack-python writes short names as fixstr; another writer may use str8."""
    name = b"tb.Heartbeat"
    body = msgpack.packb(1) + msgpack.packb([0, 0, "n" * 300])
    data = b"\x93\xd9" + bytes([len(name)]) + name + body
    assert msgpack.unpackb(data)[0] == "tb.Heartbeat"
    with pytest.raises(DecodeError, match=r"^tb\.Heartbeat: \d+ bytes, over its limit of 256"):
        decode(data)
