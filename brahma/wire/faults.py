"""Fault injection for the reliability tests: a lossy, late, duplicating, reordering link, and
pausing or killing a node's process.

Link faults act on the publish side of one node. `FaultyLink` is a `Link` whose publishers
pass every encoded message through a seeded `FaultSpec` before Zenoh sends it; the sequence
numbers are assigned before the fault, so a receiver's `LinkStats` sees exactly what a bad
network would show (a dropped message is a gap: lost; a duplicate: duplicates; a held message:
reordered; a delay: latency).

    link = open_link(1, rig="bench", listen=[...], inject="drop=0.1,delay=5ms,seed=1")
    link.faults_snapshot()       # what was injected, per topic

Spec string (what `brahma run --inject SPEC` takes): comma-separated KEY=VALUE items, each key
at most once, all optional:

    drop=P      probability that a message is not sent (P in 0..1, or a percentage "10%")
    dup=P       probability that it is sent twice
    reorder=P   probability that it is held back and sent right after the next message of its
                topic (or after hold, whichever comes first)
    delay=D     added latency, D a duration with its unit: 500us, 5ms, 0.2s (ns, us, ms, s)
    jitter=D    each message's delay is uniform in delay +- jitter (jitter <= delay); messages
                may then overtake each other, as on a real network
    hold=D      longest a reordered message waits for a successor (default 50ms)
    seed=N      seed of the fault decisions (default 0); each topic has its own stream of
                decisions, so a run is reproducible whatever the thread interleaving
    topics=A+B  only these topics (shell-style patterns, e.g. dac+device/*/sensors); default all
    nodes=A+B   only these rig nodes (the launcher's choice of where to inject); default all

"" or "none" is no fault. Bad specs raise `FaultSpecError` naming the item and what it expects.
"""

from __future__ import annotations

import fnmatch
import heapq
import itertools
import math
import os
import random
import re
import signal
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, fields
from typing import Any, Protocol

from brahma.errors import BrahmaError, ConfigError
from brahma.rt.threads import NamedThread
from brahma.wire.link import Clock, Link, LinkConfig

_UNITS_S = {"ns": 1e-9, "us": 1e-6, "ms": 1e-3, "s": 1.0}
_DURATION = re.compile(r"(\d+(?:\.\d*)?|\.\d+)(ns|us|ms|s)")
_NAME_LIST = re.compile(r"[A-Za-z0-9_*?/\[\]-]+(\+[A-Za-z0-9_*?/\[\]-]+)*")
DEFAULT_HOLD_S = 0.05


class FaultSpecError(ConfigError):
    """A fault spec string that cannot be used; the message names the item."""


class FaultError(BrahmaError):
    """A process fault (pause, resume, kill) could not be applied."""


def _fmt_duration(s: float) -> str:
    for unit, scale in (("s", 1.0), ("ms", 1e-3), ("us", 1e-6)):
        if s >= scale:
            return f"{s / scale:g}{unit}"
    return f"{s * 1e9:g}ns"


