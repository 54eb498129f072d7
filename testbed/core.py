"""The sans-I/O driver core: what both drivers decide about a message before a node sees it.

Every receiver runs the same checks, in this order, and drops what fails,
counted per reason (:data:`REASONS`) and reported as ``rejected`` run events
on ``events/<node>.driver``
(the first of each reason at once with its detail, then a summary of the
counts at most once per second while they grow, and at stop):

1. size: the key's message type(s) (from :mod:`testbed.keys`) bound the
   payload's size, checked before any parsing (``oversized``);
2. schema: :func:`testbed.codec.decode` checks types and every field's
   range (``malformed``); the type must be one the key carries
   (``wrong_type``);
3. origin: ids in the payload match the key (``robot_id`` on
   ``robot/<id>/...``, ``body`` on ``tracker/<body>``) (``origin``), and the
   publisher session's name is the node that owns the key (``sender``: only
   ``robot_2`` publishes ``robot/2/force``; a second controller, a fuzzer or
   a mislabelled replay does not);
4. freshness: the stamp lies within ``[now - max_age, now + max_future]`` of
   the receiver's clock (``stale``, ``future``), and the seq is newer than
   the last accepted one from the same publisher session (``replayed``).
   A session is the publisher's name plus its epoch (when it started, on
   its clock), carried in the Zenoh attachment as ``name@epoch``: a
   restarted publisher (newer epoch) starts its seq afresh, an older
   epoch's messages are replays.

Node callbacks run through :meth:`DriverCore.call`: an exception is logged,
counted and published as an ``error`` run event, never raised into a
driver's thread.

An admin update a node applies (a parameter it owns, an impairment update
to its links) is acknowledged on the same ``events/<node>.driver`` key: a
``set`` or ``impair`` run event naming the update's publisher session and
seq (:meth:`DriverCore.applied`, :func:`parse_ack`); ``testbed inject``
waits for them.
"""

from __future__ import annotations

import logging
import re
from collections.abc import Callable
from typing import Any

from testbed import keys
from testbed.codec import MAX_MESSAGE_BYTES, DecodeError, decode, max_bytes, schema_name
from testbed.config import ConfigError, parse_value
from testbed.impair import LinkTable, profile_from_dict
from testbed.messages import MESSAGE_TYPES, ImpairmentUpdate, ParamUpdate, RunEvent
from testbed.node import Node, Out
from testbed.scenario import TrustConfig

log = logging.getLogger("testbed.core")

REASONS = ("oversized", "malformed", "wrong_type", "origin", "sender", "stale", "future",
           "replayed")
SIM_EPOCH = 1
"""Every node's session epoch under the simulation driver (nodes start once)."""


def attachment(sender: str, epoch: int) -> bytes:
    """The Zenoh attachment of every message a node publishes: ``name@epoch``."""
    return f"{sender}@{epoch}".encode()


def parse_attachment(raw: bytes | None) -> tuple[str, int]:
    """``b"robot_1@17"`` -> ("robot_1", 17); a bare name (tools, other languages) has epoch 0."""
    if raw is None:
        return "?", 0
    text = raw.decode("utf-8", "replace")
    name, at, epoch = text.rpartition("@")
    if at and epoch.isdigit() and len(epoch) <= 20:
        return name, int(epoch)
    return text, 0


_ACK = re.compile(r"\(from (.+@\d+) seq (\d+)\)$")


def parse_ack(detail: str) -> tuple[str, int] | None:
    """The publisher session and seq a ``set``/``impair`` event acknowledges (see
    :meth:`DriverCore.applied`): ``"... (from inject@17 seq 0)"`` -> ("inject@17", 0)."""
    m = _ACK.search(detail)
    return (m.group(1), int(m.group(2))) if m else None


_KeyInfo = tuple[keys.Expected, int, tuple[tuple[str, Any], ...], frozenset[type]]
"""A key's table row, payload size limit, ids to match and the classes it may carry."""


