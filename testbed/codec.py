"""One msgpack codec for every message type, validated at decode time.

Wire form: ``[schema_name, version, [field values in declaration order]]``;
nested dataclasses are arrays too. Positional arrays keep messages small and
make the byte form a pure function of the message (determinism).

:func:`decode` raises :class:`DecodeError` and nothing else, whatever the
bytes: a receiver counts and logs it and carries on.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Callable
from typing import Any

import msgpack

from testbed.messages import MESSAGE_TYPES

MAX_SEQUENCE_LEN = 100_000
MAX_STR_LEN = 65_536
_INT64 = 2**63


class DecodeError(ValueError):
    """Bytes that are not a valid, known, well-formed message."""


Validator = Callable[[Any, str], Any]


def _fail(path: str, expected: str, got: Any) -> typing.NoReturn:
    raise DecodeError(f"{path}: expected {expected}, got {type(got).__name__} {got!r:.60}")


def _v_float(v: Any, path: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        _fail(path, "a finite number", v)
    f = float(v)
    if not math.isfinite(f):
        _fail(path, "a finite number", v)
    return f


def _v_int(v: Any, path: str) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or not -_INT64 <= v < _INT64:
        _fail(path, "a 64-bit integer", v)
    return int(v)


def _v_bool(v: Any, path: str) -> bool:
    if not isinstance(v, bool):
        _fail(path, "a boolean", v)
    return v


def _v_str(v: Any, path: str) -> str:
    if not isinstance(v, str) or len(v) > MAX_STR_LEN:
        _fail(path, f"a string of at most {MAX_STR_LEN} chars", v)
    return v


def _validator(tp: Any) -> Validator:
    if tp is float:
        return _v_float
    if tp is int:
        return _v_int
    if tp is bool:
        return _v_bool
    if tp is str:
        return _v_str
    if dataclasses.is_dataclass(tp):
        return _struct_validator(tp)  # type: ignore[arg-type]
    if typing.get_origin(tp) is tuple:
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            item = _validator(args[0])

            def v_seq(v: Any, path: str) -> tuple[Any, ...]:
                if not isinstance(v, (list, tuple)) or len(v) > MAX_SEQUENCE_LEN:
                    _fail(path, "an array", v)
                return tuple(item(x, f"{path}[{i}]") for i, x in enumerate(v))

            return v_seq
        items = [_validator(a) for a in args]

        def v_fixed(v: Any, path: str) -> tuple[Any, ...]:
            if not isinstance(v, (list, tuple)) or len(v) != len(items):
                _fail(path, f"an array of length {len(items)}", v)
            return tuple(f(x, f"{path}[{i}]") for i, (f, x) in enumerate(zip(items, v)))

        return v_fixed
    raise TypeError(f"codec does not support field type {tp!r}")


def _struct_validator(cls: type) -> Validator:
    hints = typing.get_type_hints(cls)
    fields = [(f.name, _validator(hints[f.name])) for f in dataclasses.fields(cls)]

    def v_struct(v: Any, path: str) -> Any:
        if not isinstance(v, (list, tuple)) or len(v) != len(fields):
            _fail(path, f"an array of {len(fields)} fields of {cls.__name__}", v)
        return cls(*(f(x, f"{path}.{name}") for (name, f), x in zip(fields, v)))

    return v_struct


def _to_wire(v: Any) -> Any:
    if dataclasses.is_dataclass(v):
        return [_to_wire(getattr(v, f.name)) for f in dataclasses.fields(v)]
    if isinstance(v, tuple):
        return [_to_wire(x) for x in v]
    return v


# The fast path: exact msgpack types, no error paths built. It accepts a subset
# of what the validators above accept; anything else (including every error)
# goes to them, so they alone decide what is valid and word each error.
FastCheck = Callable[[Any], Any]


class _Slow(Exception):
    """Not handled by the fast path."""


def _f_float(v: Any) -> float:
    if type(v) is float:
        if v - v == 0.0:  # finite (inf - inf and nan - nan are nan)
            return v
        raise _Slow
    if type(v) is int and -_INT64 <= v < _INT64:
        return float(v)
    raise _Slow


def _f_int(v: Any) -> int:
    if type(v) is int and -_INT64 <= v < _INT64:
        return v
    raise _Slow


def _f_bool(v: Any) -> bool:
    if type(v) is bool:
        return v
    raise _Slow


def _f_str(v: Any) -> str:
    if type(v) is str and len(v) <= MAX_STR_LEN:
        return v
    raise _Slow


def _fast(tp: Any) -> FastCheck:
    scalar = {float: _f_float, int: _f_int, bool: _f_bool, str: _f_str}.get(tp)
    if scalar is not None:
        return scalar
    if dataclasses.is_dataclass(tp):
        return _fast_struct(tp)  # type: ignore[arg-type]
    args = typing.get_args(tp)
    if len(args) == 2 and args[1] is Ellipsis:
        item = _fast(args[0])

        def f_seq(v: Any) -> tuple[Any, ...]:
            if type(v) is not list or len(v) > MAX_SEQUENCE_LEN:
                raise _Slow
            return tuple([item(x) for x in v])

        return f_seq
    items = [_fast(a) for a in args]
    m = len(items)

    def f_fixed(v: Any) -> tuple[Any, ...]:
        if type(v) is not list or len(v) != m:
            raise _Slow
        return tuple([c(x) for c, x in zip(items, v)])

    return f_fixed


# Per struct, generated code with the scalar checks inline (one call per message
# instead of one per field: decoding is on every receiver's latency path).
_INLINE = {
    int: "if type({a}) is not int or not -B <= {a} < B: raise Slow",
    bool: "if type({a}) is not bool: raise Slow",
    str: "if type({a}) is not str or len({a}) > S: raise Slow",
    float: ("if type({a}) is float:\n        if {a} - {a} != 0.0: raise Slow\n"
            "    elif type({a}) is int and -B <= {a} < B: {a} = float({a})\n    else: raise Slow"),
}


def _fast_struct(cls: type) -> FastCheck:
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    env: dict[str, Any] = {"Slow": _Slow, "B": _INT64, "S": MAX_STR_LEN, "cls": cls}
    args = [f"a{i}" for i in range(len(names))]
    lines = ["def f_struct(v):",
             f"    if type(v) is not list or len(v) != {len(names)}: raise Slow",
             f"    {', '.join(args)}{',' if len(args) == 1 else ''} = v"]
    for a, n in zip(args, names):
        tp = hints[n]
        if tp in _INLINE:
            lines.append("    " + _INLINE[tp].format(a=a))
        else:
            env[f"check_{a}"] = _fast(tp)
            lines.append(f"    {a} = check_{a}({a})")
    lines.append(f"    return cls({', '.join(args)})")
    exec("\n".join(lines), env)  # noqa: S102 - source built above from field types only
    return env["f_struct"]  # type: ignore[no-any-return]


_DECODERS: dict[str, tuple[int, Validator]] = {
    name: (version, _struct_validator(cls)) for name, (cls, version) in MESSAGE_TYPES.items()
}
_FAST: dict[str, FastCheck] = {name: _fast(cls) for name, (cls, _) in MESSAGE_TYPES.items()}
_NAMES: dict[type, str] = {cls: name for name, (cls, _) in MESSAGE_TYPES.items()}


def schema_name(msg_or_type: Any) -> str:
    """The wire schema name of a message instance or type (``tb.Odometry``)."""
    cls = msg_or_type if isinstance(msg_or_type, type) else type(msg_or_type)
    try:
        return _NAMES[cls]
    except KeyError:
        raise TypeError(f"{cls.__name__} is not a registered message type") from None


def _wire_fn(cls: type) -> Callable[[Any], list[Any]]:
    """Generated ``msg -> [field values]``, nested dataclasses as arrays (msgpack
    packs tuples as arrays, so scalar tuples pass as they are)."""
    hints = typing.get_type_hints(cls)
    env: dict[str, Any] = {}
    parts = []
    for i, f in enumerate(dataclasses.fields(cls)):
        tp = hints[f.name]
        args = typing.get_args(tp)
        if dataclasses.is_dataclass(tp):
            env[f"w{i}"] = _wire_fn(tp)  # type: ignore[arg-type]
            parts.append(f"w{i}(m.{f.name})")
        elif len(args) == 2 and args[1] is Ellipsis and dataclasses.is_dataclass(args[0]):
            env[f"w{i}"] = _wire_fn(args[0])
            parts.append(f"[w{i}(x) for x in m.{f.name}]")
        elif args and any(dataclasses.is_dataclass(a) or typing.get_args(a) for a in args):
            env[f"w{i}"] = _to_wire  # nested containers: the generic walk
            parts.append(f"w{i}(m.{f.name})")
        else:
            parts.append(f"m.{f.name}")
    exec(f"def wire(m):\n    return [{', '.join(parts)}]", env)  # noqa: S102 - from field types only
    return env["wire"]  # type: ignore[no-any-return]


_ENCODERS: dict[type, tuple[str, int, Callable[[Any], list[Any]]]] = {
    cls: (name, version, _wire_fn(cls)) for name, (cls, version) in MESSAGE_TYPES.items()
}


def encode(msg: Any) -> bytes:
    """Serialise a registered message to msgpack bytes."""
    try:
        name, version, wire = _ENCODERS[type(msg)]
    except KeyError:
        raise TypeError(f"{type(msg).__name__} is not a registered message type") from None
    return msgpack.packb([name, version, wire(msg)], use_bin_type=True)  # type: ignore[no-any-return]


def decode(data: bytes | bytearray | memoryview) -> Any:
    """Parse and validate bytes; raise :class:`DecodeError` on anything wrong."""
    try:
        obj = msgpack.unpackb(bytes(data), raw=False, strict_map_key=True)
    except Exception as exc:  # msgpack raises many types; fold them into one
        raise DecodeError(f"not msgpack: {type(exc).__name__}: {exc}") from None
    if not isinstance(obj, list) or len(obj) != 3:
        _fail("message", "[schema, version, fields]", obj)
    name, version, body = obj
    if not isinstance(name, str) or name not in _DECODERS:
        _fail("message.schema", "a known schema name", name)
    want_version, validate = _DECODERS[name]
    if version != want_version or isinstance(version, bool):
        _fail(f"{name}.version", f"version {want_version}", version)
    try:
        return _FAST[name](body)
    except Exception:  # _Slow, or a __post_init__ check: the full validator decides
        pass
    try:
        return validate(body, name)
    except DecodeError:
        raise
    except Exception as exc:  # e.g. a dataclass __post_init__ check
        raise DecodeError(f"{name}: {exc}") from None


def _json_type(tp: Any) -> dict[str, Any]:
    if tp is float:
        return {"type": "number"}
    if tp is int:
        return {"type": "integer"}
    if tp is bool:
        return {"type": "boolean"}
    if tp is str:
        return {"type": "string"}
    if dataclasses.is_dataclass(tp):
        return json_schema(tp)  # type: ignore[arg-type]
    args = typing.get_args(tp)
    if len(args) == 2 and args[1] is Ellipsis:
        return {"type": "array", "items": _json_type(args[0])}
    return {"type": "array", "prefixItems": [_json_type(a) for a in args],
            "minItems": len(args), "maxItems": len(args)}


def json_schema(cls: type) -> dict[str, Any]:
    """A JSON Schema of a message type's fields (for MCAP schema records).

    The wire form is positional; the schema lists fields in wire order under
    ``x-field-order`` so a reader can name them.
    """
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    return {
        "title": cls.__name__,
        "type": "object",
        "properties": {n: _json_type(hints[n]) for n in names},
        "required": names,
        "x-field-order": names,
        "x-wire": "msgpack [schema, version, [fields...]]",
    }


def to_dict(msg: Any) -> Any:
    """A plain JSON-able dict of a message (for JSON exports and reports)."""
    if dataclasses.is_dataclass(msg):
        return {f.name: to_dict(getattr(msg, f.name)) for f in dataclasses.fields(msg)}
    if isinstance(msg, tuple):
        return [to_dict(x) for x in msg]
    return msg