@dataclass(frozen=True)
class FaultSpec:
    """What to inject on a node's publishers (module docstring). Durations in s."""

    drop: float = 0.0
    dup: float = 0.0
    reorder: float = 0.0
    delay_s: float = 0.0
    jitter_s: float = 0.0
    hold_s: float = DEFAULT_HOLD_S
    seed: int = 0
    topics: tuple[str, ...] = ()
    nodes: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for name in ("drop", "dup", "reorder"):
            p = getattr(self, name)
            if isinstance(p, bool) or not isinstance(p, int | float) or not 0 <= p <= 1:
                raise FaultSpecError(f"{name} must be a probability in 0..1, got {p!r}")
        for name in ("delay_s", "jitter_s", "hold_s"):
            d = getattr(self, name)
            if isinstance(d, bool) or not isinstance(d, int | float) or not (
                    math.isfinite(d) and 0 <= d <= 60):
                raise FaultSpecError(f"{name} must be a duration in 0..60 s, got {d!r}")
        if self.jitter_s > self.delay_s:
            raise FaultSpecError(f"jitter {_fmt_duration(self.jitter_s)} exceeds delay "
                                 f"{_fmt_duration(self.delay_s)}: a delay would be negative")
        if self.reorder > 0 and self.hold_s <= 0:
            raise FaultSpecError("reorder needs hold > 0 (how long a held message may wait)")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise FaultSpecError(f"seed must be an integer >= 0, got {self.seed!r}")
        for name in ("topics", "nodes"):
            v = getattr(self, name)
            object.__setattr__(self, name, (v,) if isinstance(v, str) else tuple(v))

    # ---- the spec string
    @classmethod
    def parse(cls, text: str) -> FaultSpec:
        """The spec of a string such as "drop=0.1,delay=5ms,jitter=2ms,seed=1"."""
        if not isinstance(text, str):
            raise FaultSpecError(f"fault spec must be a string, got {type(text).__name__}")
        if text.strip().lower() in ("", "none"):
            return cls()
        values: dict[str, Any] = {}
        for item in text.split(","):
            key, eq, raw = item.strip().partition("=")
            key, raw = key.strip(), raw.strip()
            where = f"fault spec {text!r}, item {item.strip()!r}"
            if not eq or not key or not raw:
                raise FaultSpecError(f"{where}: expected KEY=VALUE items separated by commas, "
                                     f"keys {', '.join(_PARSERS)}")
            parse = _PARSERS.get(key)
            if parse is None:
                raise FaultSpecError(f"{where}: unknown key {key!r}; known: "
                                     f"{', '.join(_PARSERS)}")
            field = _FIELD.get(key, key)
            if field in values:
                raise FaultSpecError(f"{where}: {key} is given twice")
            try:
                values[field] = parse(raw)
            except ValueError as e:
                raise FaultSpecError(f"{where}: {e}") from None
        try:
            return cls(**values)
        except FaultSpecError as e:
            raise FaultSpecError(f"fault spec {text!r}: {e}") from None

    def __str__(self) -> str:
        """The canonical spec string (`parse(str(spec)) == spec`)."""
        out = []
        for name in ("drop", "dup", "reorder"):
            if getattr(self, name):
                out.append(f"{name}={getattr(self, name):g}")
        for key, field in (("delay", "delay_s"), ("jitter", "jitter_s")):
            if getattr(self, field):
                out.append(f"{key}={_fmt_duration(getattr(self, field))}")
        if self.hold_s != DEFAULT_HOLD_S:
            out.append(f"hold={_fmt_duration(self.hold_s)}")
        if self.seed:
            out.append(f"seed={self.seed}")
        for name in ("topics", "nodes"):
            if getattr(self, name):
                out.append(f"{name}={'+'.join(getattr(self, name))}")
        return ",".join(out) or "none"

    # ---- where it applies
    @property
    def active(self) -> bool:
        """Whether anything is injected at all."""
        return bool(self.drop or self.dup or self.reorder or self.delay_s)

    def applies_to_topic(self, topic: str) -> bool:
        return not self.topics or any(fnmatch.fnmatchcase(topic, p) for p in self.topics)

    def applies_to_node(self, node: str) -> bool:
        return not self.nodes or any(fnmatch.fnmatchcase(node, p) for p in self.nodes)


def _probability(raw: str) -> float:
    try:
        p = float(raw[:-1]) / 100 if raw.endswith("%") else float(raw)
    except ValueError:
        raise ValueError(f"expected a probability like 0.1 or 10%, got {raw!r}") from None
    if not 0 <= p <= 1:
        raise ValueError(f"a probability is in 0..1 (0%..100%), got {raw!r}")
    return p


