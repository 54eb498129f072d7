"""Every Zenoh key expression of the system, built in one place.

A run id namespaces a whole trial so several runs can share a network.
The README's key table is generated from :data:`KEY_TABLE`.
"""

from __future__ import annotations

import functools
import re
from dataclasses import dataclass
from typing import Any

ROOT = "tb"
_CHUNK = re.compile(r"^[A-Za-z0-9_.\-]+$")


def _check(chunk: str, what: str) -> str:
    if not _CHUNK.match(chunk):
        raise ValueError(f"{what} {chunk!r} must match [A-Za-z0-9_.-]+ (one key chunk)")
    return chunk


def run_prefix(run: str) -> str:
    return f"{ROOT}/{_check(run, 'run id')}"


def truth(run: str) -> str:
    return f"{run_prefix(run)}/plant/truth"


def plate(run: str, robot_id: int) -> str:
    return f"{run_prefix(run)}/plant/robot/{robot_id}/plate"


def plant_odom(run: str, robot_id: int) -> str:
    return f"{run_prefix(run)}/plant/robot/{robot_id}/odom"


def wheels(run: str, robot_id: int) -> str:
    return f"{run_prefix(run)}/robot/{robot_id}/wheels"


def force(run: str, robot_id: int) -> str:
    return f"{run_prefix(run)}/robot/{robot_id}/force"


def odom(run: str, robot_id: int) -> str:
    return f"{run_prefix(run)}/robot/{robot_id}/odom"


def cmd(run: str, robot_id: int) -> str:
    return f"{run_prefix(run)}/robot/{robot_id}/cmd"


def tracked(run: str, body: str) -> str:
    return f"{run_prefix(run)}/tracker/{_check(body, 'body name')}"


def status(run: str) -> str:
    return f"{run_prefix(run)}/controller/status"


def events(run: str, source: str) -> str:
    """Run events from one source (a node, ``launcher``, ``driver``, ``recorder``)."""
    return f"{run_prefix(run)}/events/{_check(source, 'event source')}"


def driver_events(run: str, node: str) -> str:
    """What a node's driver says of its inputs (rejections, callback errors, applied settings);
    apart from the node's own events so that resim compares the node alone."""
    return f"{run_prefix(run)}/events/{_check(node, 'node name')}.driver"


def impair(run: str) -> str:
    return f"{run_prefix(run)}/admin/impair"


def admin_set(run: str) -> str:
    return f"{run_prefix(run)}/admin/set"


def link_stats(run: str, node: str) -> str:
    return f"{run_prefix(run)}/admin/{_check(node, 'node name')}/links"


def decisions(run: str, node: str) -> str:
    return f"{run_prefix(run)}/admin/{_check(node, 'node name')}/decisions"


def journal(run: str, node: str) -> str:
    return f"{run_prefix(run)}/admin/{_check(node, 'node name')}/journal"


def alive(run: str, node: str) -> str:
    return f"{run_prefix(run)}/alive/{_check(node, 'node name')}"


def clock(router: str) -> str:
    """A router's wall clock (a queryable; not per run: a clock belongs to a host)."""
    return f"{ROOT}/clock/{_check(router, 'router name')}"


def everything(run: str) -> str:
    return f"{run_prefix(run)}/**"


KEY_TABLE: list[tuple[str, str, str, str]] = [
    # (key, message, publisher, subscribers)
    ("tb/<run>/plant/truth", "TruthState", "plant", "tracker, recorder"),
    ("tb/<run>/plant/robot/<id>/plate", "PlateForce", "plant", "robot_<id>"),
    ("tb/<run>/plant/robot/<id>/odom", "Odometry", "plant", "robot_<id>"),
    # a boat's actuation (plant.kind = "marine") goes on its robot's wheels key as a wrench
    ("tb/<run>/robot/<id>/wheels", "WheelCommand or WheelTorqueCommand or WrenchCommand",
     "robot_<id>", "plant"),
    ("tb/<run>/robot/<id>/force", "ForceReading", "robot_<id>", "controller"),
    ("tb/<run>/robot/<id>/odom", "Odometry", "robot_<id>", "controller"),
    ("tb/<run>/robot/<id>/cmd",
     "VelocityCommand or HolonomicCommand or WheelTorqueCommand or WrenchCommand",
     "controller", "robot_<id>"),
    ("tb/<run>/tracker/<body>", "TrackedPose", "tracker", "controller"),
    ("tb/<run>/controller/status", "ControllerStatus", "controller", "launcher, recorder"),
    ("tb/<run>/events/<source>", "RunEvent", "launcher, driver, recorder, any node", "recorder"),
    ("tb/<run>/events/<node>.driver", "RunEvent", "every node's driver", "recorder"),
    ("tb/<run>/admin/impair", "ImpairmentUpdate", "testbed inject", "every node"),
    ("tb/<run>/admin/set", "ParamUpdate", "testbed inject --set", "every node"),
    ("tb/<run>/admin/<node>/links", "LinkStats", "every node", "recorder"),
    ("tb/<run>/admin/<node>/decisions", "LinkDecisions", "every node", "recorder"),
    ("tb/<run>/admin/<node>/journal", "NodeJournal", "every node", "recorder"),
    ("tb/<run>/alive/<node>", "liveliness token", "every node", "controller, launcher"),
    ("tb/clock/<router>", "Heartbeat (query reply)", "every router", "every node, at start"),
]


