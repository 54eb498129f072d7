"""Typed configuration: TOML tables -> frozen dataclasses, with clear errors.

Every error names the dotted key and the expected form, e.g.
``controller.k_ct: expected a number, got 'fast'``. Unknown keys are errors
too (a typo must not silently fall back to a default). Each value is also
checked against the range its field declares (:mod:`testbed.bounds`), e.g.
``robot_agent.watchdog_s: expected a value > 0, got -1``; a ``__post_init__``
check whose message starts with one of its fields (``"walls: ..."``) is
reported under that field's dotted key too.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import tomllib
import types
import typing
from typing import Any, TypeVar

from testbed.bounds import LENGTH_KEYS, NUMBER_KEYS, bounds_of, violation

T = TypeVar("T")


class ConfigError(ValueError):
    """A configuration value or key is wrong; the message names the key."""


def _describe(tp: Any) -> str:
    if tp is float:
        return "a number"
    if tp is int:
        return "an integer"
    if tp is bool:
        return "true or false"
    if tp is str:
        return "a string"
    origin = typing.get_origin(tp)
    if origin is typing.Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(tp))
    if origin is tuple:
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"an array of {_describe(args[0])}"
        return f"an array of {len(args)} values ({', '.join(_describe(a) for a in args)})"
    if origin is dict:
        return f"a table of {_describe(typing.get_args(tp)[1])}"
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_describe(a) for a in typing.get_args(tp))
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        return f"a table ({tp.__name__})"
    return repr(tp)


def convert(tp: Any, value: Any, path: str) -> Any:
    """Check and convert ``value`` to type ``tp``; raise ConfigError naming ``path``."""

    def bad() -> typing.NoReturn:
        raise ConfigError(f"{path}: expected {_describe(tp)}, got {value!r}")

    if tp is Any:
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            bad()
        if not math.isfinite(float(value)):
            bad()
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            bad()
        return value
    if tp is bool:
        if not isinstance(value, bool):
            bad()
        return value
    if tp is str:
        if not isinstance(value, str):
            bad()
        return value
    origin = typing.get_origin(tp)
    if origin is typing.Literal:
        if value not in typing.get_args(tp):
            bad()
        return value
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        for a in args:
            if a is type(None):
                continue
            try:
                return convert(a, value, path)
            except ConfigError:
                pass
        bad()
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            bad()
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(convert(args[0], v, f"{path}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            bad()
        return tuple(convert(a, v, f"{path}[{i}]") for i, (a, v) in enumerate(zip(args, value)))
    if origin is dict:
        if not isinstance(value, dict):
            bad()
        vt = typing.get_args(tp)[1]
        return {k: convert(vt, v, f"{path}.{k}") for k, v in value.items()}
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            return value
        if not isinstance(value, dict):
            bad()
        return build(tp, value, path)
    raise TypeError(f"{path}: unsupported config type {tp!r}")


def build(cls: type[T], data: dict[str, Any], path: str = "") -> T:
    """Build dataclass ``cls`` from a TOML table, defaults filling the gaps."""
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    prefix = f"{path}." if path else ""
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(
            f"{prefix}{unknown[0]}: unknown key; expected one of {', '.join(sorted(fields))}"
        )
    kwargs: dict[str, Any] = {}
    for name, f in fields.items():
        if name in data:
            kwargs[name] = convert(hints[name], data[name], f"{prefix}{name}")
            check_range(f, kwargs[name], data[name], f"{prefix}{name}")
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ConfigError(f"{prefix}{name}: missing; expected {_describe(hints[name])}")
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except (ValueError, TypeError) as exc:
        raise ConfigError(_post_init_error(str(exc), set(fields), path, cls)) from None


def check_range(f: dataclasses.Field[Any], value: Any, raw: Any, path: str) -> None:
    """Raise ConfigError naming ``path`` if ``value`` is outside the range ``f`` declares.

    ``raw`` is the value as written (quoted in the message, ``got -1`` rather
    than ``got -1.0``). Length keys apply to the sequence itself, number keys
    to every number in it, at any depth, and a bad item is named by its index.

    >>> @dataclasses.dataclass
    ... class C:
    ...     gains: tuple[float, ...] = dataclasses.field(default=(), metadata={"ge": 0})
    >>> check_range(dataclasses.fields(C)[0], (1.0, -2.0), [1, -2], "c.gains")
    Traceback (most recent call last):
    ...
    testbed.config.ConfigError: c.gains[1]: expected a value >= 0, got -2
    """
    b = bounds_of(f)
    if b:
        _check(value, raw, b, path)


def _check(value: Any, raw: Any, b: dict[str, float], path: str) -> None:
    if not isinstance(value, tuple):
        msg = violation(value, b)
        if msg is not None:
            raise ConfigError(f"{path}: {msg}, got {raw!r}")
        return
    msg = violation(value, {k: b[k] for k in LENGTH_KEYS if k in b})
    if msg is not None:
        raise ConfigError(f"{path}: {msg}, got {raw!r}")
    nb = {k: b[k] for k in NUMBER_KEYS if k in b}
    if nb:
        raws = raw if isinstance(raw, (list, tuple)) and len(raw) == len(value) else value
        for i, (v, r) in enumerate(zip(value, raws)):
            _check(v, r, nb, f"{path}[{i}]")


def _post_init_error(msg: str, names: set[str], path: str, cls: type) -> str:
    """A ``__post_init__`` message, under the dotted key of the field it starts with."""
    head = re.match(r"[A-Za-z_]\w*(?=[:\[.])", msg)
    if head is not None and head.group(0) in names:
        return f"{path}.{msg}" if path else msg
    return f"{path or cls.__name__}: {msg}"


def _index(items: list[Any], part: str, where: str) -> int:
    try:
        idx = int(part)
        items[idx]
        return idx
    except (ValueError, IndexError):
        raise ConfigError(f"{where}: expected an index 0..{len(items) - 1} into the list "
                          "(the list must be written out in the scenario file)") from None


def replace_path(obj: T, parts: list[str], value: Any, key: str) -> T:
    """A copy of frozen dataclass ``obj`` with the field at ``parts`` set (validated).

    ``key`` is the full dotted key, ending in ``parts`` (the live ``--set`` /
    ParamUpdate key): type, range and cross-field errors are named by it.
    """
    hints = typing.get_type_hints(type(obj))
    name = parts[0]
    if name not in hints:
        raise ConfigError(f"{key}: unknown key")
    if len(parts) == 1:
        new = convert(hints[name], value, key)
        f = next(f for f in dataclasses.fields(obj) if f.name == name)  # type: ignore[arg-type]
        check_range(f, new, value, key)
    else:
        new = replace_path(getattr(obj, name), parts[1:], value, key)
    try:
        return dataclasses.replace(obj, **{name: new})  # type: ignore[type-var]
    except ConfigError:
        raise
    except (ValueError, TypeError) as exc:
        full = key.split(".")
        path = ".".join(full[: len(full) - len(parts)]) if len(full) >= len(parts) else key
        raise ConfigError(_post_init_error(str(exc), set(hints), path, type(obj))) from None


def parse_value(text: str) -> Any:
    """Parse a ``--set`` right-hand side as TOML (``2.0``, ``"raw"``, ``[1, 2]``).

    Bare words that are not valid TOML are taken as strings (``raw``).
    """
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(data: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """Apply ``a.b.c=value`` overrides to a nested dict (returns a new dict)."""
    import copy

    out = copy.deepcopy(data)
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"--set {item!r}: expected KEY=VALUE, e.g. controller.k_ct=2.0")
        key, _, text = item.partition("=")
        parts = key.strip().split(".")
        node: Any = out
        for i, part in enumerate(parts[:-1]):
            where = ".".join(parts[: i + 1])
            if isinstance(node, list):
                node = node[_index(node, part, where)]
                continue
            nxt = node.setdefault(part, {})
            if not isinstance(nxt, (dict, list)):
                raise ConfigError(f"{where}: is a value, not a table")
            node = nxt
        value = parse_value(text.strip())
        if isinstance(node, list):  # e.g. controller.hybrid.kff.0=0.002
            node[_index(node, parts[-1], key)] = value
        else:
            node[parts[-1]] = value
    return out


def merge_tables(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``over`` on top of ``base``: tables merge key by key, anything else (numbers,
    strings, arrays, arrays of tables such as ``[[links.rules]]``) is replaced whole.

    >>> merge_tables({"a": {"x": 1, "y": [1]}, "b": 2}, {"a": {"y": [3]}, "c": 4})
    {'a': {'x': 1, 'y': [3]}, 'b': 2, 'c': 4}
    """
    out = dict(base)
    for k, v in over.items():
        out[k] = (merge_tables(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict)
                  else v)
    return out