def parse_duration(raw: str) -> float:
    """Seconds of a duration with its unit: "500us", "5ms", "0.2s", "100ns"."""
    m = _DURATION.fullmatch(raw.strip())
    if m is None:
        raise ValueError(f"expected a duration with a unit (ns, us, ms, s) like 5ms, got {raw!r}")
    return float(m.group(1)) * _UNITS_S[m.group(2)]


def _seed(raw: str) -> int:
    if not raw.isdigit():
        raise ValueError(f"expected an integer >= 0, got {raw!r}")
    return int(raw)


def _names(raw: str) -> tuple[str, ...]:
    if not _NAME_LIST.fullmatch(raw):
        raise ValueError(f"expected names or patterns joined by '+' (e.g. dac+device/*/sensors), "
                         f"got {raw!r}")
    return tuple(raw.split("+"))


_PARSERS = {"drop": _probability, "dup": _probability, "reorder": _probability,
            "delay": parse_duration, "jitter": parse_duration, "hold": parse_duration,
            "seed": _seed, "topics": _names, "nodes": _names}
_FIELD = {"delay": "delay_s", "jitter": "jitter_s", "hold": "hold_s"}
assert set(_FIELD.values()) | (set(_PARSERS) - set(_FIELD)) == {f.name for f in fields(FaultSpec)}


def as_spec(spec: str | FaultSpec | None) -> FaultSpec:
    """A FaultSpec from a spec string, a FaultSpec, or None (no fault)."""
    if spec is None:
        return FaultSpec()
    return spec if isinstance(spec, FaultSpec) else FaultSpec.parse(spec)


# --------------------------------------------------------------------------- decisions

@dataclass(frozen=True)
class Fate:
    """What happens to one message: dropped, or sent after each of `delays_s` (two entries:
    duplicated), or held for reordering (`hold`, never together with a duplicate)."""

    drop: bool
    delays_s: tuple[float, ...] = ()
    hold: bool = False


def decide(spec: FaultSpec, rng: random.Random) -> Fate:
    """One message's fate. Draws the same number of random values whatever the outcome, so a
    topic's decisions depend only on its seed and the message count."""
    r_drop, r_dup, r_hold = rng.random(), rng.random(), rng.random()
    j1, j2 = rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0)
    if r_drop < spec.drop:
        return Fate(drop=True)
    d = spec.delay_s
    if r_dup < spec.dup:  # a duplicate is not held too: its late copy would be a duplicate
        return Fate(drop=False, delays_s=(d + j1 * spec.jitter_s, d + j2 * spec.jitter_s))
    return Fate(drop=False, delays_s=(d + j1 * spec.jitter_s,), hold=r_hold < spec.reorder)


def topic_rng(spec: FaultSpec, topic: str) -> random.Random:
    """The decision stream of one topic (a str seed: SHA-512 based, the same in every run)."""
    return random.Random(f"brahma-faults/{spec.seed}/{topic}")


# --------------------------------------------------------------------------- the sender

class _Publisher(Protocol):
    def put(self, data: bytes) -> None: ...


class _Scheduler:
    """One thread that puts delayed messages at their due time (CLOCK_MONOTONIC)."""

    def __init__(self) -> None:
        self._heap: list[tuple[int, int, Any, bytes]] = []
        self._order = itertools.count()
        self._cond = threading.Condition()
        self._thread: threading.Thread | None = None
        self._closed = False
        self.unsent_at_close = 0
        self.errors = 0

    def at(self, due_ns: int, action: Any, data: bytes) -> None:
        """Call `action(data)` at `due_ns` (from the scheduler's thread)."""
        with self._cond:
            if self._closed:
                self.unsent_at_close += 1
                return
            heapq.heappush(self._heap, (due_ns, next(self._order), action, data))
            if self._thread is None:
                self._thread = NamedThread(target=self._run, name="faults:scheduler",
                                                daemon=True)
                self._thread.start()
            self._cond.notify()

    def _run(self) -> None:
        while True:
            with self._cond:
                while not self._closed and (
                        not self._heap or self._heap[0][0] > time.monotonic_ns()):
                    wait = None if not self._heap else (
                        self._heap[0][0] - time.monotonic_ns()) * 1e-9
                    self._cond.wait(wait)
                if self._closed:
                    return
                _, _, action, data = heapq.heappop(self._heap)
            try:
                action(data)
            except Exception:  # a closed session, say: counted, never raised into nowhere
                self.errors += 1

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self.unsent_at_close += len(self._heap)
            self._heap.clear()
            self._cond.notify()
        if self._thread is not None:
            self._thread.join(2.0)


