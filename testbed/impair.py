"""The emulated radio: netem-grade impairments per directed link.

One :class:`Link` models one direction between two nodes (optionally for a
subset of keys). Both drivers call :meth:`Link.submit` for every message
offered to the link, in arrival order, and get back zero, one or two
``(deliver_at_ns, payload)`` pairs. All randomness comes from the link's own
seeded generator, so the same offered sequence gives the same decisions in
either driver.

Semantics follow ``man tc-netem`` where it is well defined:

* delay ``delay_s`` plus jitter ``jitter_s`` drawn from ``distribution``:
  ``uniform`` (+-jitter, as netem), ``normal`` (sigma = jitter) or
  ``pareto`` (heavy tail, shape 3, shifted and scaled to mean 0 and
  standard deviation = jitter); ``delay_correlation`` in [0, 1) is the lag-1
  correlation of successive jitter draws (an AR(1) Gaussian copula, which
  unlike netem's keeps the marginal distribution exact);
* Bernoulli ``loss`` with optional ``loss_correlation`` (two-state Markov
  chain with that marginal rate and lag-1 correlation);
* Gilbert-Elliott burst loss ``ge_p`` (good->bad), ``ge_r`` (bad->good),
  ``ge_loss_bad`` (netem's 1-h) and ``ge_loss_good`` (netem's 1-k);
* ``duplicate`` probability (the copy draws its own delay);
* ``corrupt`` probability (one random bit flipped: receivers must cope);
* ``reorder`` probability that a message skips the delay (netem's
  ``reorder``), or ``fifo = true`` to never deliver out of order;
* ``rate_bps`` bandwidth cap with a FIFO queue of ``queue_limit`` messages
  (tail drop);
* ``outages``: ``[[t1_s, t2_s], ...]`` since run start when the link is
  down, and ``down`` to take it down now (live).
"""

from __future__ import annotations

import dataclasses
import math
import zlib
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from testbed.bounds import bounded, bounds_of, violation
from testbed.config import ConfigError, build
from testbed.keys import keyexpr_matches

Distribution = Literal["uniform", "normal", "pareto"]
_PARETO_SHAPE = 3.0
_PARETO_MEAN = _PARETO_SHAPE / (_PARETO_SHAPE - 1.0)
_PARETO_STD = math.sqrt(_PARETO_SHAPE / ((_PARETO_SHAPE - 1.0) ** 2 * (_PARETO_SHAPE - 2.0)))


@dataclass(frozen=True, slots=True)
class LinkProfile:
    """One link's impairment parameters (all default to an ideal link)."""

    delay_s: float = bounded(0.0, ge=0)
    jitter_s: float = bounded(0.0, ge=0)
    distribution: Distribution = "normal"
    delay_correlation: float = bounded(0.0, ge=0, lt=1)  # 1 would freeze the jitter
    loss: float = bounded(0.0, ge=0, le=1)
    loss_correlation: float = bounded(0.0, ge=0, lt=1)
    ge_p: float = bounded(0.0, ge=0, le=1)
    ge_r: float = bounded(1.0, ge=0, le=1)
    ge_loss_bad: float = bounded(1.0, ge=0, le=1)
    ge_loss_good: float = bounded(0.0, ge=0, le=1)
    duplicate: float = bounded(0.0, ge=0, le=1)
    corrupt: float = bounded(0.0, ge=0, le=1)
    reorder: float = bounded(0.0, ge=0, le=1)
    fifo: bool = True
    rate_bps: float = bounded(0.0, ge=0)  # 0: no bandwidth cap
    queue_limit: int = bounded(1000, ge=1)
    outages: tuple[tuple[float, float], ...] = bounded((), ge=0)  # seconds since run start
    down: bool = False

    def __post_init__(self) -> None:
        # the ranges are checked (under their dotted keys) when a scenario is loaded;
        # again here for profiles built in code
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            items = [t for pair in v for t in pair] if f.name == "outages" else v
            msg = violation(items, bounds_of(f))
            if msg is not None:
                raise ValueError(f"{f.name}: {msg}, got {v!r}")
        if self.reorder > 0 and self.fifo:
            raise ValueError("reorder: expected 0 with fifo = true (FIFO forbids reordering; "
                             "set fifo = false)")
        for i, (t1, t2) in enumerate(self.outages):
            if t2 < t1:
                raise ValueError(f"outages[{i}]: [{t1}, {t2}] ends before it starts")

    @property
    def ideal(self) -> bool:
        return self == IDEAL

    def replace(self, **changes: Any) -> LinkProfile:
        return dataclasses.replace(self, **changes)


