"""Issue 11, item 6: every number a message carries has a range, declared once
in its field's metadata; decode refuses what is outside it (the full
validators word the error, the generated fast path agrees)."""

from __future__ import annotations

import dataclasses
import math
import re
import typing

import msgpack
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from testbed.bounds import bounds_of
from testbed.codec import _DECODERS, _FAST, DecodeError, _Slow, decode, encode, json_schema
from testbed.messages import (
    MESSAGE_TYPES,
    NESTED_TYPES,
    BodyState,
    Odometry,
    TrackedPose,
    TruthState,
    VelocityCommand,
)
from tests.testbed.codec_strategies import (
    baseline,
    field_types,
    inside,
    numeric_leaves,
    outside_values,
    set_leaf,
)

ALL_TYPES = sorted({*(cls for cls, _ in MESSAGE_TYPES.values()), *NESTED_TYPES},
                   key=lambda c: c.__name__)


def wire_body(msg: object) -> list:
    return msgpack.unpackb(encode(msg))[2]


def packed(name: str, body: object) -> bytes:
    return msgpack.packb([name, MESSAGE_TYPES[name][1], body])


@pytest.mark.parametrize("cls", ALL_TYPES, ids=lambda c: c.__name__)
def test_every_numeric_field_declares_a_finite_range(cls):
    """Walks the dataclasses, so a numeric field added later without a range fails here."""
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        b = bounds_of(f)
        if any(t in (int, float) for t in field_types(tp)):
            assert "ge" in b or "gt" in b, f"{cls.__name__}.{f.name}: no lower bound"
            assert "le" in b or "lt" in b, f"{cls.__name__}.{f.name}: no upper bound"
        for k, v in b.items():
            assert type(v) in (int, float) and math.isfinite(v), f"{cls.__name__}.{f.name}.{k}"
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            assert "max_len" in b, f"{cls.__name__}.{f.name}: no max_len"


LEAVES = [(name, path, idx, kind, b, v)
          for name, (cls, _) in sorted(MESSAGE_TYPES.items())
          for path, idx, kind, b in numeric_leaves(cls)
          for v in outside_values(kind, b)]


def test_the_walk_finds_the_fields_of_the_issue():
    paths = {f"{n}{p}" for n, p, *_ in LEAVES}
    assert {"tb.VelocityCommand.v_mps", "tb.VelocityCommand.stamp_ns", "tb.VelocityCommand.robot_id",
            "tb.TruthState.bodies[0].heading_rad", "tb.TrackedPose.tags_world_m[0][1]",
            "tb.ControllerStatus.tau_d[0]", "tb.NodeJournal.entries[0].now_ns"} <= paths


@pytest.mark.parametrize("name", sorted(MESSAGE_TYPES))
def test_the_baseline_message_is_valid_and_fast(name):
    msg = baseline(MESSAGE_TYPES[name][0])
    assert decode(encode(msg)) == msg
    assert _FAST[name](wire_body(msg)) == msg


@pytest.mark.parametrize("name, path, idx, kind, b, value", LEAVES,
                         ids=[f"{n}{p}={v!r}" for n, p, _, _, _, v in LEAVES])
def test_a_number_outside_its_range_is_refused_naming_the_field(name, path, idx, kind, b, value):
    body = set_leaf(wire_body(baseline(MESSAGE_TYPES[name][0])), idx, value)
    with pytest.raises(DecodeError, match="^" + re.escape(f"{name}{path}: expected ")) as exc:
        decode(packed(name, body))
    if -(2**63) <= value < 2**63:  # inside int64: the range, not the type, refused it
        assert "expected a value" in str(exc.value)
    with pytest.raises(_Slow):
        _FAST[name](body)  # the fast path declines too (decode then asks the validators)


@pytest.mark.parametrize("msg, match", [
    (VelocityCommand(0, 0, 1, 1e308, 0.0),
     r"^tb\.VelocityCommand\.v_mps: expected a value >= -10 and <= 10, got 1e\+308$"),
    (VelocityCommand(0, 0, 1, 0.2, -1e308), r"^tb\.VelocityCommand\.omega_radps: .*<= 50"),
    (VelocityCommand(-1, 0, 1, 0.2, 0.0), r"^tb\.VelocityCommand\.stamp_ns: expected a value >= 0"),
    (VelocityCommand(0, -1, 1, 0.2, 0.0), r"^tb\.VelocityCommand\.seq: expected a value >= 0"),
    (VelocityCommand(0, 0, 0, 0.2, 0.0), r"^tb\.VelocityCommand\.robot_id: .*>= 1 and <= 64, got 0"),
    (Odometry(0, 0, 1, 0.0, 0.0, 1e9, 0.0, 0.0), r"^tb\.Odometry\.heading_rad: "),
    (TruthState(0, 0, (BodyState("box", 0.0, -1e308, 0.0, 0.0, 0.0, 0.0),)),
     r"^tb\.TruthState\.bodies\[0\]\.y_m: expected a value >= -10000"),
])
def test_the_issues_absurd_values_are_refused(msg, match):
    with pytest.raises(DecodeError, match=match):
        decode(encode(msg))  # encoding stays unchecked: the receiver decides