@dataclass(frozen=True, slots=True)
class Expected:
    """What a concrete key may carry: its schema names (empty: any), the ids a
    payload must repeat (``robot_id`` of ``robot/<id>/...``, ``body`` of ``tracker/<body>``)
    and the one node that publishes it (None: several may, e.g. admin keys and events)."""

    schemas: frozenset[str]
    ids: dict[str, Any]
    publisher: str | None = None


_ID_FIELDS = {"<id>": ("robot_id", int), "<body>": ("body", str), "<node>": ("node", str)}


def _table_patterns() -> list[tuple[list[str], frozenset[str], str | None]]:
    out = []
    for key, message, publisher, _ in KEY_TABLE:
        names = frozenset(f"tb.{m.strip()}" for m in message.split(" or ")
                          if m.strip().isidentifier())
        # a single node name (``robot_<id>`` filled in from the key) is the only sender
        one = publisher if re.fullmatch(r"[a-z_]+(<id>)?", publisher) else None
        out.append((key.split("/"), names, one))
    return out


_PATTERNS = _table_patterns()
_NOTHING = Expected(frozenset(), {})


@functools.lru_cache(maxsize=4096)
def expected(key: str) -> Expected:
    """The row of :data:`KEY_TABLE` a key falls under (the first whose shape matches).

    >>> e = expected("tb/paper-t0/robot/2/cmd")
    >>> sorted(e.schemas), e.ids
    (['tb.HolonomicCommand', 'tb.VelocityCommand', 'tb.WheelTorqueCommand', 'tb.WrenchCommand'], {'robot_id': 2})
    >>> expected("tb/r/tracker/box").ids
    {'body': 'box'}
    >>> expected("tb/r/robot/2/force").publisher, expected("tb/r/admin/set").publisher
    ('robot_2', None)
    """
    parts = key.split("/")
    for pattern, schemas, publisher in _PATTERNS:
        if len(pattern) != len(parts):
            continue
        ids: dict[str, Any] = {}
        for p, k in zip(pattern, parts):
            if p.startswith("<"):
                if p in _ID_FIELDS:
                    name, conv = _ID_FIELDS[p]
                    try:
                        ids[name] = conv(k)
                    except ValueError:
                        break
            elif p != k:
                break
        else:
            if not schemas:
                return _NOTHING
            if publisher is not None and "robot_id" in ids:
                publisher = publisher.replace("<id>", str(ids["robot_id"]))
            return Expected(schemas, ids, publisher)
    return _NOTHING


def keyexpr_matches(pattern: str, key: str) -> bool:
    """Zenoh key-expression semantics for the simulation driver and link rules.

    ``*`` matches exactly one chunk, ``**`` zero or more chunks; a chunk may
    also contain ``*`` as a wildcard within it (``robot_*``).

    >>> keyexpr_matches("tb/*/robot/**", "tb/r1/robot/1/cmd")
    True
    >>> keyexpr_matches("tb/*/robot/*/cmd", "tb/r1/robot/1/force")
    False
    """
    return _match(pattern.split("/"), key.split("/"))


def _match(p: list[str], k: list[str]) -> bool:
    if not p:
        return not k
    head = p[0]
    if head == "**":
        return any(_match(p[1:], k[i:]) for i in range(len(k) + 1))
    if not k:
        return False
    if head == "*" or head == k[0] or ("*" in head and _glob(head, k[0])):
        return _match(p[1:], k[1:])
    return False


def _glob(pattern: str, chunk: str) -> bool:
    rx = "^" + ".*".join(re.escape(part) for part in pattern.split("*")) + "$"
    return re.match(rx, chunk) is not None