IDEAL = LinkProfile()


def profile_from_dict(data: dict[str, Any], path: str = "profile") -> LinkProfile:
    return build(LinkProfile, data, path)


@dataclass(slots=True)
class LinkCounters:
    offered: int = 0
    delivered: int = 0
    dropped_loss: int = 0
    dropped_outage: int = 0
    dropped_queue: int = 0
    duplicated: int = 0
    corrupted: int = 0
    delay_sum_s: float = 0.0

    @property
    def delay_mean_s(self) -> float:
        return self.delay_sum_s / self.delivered if self.delivered else 0.0


DecisionHook = Callable[[str, str, str, float, int], None]
"""``hook(link_name, key, action, delay_s, now_ns)`` for every decision."""


def stable_seed(seed: int, name: str) -> np.random.Generator:
    """A generator for ``name`` that does not depend on Python's hash salt."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence([seed, zlib.crc32(name.encode())])))


class Link:
    """State and generator of one directed, impaired link."""

    def __init__(self, name: str, profile: LinkProfile, seed: int, epoch_ns: int = 0,
                 hook: DecisionHook | None = None) -> None:
        self.name = name
        self.profile = profile
        self.epoch_ns = epoch_ns
        self.rng = stable_seed(seed, name)
        self.counters = LinkCounters()
        self.hook = hook
        self._z = 0.0  # AR(1) state of the jitter copula
        self._lost_last = False  # correlated Bernoulli state
        self._ge_bad = False  # Gilbert-Elliott state
        self._busy_until_ns = 0
        self._queue: deque[int] = deque()  # transmit-finish times of queued messages
        self._last_deliver_ns = 0

    @property
    def profile(self) -> LinkProfile:
        return self._profile

    @profile.setter
    def profile(self, p: LinkProfile) -> None:
        # whether it is ideal, decided once per (live) change, not per message; a change
        # keeps the link's state (in-flight order, queue, burst state)
        self._profile, self._ideal = p, p == IDEAL

    # -- the pieces -----------------------------------------------------
    def _jitter_s(self) -> float:
        p = self.profile
        if p.jitter_s == 0.0:
            return 0.0
        e = float(self.rng.standard_normal())
        rho = p.delay_correlation
        self._z = rho * self._z + math.sqrt(1.0 - rho * rho) * e if rho else e
        z = self._z
        if p.distribution == "normal":
            return p.jitter_s * z
        u = 0.5 * math.erfc(-z / math.sqrt(2.0))  # standard normal CDF
        u = min(max(u, 1e-12), 1.0 - 1e-12)
        if p.distribution == "uniform":
            return p.jitter_s * (2.0 * u - 1.0)
        x: float = (1.0 - u) ** (-1.0 / _PARETO_SHAPE)  # Pareto(x_m = 1) inverse CDF
        return p.jitter_s * (x - _PARETO_MEAN) / _PARETO_STD

    def _lost(self) -> bool:
        p = self.profile
        lost = False
        if p.loss > 0.0:
            rho = p.loss_correlation
            if rho:
                prob = p.loss + rho * (1.0 - p.loss) if self._lost_last else p.loss * (1.0 - rho)
            else:
                prob = p.loss
            lost = bool(self.rng.random() < prob)
            self._lost_last = lost
        if p.ge_p > 0.0:
            # transition first, then draw the loss in the new state (netem order)
            if self._ge_bad:
                self._ge_bad = not bool(self.rng.random() < p.ge_r)
            else:
                self._ge_bad = bool(self.rng.random() < p.ge_p)
            rate = p.ge_loss_bad if self._ge_bad else p.ge_loss_good
            lost = lost or bool(self.rng.random() < rate)
        return lost

    def _in_outage(self, now_ns: int) -> bool:
        p = self.profile
        if p.down:
            return True
        t_s = (now_ns - self.epoch_ns) * 1e-9
        return any(t1 <= t_s < t2 for t1, t2 in p.outages)

    def _one_delay_ns(self) -> int:
        p = self.profile
        if p.reorder and self.rng.random() < p.reorder:
            return 0
        return max(0, round((p.delay_s + self._jitter_s()) * 1e9))

    def _corrupt(self, payload: bytes) -> bytes:
        if not payload:
            return payload
        bit = int(self.rng.integers(0, len(payload) * 8))
        buf = bytearray(payload)
        buf[bit // 8] ^= 1 << (bit % 8)
        self.counters.corrupted += 1
        return bytes(buf)

    def _decide(self, key: str, action: str, delay_ns: int, now_ns: int) -> None:
        if self.hook is not None:
            self.hook(self.name, key, action, delay_ns * 1e-9, now_ns)

    # -- the public step -------------------------------------------------
    def submit(self, now_ns: int, key: str, payload: bytes) -> list[tuple[int, bytes]]:
        """Offer one message at ``now_ns``; return its deliveries (maybe none)."""
        p = self.profile
        c = self.counters
        c.offered += 1
        if self._ideal:
            c.delivered += 1
            self._decide(key, "delivered", 0, now_ns)
            return [(now_ns, payload)]
        if self._in_outage(now_ns):
            c.dropped_outage += 1
            self._decide(key, "dropped_outage", 0, now_ns)
            return []
        if self._lost():
            c.dropped_loss += 1
            self._decide(key, "dropped_loss", 0, now_ns)
            return []
        send_ns = now_ns
        if p.rate_bps > 0.0:
            while self._queue and self._queue[0] <= now_ns:
                self._queue.popleft()
            if len(self._queue) >= p.queue_limit:
                c.dropped_queue += 1
                self._decide(key, "dropped_queue", 0, now_ns)
                return []
            start = max(now_ns, self._busy_until_ns)
            send_ns = start + round(len(payload) * 8 * 1e9 / p.rate_bps)
            self._busy_until_ns = send_ns
            self._queue.append(send_ns)
        copies = 2 if (p.duplicate and self.rng.random() < p.duplicate) else 1
        out: list[tuple[int, bytes]] = []
        for i in range(copies):
            at = send_ns + self._one_delay_ns()
            if p.fifo:
                at = max(at, self._last_deliver_ns)
            self._last_deliver_ns = max(self._last_deliver_ns, at)
            corrupt = bool(p.corrupt and self.rng.random() < p.corrupt)
            data = self._corrupt(payload) if corrupt else payload
            out.append((at, data))
            c.delivered += 1
            c.delay_sum_s += (at - now_ns) * 1e-9
            action = "corrupted" if corrupt else ("duplicated" if i else "delivered")
            self._decide(key, action, at - now_ns, now_ns)
        if copies == 2:
            c.duplicated += 1
        return out


@dataclass(frozen=True, slots=True)
class LinkRule:
    """Which profile applies to messages from ``sender`` to ``receiver``.

    Patterns are globs on node names (``robot_*``) and a key expression on
    keys; the first matching rule wins.
    """

    sender: str = "*"
    receiver: str = "*"
    keys: str = "**"
    profile: str = "ideal"


@dataclass(frozen=True, slots=True)
class LinksConfig:
    """The scenario's ``[links]`` table: named profiles and ordered rules."""

    profiles: dict[str, LinkProfile] = field(default_factory=dict)
    rules: tuple[LinkRule, ...] = ()

    def __post_init__(self) -> None:
        for i, r in enumerate(self.rules):
            if r.profile != "ideal" and r.profile not in self.profiles:
                raise ConfigError(
                    f"links.rules[{i}].profile: unknown profile {r.profile!r}; "
                    f"expected one of {', '.join(['ideal', *sorted(self.profiles)])}"
                )