def test_sequence_lengths_are_bounded():
    tags = ((0.0, 0.0),) * 9
    with pytest.raises(DecodeError, match=r"tags_world_m: expected at most 8 items, got 9"):
        decode(encode(TrackedPose(0, 0, "box", 0.0, 0.0, 0.0, tags, tags[:2])))
    ok = TrackedPose(0, 0, "box", 0.0, 0.0, 0.0, tags[:8], tags[:8])
    assert decode(encode(ok)) == ok and _FAST["tb.TrackedPose"](wire_body(ok)) == ok


def _bound_values(b: dict[str, float]) -> list[float]:
    """The inclusive bounds themselves (and the open ones' nearest inside values)."""
    vals = [b[k] for k in ("ge", "le") if k in b]
    if "gt" in b:
        vals.append(math.nextafter(float(b["gt"]), math.inf))
    if "lt" in b:
        vals.append(math.nextafter(float(b["lt"]), -math.inf))
    return vals


@pytest.mark.parametrize("name", sorted(MESSAGE_TYPES))
@settings(max_examples=40)
@given(data=st.data())
def test_values_at_the_bounds_are_accepted_by_the_fast_path(name, data):
    cls = MESSAGE_TYPES[name][0]
    body = wire_body(baseline(cls))
    for _, idx, kind, b in numeric_leaves(cls):
        v = data.draw(st.sampled_from([None, *_bound_values(b)]))
        if v is not None:
            body = set_leaf(body, idx, float(v) if kind is float else int(v))
    want = _DECODERS[name][1](body, name)
    assert _FAST[name](body) == want
    assert decode(packed(name, body)) == want


def _any_number(kind: type, b: dict[str, float]) -> st.SearchStrategy[object]:
    near = [*outside_values(kind, b), *_bound_values(b)]
    return st.one_of(st.sampled_from(near), st.floats(), st.integers(-(2**63), 2**64 - 1),
                     st.floats(min_value=-1e6, max_value=1e6))


@pytest.mark.parametrize("name", sorted(MESSAGE_TYPES))
@settings(max_examples=80)
@given(data=st.data())
def test_fast_and_full_paths_agree_on_numbers_in_and_out_of_range(name, data):
    cls = MESSAGE_TYPES[name][0]
    body = wire_body(baseline(cls))
    for _, idx, kind, b in numeric_leaves(cls):
        if data.draw(st.booleans()):
            body = set_leaf(body, idx, data.draw(_any_number(kind, b)))
    try:
        want = _DECODERS[name][1](body, name)
    except DecodeError:
        want = None
    try:
        got = _FAST[name](body)
    except Exception:
        got = None  # declined: decode() asks the validators
    if got is not None:
        assert want is not None and got == want and type(got) is type(want)
    if want is None:
        with pytest.raises(DecodeError):
            decode(packed(name, body))
    else:
        assert decode(packed(name, body)) == want
        for path, _idx, kind, b in numeric_leaves(cls):  # what is accepted is inside its range
            leaf = want
            for part in re.findall(r"\.(\w+)|\[(\d+)\]", path):
                leaf = getattr(leaf, part[0]) if part[0] else leaf[int(part[1])]
            assert type(leaf) is kind and inside(leaf, b), path


def test_json_schema_carries_the_ranges():
    s = json_schema(VelocityCommand)["properties"]
    assert s["v_mps"] == {"maximum": 10, "minimum": -10, "type": "number"}
    assert s["robot_id"] == {"maximum": 64, "minimum": 1, "type": "integer"}
    tags = json_schema(TrackedPose)["properties"]["tags_world_m"]
    assert tags["maxItems"] == 8 and "minItems" not in tags
    assert tags["items"]["prefixItems"][0]["maximum"] == 1e4
    body = json_schema(TruthState)["properties"]["bodies"]
    assert body["maxItems"] == 66  # 64 robots and a hinged object's two parts
    assert body["items"]["properties"]["x_m"]["minimum"] == -1e4
    for cls in ALL_TYPES:  # sorted keys, so the MCAP schema records stay byte-stable
        props = json_schema(cls)["properties"]
        for p in props.values():
            assert list(p) == sorted(p)