class FaultyPublisher:
    """A Zenoh publisher behind a FaultSpec: `put` applies one message's `Fate`; everything
    else (matching_status, key_expr, undeclare) is the real publisher's."""

    def __init__(self, publisher: _Publisher, topic: str, spec: FaultSpec,
                 scheduler: _Scheduler) -> None:
        self._pub, self.topic, self.spec = publisher, topic, spec
        self._rng = topic_rng(spec, topic)
        self._scheduler = scheduler
        self._lock = threading.Lock()  # decisions in message order; the held slot
        self._held: bytes | None = None
        self._held_token = 0
        self.counts = dict.fromkeys(("messages", "dropped", "duplicated", "delayed", "held",
                                     "released_by_timeout", "sent"), 0)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._pub, name)

    def put(self, data: bytes) -> None:
        now = time.monotonic_ns()
        with self._lock:
            fate = decide(self.spec, self._rng)
            c = self.counts
            c["messages"] += 1
            if fate.drop:
                c["dropped"] += 1
                return
            c["duplicated"] += len(fate.delays_s) - 1
            hold = fate.hold
            for delay in fate.delays_s:
                action = self._hold_or_send if hold else self._send
                hold = False
                if delay > 0:
                    c["delayed"] += 1
                    self._scheduler.at(now + round(delay * 1e9), action, data)
                else:
                    action(data, locked=True)

    def _send(self, data: bytes, locked: bool = False) -> None:
        """Put `data`, then the held message (if any): the held one arrives after it."""
        if not locked:
            with self._lock:
                self._send(data, locked=True)
            return
        self._pub.put(data)
        self.counts["sent"] += 1
        if self._held is not None and self._held is not data:  # not its own duplicate
            held, self._held = self._held, None
            self._pub.put(held)
            self.counts["sent"] += 1

    def _hold_or_send(self, data: bytes, locked: bool = False) -> None:
        if not locked:
            with self._lock:
                self._hold_or_send(data, locked=True)
            return
        if self._held is not None:  # one held at a time: this one goes, releasing the other
            self._send(data, locked=True)
            return
        self._held = data
        self._held_token += 1
        self.counts["held"] += 1
        token = self._held_token
        self._scheduler.at(time.monotonic_ns() + round(self.spec.hold_s * 1e9),
                           lambda _d: self._release(token), b"")

    def _release(self, token: int) -> None:
        """The hold ran out without a successor: send the held message as it is."""
        with self._lock:
            if self._held is not None and self._held_token == token:
                held, self._held = self._held, None
                self.counts["held"] -= 1
                self.counts["released_by_timeout"] += 1
                self._pub.put(held)
                self.counts["sent"] += 1