class Rejected(Exception):
    """A message that fails a check; ``reason`` is one of :data:`REASONS`."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason, self.detail = reason, detail


def apply_impairment(links: LinkTable, upd: ImpairmentUpdate) -> int:
    """An admin impairment update on a link table (the receiver's under Zenoh, the one
    shared table in the simulation driver); returns the links changed.

    Raises :class:`Rejected` (malformed) for a profile that does not load.
    """
    try:
        if upd.profile_toml:
            import tomllib

            profile = profile_from_dict(tomllib.loads(upd.profile_toml), "inject")
        elif upd.profile_name in links.profiles:
            profile = links.profiles[upd.profile_name]
        else:
            raise ConfigError(f"unknown profile {upd.profile_name!r}")
        return links.update(upd.sender_pattern, upd.receiver_pattern, upd.key_pattern, profile,
                            upd.profile_name)
    except (ConfigError, ValueError) as exc:  # tomllib's errors are ValueErrors
        raise Rejected("malformed", f"impairment update: {exc}") from None


class DriverCore:
    """One node's checks, counters and guarded callbacks (state of one receiver)."""

    SUMMARY_PERIOD_NS = 1_000_000_000

    def __init__(self, node: Node, run_id: str, trust: TrustConfig) -> None:
        self.node, self.run_id, self.trust = node, run_id, trust
        self.rejected: dict[str, int] = dict.fromkeys(REASONS, 0)
        self.errors = 0
        self._sessions: dict[tuple[str, str], tuple[int, int]] = {}  # (sender, key) -> (epoch, seq)
        self._max_age_ns: dict[str, int] = {}
        self._events_key = keys.driver_events(run_id, node.name)
        self._event_seq = 0
        self._set_key, self._impair_key = keys.admin_set(run_id), keys.impair(run_id)
        self._pending: list[Out] = []  # events raised where nothing could be published
        self._admitted: tuple[str, int] = ("?", 0)  # the last admitted message's session
        self._reported = 0
        self._next_summary_ns = 0
        self._keys: dict[str, _KeyInfo] = {}
        self._future_of: TrustConfig | None = None
        self._max_future_ns = 0

    # -- the checks ---------------------------------------------------------
    def _key(self, key: str) -> _KeyInfo:
        """What the checks need of a key (its table row, size limit, ids and the message
        classes it may carry), once per key."""
        info = self._keys.get(key)
        if info is None:
            expect = keys.expected(key)
            limit = max(map(max_bytes, expect.schemas)) if expect.schemas else MAX_MESSAGE_BYTES
            classes = frozenset(MESSAGE_TYPES[n][0] for n in expect.schemas if n in MESSAGE_TYPES)
            info = self._keys[key] = (expect, limit, tuple(expect.ids.items()), classes)
        return info

    def decode(self, key: str, payload: bytes) -> Any:
        """Size, schema and type checks; raises :class:`Rejected`."""
        return self._decode(self._keys.get(key) or self._key(key), key, payload)

    def _decode(self, info: _KeyInfo, key: str, payload: bytes) -> Any:
        expect, limit, ids, classes = info
        if len(payload) > limit:
            raise Rejected("oversized", f"{key}: {len(payload)} bytes, limit {limit}")
        try:
            msg = decode(payload)
        except DecodeError as exc:
            raise Rejected("malformed", f"{key}: {exc}") from None
        # decode gives the registered classes exactly: the class stands for its schema name
        if expect.schemas and type(msg) not in classes:
            raise Rejected("wrong_type", f"{key}: {schema_name(msg)}, expected "
                           f"{' or '.join(sorted(expect.schemas))}")
        for name, want in ids:
            got = getattr(msg, name, want)
            if got != want:
                raise Rejected("origin", f"{key}: {name} = {got!r} on the key of {want!r}")
        return msg

    def admit(self, key: str, msg: Any, sender: str, epoch: int, now_ns: int) -> None:
        """Sender and freshness at delivery time; raises :class:`Rejected`, else records
        the seq (so per-session state grows only with the keys' own publishers)."""
        self._admit(self._keys.get(key) or self._key(key), key, msg, sender, epoch, now_ns)

    def _admit(self, info: _KeyInfo, key: str, msg: Any, sender: str, epoch: int,
               now_ns: int) -> None:
        owner = info[0].publisher
        if owner is not None and sender != owner:
            raise Rejected("sender", f"{key}: published by {sender!r}, which is {owner!r}'s key")
        stamp = getattr(msg, "stamp_ns", None)
        if stamp is not None:
            if self._future_of is not self.trust:  # the trust settings may be replaced
                self._future_of = self.trust
                self._max_future_ns = round(self.trust.max_future_s * 1e9)
            if stamp > now_ns + self._max_future_ns:
                raise Rejected("future", f"{key}: stamp {(stamp - now_ns) * 1e-9:.3f} s ahead")
            max_age = self._max_age_ns.get(key)
            if max_age is None:
                age_s = self.node.max_age_s(key)
                max_age = round((self.trust.max_age_s if age_s is None else age_s) * 1e9)
                self._max_age_ns[key] = max_age
            if now_ns - stamp > max_age:
                raise Rejected("stale", f"{key}: {(now_ns - stamp) * 1e-9:.3f} s old, "
                               f"limit {max_age * 1e-9:g} s")
        seq = getattr(msg, "seq", None)
        if seq is not None and self.node.checks_order:
            last = self._sessions.get((sender, key))
            if last is not None:
                last_epoch, last_seq = last
                if epoch < last_epoch or (epoch == last_epoch and seq <= last_seq):
                    raise Rejected("replayed", f"{key}: {sender}@{epoch} seq {seq}, last "
                                   f"accepted {sender}@{last_epoch} seq {last_seq}")
            self._sessions[(sender, key)] = (epoch, seq)
        self._admitted = (sender, epoch)  # the session deliver() acknowledges (see applied)

    def check(self, key: str, payload: bytes, sender: str, epoch: int, now_ns: int) -> Any:
        """All checks at once (the simulation driver and resim); None if rejected."""
        info = self._keys.get(key) or self._key(key)
        try:
            msg = self._decode(info, key, payload)
            self._admit(info, key, msg, sender, epoch, now_ns)
            return msg
        except Rejected as r:
            self.reject(r, now_ns)
            return None

    def reject(self, r: Rejected, now_ns: int) -> None:
        """Count a drop; the first of each reason becomes an event at once."""
        n = self.rejected[r.reason] = self.rejected[r.reason] + 1
        self.node.decode_errors += 1
        if n == 1:
            self._event(now_ns, "rejected", f"{r.reason}: {r.detail}")
            self._next_summary_ns = max(self._next_summary_ns, now_ns + self.SUMMARY_PERIOD_NS)
        elif now_ns >= self._next_summary_ns:
            self._summary(now_ns)
        if n <= 10 or n % 1000 == 0:
            log.warning("%s: dropped #%d (%s) %s", self.node.name, n, r.reason, r.detail)

    # -- delivery and guarded callbacks ----------------------------------------------
    def deliver(self, key: str, msg: Any, now_ns: int) -> list[Out]:
        """A checked message into the node: admin parameters to ``on_param``, the rest to
        ``on_message`` (impairment updates are the driver's: see :func:`apply_impairment`)."""
        if key == self._set_key:
            return self.call("on_param", now_ns, self._param, msg, now_ns)
        if key == self._impair_key:  # the driver applied it to its links (apply_impairment)
            return self.call("impair", now_ns, self._impaired, msg, now_ns)
        return self.call("on_message", now_ns, self.node.on_message, key, msg, now_ns)

    def _impaired(self, upd: ImpairmentUpdate, now_ns: int) -> list[Out]:
        profile = upd.profile_name or upd.profile_toml.replace("\n", ", ")
        self.applied(now_ns, "impair", f"{upd.sender_pattern}->{upd.receiver_pattern} "
                     f"{upd.key_pattern} = {profile}", upd.seq)
        return []

    def applied(self, now_ns: int, kind: str, detail: str, seq: int) -> None:
        """Acknowledge an admin update this node applied: a ``kind`` run event ("set",
        "impair") whose detail ends with the update's publisher session and seq,
        ``(from inject@1718000000000000000 seq 0)`` (:func:`parse_ack`), so the tool that
        sent it (``testbed inject``) can wait for its own update's acknowledgements."""
        sender, epoch = self._admitted
        self._event(now_ns, kind, f"{detail} (from {sender}@{epoch} seq {seq})")

    def _param(self, upd: ParamUpdate, now_ns: int) -> list[Out]:
        try:
            applied = self.node.on_param(upd.key, parse_value(upd.value_toml))
        except ConfigError as exc:
            self.reject(Rejected("malformed", f"{self._set_key}: {exc}"), now_ns)
            return []
        if applied:
            self.applied(now_ns, "set", f"{upd.key} = {upd.value_toml}", upd.seq)
        return []

    def call(self, what: str, now_ns: int, fn: Callable[..., list[Out] | None],
             *args: Any) -> list[Out]:
        """``fn(*args)`` of the node, plus any events due; an exception becomes a counted
        ``error`` event instead of reaching the driver's thread."""
        try:
            outs = fn(*args)
            if type(outs) is not list:  # a list is used as it is (the driver only reads it)
                outs = list(outs or [])
        except Exception as exc:  # a node bug must not kill the driver's thread
            self.errors += 1
            log.exception("%s: %s raised", self.node.name, what)
            self._event(now_ns, "error", f"{what}: {type(exc).__name__}: {exc}")
            outs = []
        if self._pending:
            outs, self._pending = self._pending + outs, []
        return outs

    def _event(self, now_ns: int, kind: str, detail: str) -> None:
        self._pending.append((self._events_key, RunEvent(now_ns, self._event_seq, kind,
                                                         detail[:1000])))
        self._event_seq += 1

    def _summary(self, now_ns: int) -> None:
        total = sum(self.rejected.values())
        if total != self._reported:
            self._reported = total
            self._next_summary_ns = now_ns + self.SUMMARY_PERIOD_NS
            counts = ", ".join(f"{k}={v}" for k, v in self.rejected.items() if v)
            self._event(now_ns, "rejected", f"totals: {counts}")

    def take_events(self, now_ns: int) -> list[Out]:
        """What is pending, with a last summary of the counts (at stop)."""
        self._summary(now_ns)
        outs, self._pending = self._pending, []
        return outs