def _toml_key(k: str) -> str:
    return (k if k and all(ch.isalnum() or ch in "_-" for ch in k) and k.isascii()
            else json.dumps(k, ensure_ascii=False))


def toml_value(v: Any) -> str:
    """One TOML value, tables as inline tables: what a parsed document dumps back to
    (strings as JSON's escapes, which TOML's basic strings share; floats by repr).

    >>> toml_value({"a": [1.5, float("inf")], "b c": "q\\"", "d": {"e": True}})
    '{ a = [1.5, inf], "b c" = "q\\\\"", d = { e = true } }'
    """
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if v != v else ("inf" if v == math.inf else "-inf" if v == -math.inf
                                     else repr(v))
    if isinstance(v, (int, str)):
        return json.dumps(v, ensure_ascii=False)  # (JSON's \\ud83d surrogates are not TOML)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return ("{ " + ", ".join(f"{_toml_key(k)} = {toml_value(x)}" for k, x in v.items())
                + " }") if v else "{}"
    raise ConfigError(f"a merged scenario holds {type(v).__name__} {v!r}, which the stored "
                      "document cannot carry; expected numbers, strings, booleans, arrays, tables")


def toml_document(data: dict[str, Any], header: str = "") -> str:
    """A parsed TOML document written back, one top-level key per line (comments lost:
    ``header`` becomes a leading comment); ``tomllib.loads`` of it gives ``data``."""
    lines = [f"# {ln}".rstrip() for ln in header.splitlines()]
    lines += [f"{_toml_key(k)} = {toml_value(v)}" for k, v in data.items()]
    return "\n".join(lines) + "\n"