def _glob(pattern: str, name: str) -> bool:
    import fnmatch

    return fnmatch.fnmatchcase(name, pattern)


class LinkTable:
    """Resolves (sender, receiver, key) to a :class:`Link`, live-updatable."""

    def __init__(self, config: LinksConfig, seed: int, epoch_ns: int = 0,
                 hook: DecisionHook | None = None) -> None:
        self.profiles: dict[str, LinkProfile] = {"ideal": IDEAL, **config.profiles}
        self.rules: list[LinkRule] = list(config.rules)
        self.seed = seed
        self.epoch_ns = epoch_ns
        self.hook = hook
        self.links: dict[str, Link] = {}
        self._resolved: dict[tuple[str, str, str], Link] = {}

    def _rule_for(self, sender: str, receiver: str, key: str) -> tuple[int, LinkRule] | None:
        for i, r in enumerate(self.rules):
            if _glob(r.sender, sender) and _glob(r.receiver, receiver) and keyexpr_matches(r.keys, key):
                return i, r
        return None

    def link(self, sender: str, receiver: str, key: str) -> Link:
        cache_key = (sender, receiver, key)
        found = self._resolved.get(cache_key)
        if found is not None:
            return found
        lk, _ = self._resolve(sender, receiver, key)
        self._resolved[cache_key] = lk
        return lk

    def _resolve(self, sender: str, receiver: str, key: str) -> tuple[Link, bool]:
        """The Link the rules give ``key`` now, and whether it was just made.

        One Link (one state, one generator) per node pair and rule key pattern,
        so every key that resolves to the same pattern shares it; a link that
        already exists is returned as it is (its profile is the caller's business).
        """
        hit = self._rule_for(sender, receiver, key)
        suffix = "" if hit is None or hit[1].keys == "**" else f"[{hit[1].keys}]"
        name = f"{sender}->{receiver}{suffix}"
        lk = self.links.get(name)
        if lk is not None:
            return lk, False
        profile = self.profiles[hit[1].profile] if hit else IDEAL
        lk = Link(name, profile, self.seed, self.epoch_ns, self.hook)
        self.links[name] = lk
        return lk, True

    def update(self, sender: str, receiver: str, keys: str, profile: LinkProfile,
               name: str = "") -> int:
        """Live change: ``profile`` now applies to matching links; returns how many links changed.

        The rule goes first so it also covers links not yet seen. Keys already
        seen are resolved again through the rules: a narrowed update
        (``keys`` not ``**``) moves the matching keys onto their own link
        (``sender->receiver[keys]``) and leaves the link they shared with the
        pair's other keys alone; a ``**`` update changes the shared link in
        place, its state kept. The count is of distinct links that now carry
        ``profile`` and did not (or are new), for keys seen so far.
        """
        label = name or f"live{len(self.profiles)}"
        self.profiles[label] = profile
        self.rules.insert(0, LinkRule(sender, receiver, keys, label))
        changed: set[str] = set()
        for s, r, k in list(self._resolved):
            if not (_glob(sender, s) and _glob(receiver, r) and keyexpr_matches(keys, k)):
                continue  # the new rule does not match: its resolution is unchanged
            lk, made = self._resolve(s, r, k)  # the new rule is first: it wins
            if made or lk.profile is not profile:
                lk.profile = profile
                changed.add(lk.name)
            self._resolved[(s, r, k)] = lk
        return len(changed)