class FaultyLink(Link):
    """A `Link` whose publishers on the spec's topics inject its faults (module docstring);
    `set_faults` changes them while it runs (a spec without faults passes every message).
    Receiving is untouched."""

    def __init__(self, config: LinkConfig, faults: str | FaultSpec,
                 clock: Clock = time.monotonic_ns) -> None:
        self.faults = as_spec(faults)
        self._which = self.faults  # whose topics= picks the faulted topics, for good
        self._scheduler = _Scheduler()
        self._faulty: dict[str, FaultyPublisher] = {}
        super().__init__(config, clock)

    @classmethod
    def open(cls, node_id: int, *, faults: str | FaultSpec = "", rig: str = "default",
             listen: Sequence[str] = (), connect: Sequence[str] = (),
             clock: Clock = time.monotonic_ns, **options: Any) -> FaultyLink:
        return cls(LinkConfig(node_id, rig, listen, connect, **options), faults, clock)

    def _declare_publisher(self, topic: str, qos: tuple[Any, Any]) -> Any:
        pub = super()._declare_publisher(topic, qos)
        if not self._which.applies_to_topic(topic):
            return pub
        faulty = FaultyPublisher(pub, topic, self.faults, self._scheduler)
        self._faulty[topic] = faulty  # a probe (no outlet yet) is replaced by the outlet
        return faulty

    def set_faults(self, faults: str | FaultSpec) -> None:
        """Change the faults from the next message on (e.g. a loss that starts mid-run). The
        topics that are faulted stay those of the spec the link was opened with (its topics=);
        each keeps its own stream of decisions."""
        spec = as_spec(faults)
        self.faults = spec
        for pub in self._faulty.values():
            with pub._lock:
                pub.spec = spec

    def faults_snapshot(self) -> dict[str, Any]:
        """The spec and, per faulted topic, messages / dropped / duplicated / delayed / held
        (sent out of order) / released_by_timeout / sent; JSON-ready."""
        return {"spec": str(self.faults),
                "topics": {t: dict(p.counts) for t, p in sorted(self._faulty.items())},
                "unsent_at_close": self._scheduler.unsent_at_close,
                "scheduler_errors": self._scheduler.errors}

    def close(self) -> None:
        """Delayed messages still waiting are not sent (counted in unsent_at_close)."""
        self._scheduler.close()
        super().close()


def open_link(node_id: int, *, inject: str | FaultSpec | None = None, node_name: str = "",
              **kwargs: Any) -> Link:
    """`Link.open(node_id, **kwargs)`, or a `FaultyLink` if `inject` has faults for this node
    (`nodes=` in the spec; `node_name` is the node's name in the rig)."""
    spec = as_spec(inject)
    if spec.active and spec.applies_to_node(node_name):
        return FaultyLink.open(node_id, faults=spec, **kwargs)
    return Link.open(node_id, **kwargs)


# --------------------------------------------------------------------------- processes

def _pid(proc: int | Any) -> int:
    pid = proc if isinstance(proc, int) else getattr(proc, "pid", None)
    if not isinstance(pid, int) or pid <= 0:
        raise FaultError(f"expected a process id or a Popen, got {proc!r}")
    return pid


def _signal(proc: int | Any, sig: signal.Signals) -> int:
    pid = _pid(proc)
    try:
        os.kill(pid, sig)
    except ProcessLookupError:
        raise FaultError(f"cannot send {sig.name} to process {pid}: no such process") from None
    except PermissionError:
        raise FaultError(f"cannot send {sig.name} to process {pid}: not permitted") from None
    return pid


def pause(proc: int | Any) -> None:
    """Freeze a node's process (SIGSTOP): it neither computes nor sends, its sockets stay open
    (a hung node, not a dead one)."""
    _signal(proc, signal.SIGSTOP)


def resume(proc: int | Any) -> None:
    """Let a paused process run again (SIGCONT)."""
    _signal(proc, signal.SIGCONT)


@contextmanager
def paused(proc: int | Any) -> Iterator[None]:
    """The process is frozen inside the block and resumed after it, whatever happens."""
    pause(proc)
    try:
        yield
    finally:
        try:
            resume(proc)
        except FaultError:
            pass  # it died meanwhile


def kill(proc: int | Any) -> None:
    """Kill a node's process at once (SIGKILL: no handler, no cleanup, no flush). A Popen is
    also reaped, so its returncode is -SIGKILL afterwards."""
    _signal(proc, signal.SIGKILL)
    wait = getattr(proc, "wait", None)
    if callable(wait):
        wait()
