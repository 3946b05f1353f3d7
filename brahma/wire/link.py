"""The network link between HIL nodes, on Zenoh (spec §0, §6; DESIGN: messaging).

Peer mode with explicit TCP endpoints and no multicast scouting (the rig's machines are named,
not discovered; the build machine has only loopback). Every message is `brahma.wire.schema`
bytes on the key `brahma/<rig>/<topic>`.

    link = Link.open(1, rig="bench", listen=["tcp/127.0.0.1:7447"])
    dac = link.subscribe("dac", DacOut)          # an Inbox: queue + latest value + stats
    link.publish("sensors", SensorsIn(counts, adc), tick=k)
    msg = dac.poll()                             # non-blocking; None if nothing new
    s = dac.latest()                             # brahma.rt.ports.Sample: .value, .tick
    link.ping(2)                                 # round trip to node 2, s (or None)
    link.snapshot()                              # counters and latencies, JSON-ready
    link.close()

With `LinkConfig.auth` (a run's `brahma.wire.auth.LinkAuth`) every message on a protected topic
is signed, and an Inbox refuses, counts and reports (`Link.refusals`) a message without a valid
tag, from a sender not in the rig's plan, or replayed (a sequence number not above the sender's
newest on that topic): a refused message reaches no reader.

Subscriber callbacks run in Zenoh's threads. There an Inbox only decodes, counts, appends to a
bounded deque and swaps the latest-value reference (no waiting on the real-time side), and
counts every error instead of raising it into Zenoh.
"""

from __future__ import annotations

import json
import re
import socket
import threading
import time
import weakref
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import zenoh

from brahma.errors import BrahmaError, ConfigError
from brahma.rt.ports import Mailbox, Sample
from brahma.wire.auth import AuthRefusedError, LinkAuth, Refusals
from brahma.wire.schema import (
    BROADCAST,
    DEFAULT_MAX_BYTES,
    FLAG_SIMULATED,
    HEADER_BYTES,
    MAGIC,
    SCHEMA_VERSION,
    Body,
    Kind,
    Message,
    MessageError,
    Ping,
    Pong,
    decode,
    encode,
)
from brahma.wire.stats import LatencyRecorder, LinkStats

Clock = Callable[[], int]
_CHUNK = r"[A-Za-z0-9_-]+"
_TOPIC = re.compile(rf"{_CHUNK}(/{_CHUNK})*")
_ENDPOINT = re.compile(r"(tcp|udp)/(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9.-]+):(\d{1,5})")
_INTERNAL = "_link"  # topics of the link itself (ping/pong); not for applications
_POLL_S = 0.0005  # a polled inbox's wait: how often it looks into the ring

# QoS per kind: a real-time stream drops a message rather than wait for room in the send queue
# (Zenoh waits 1 ms before dropping; the receiver counts the drop as lost), control traffic
# waits. Express (no batching) keeps latency low; with DROP it loses back-to-back bursts when
# the machine is loaded, which one frame per tick is not.
_DROP, _BLOCK = zenoh.CongestionControl.DROP, zenoh.CongestionControl.BLOCK
_RT, _DATA = zenoh.Priority.REAL_TIME, zenoh.Priority.DATA
_QOS = MappingProxyType({
    Kind.DAC_OUT: (_DROP, _RT), Kind.SENSORS_IN: (_DROP, _RT), Kind.PING: (_DROP, _RT),
    Kind.PONG: (_DROP, _RT), Kind.HEARTBEAT: (_DROP, _DATA), Kind.COMMAND: (_BLOCK, _RT),
    Kind.PARAM_WRITE: (_BLOCK, _DATA), Kind.PARAM_ACK: (_BLOCK, _DATA),
    Kind.STATUS: (_BLOCK, _DATA), Kind.EXTERNAL: (_BLOCK, _DATA), Kind.SIGNAL: (_DROP, _RT)})
_RAW_QOS = (_BLOCK, _DATA)


class LinkError(BrahmaError):
    """The link cannot be opened, or is used after close."""


def _topic(topic: str) -> str:
    if not isinstance(topic, str) or not _TOPIC.fullmatch(topic):
        raise ConfigError(f"topic {topic!r}: expected chunks of letters, digits, '_' or '-' "
                          f"separated by '/' (no wildcards)")
    return topic


@dataclass(frozen=True)
class LinkConfig:
    """How one node joins the rig's network.

    listen/connect: Zenoh endpoints "tcp/<host>:<port>" (or udp). A node that only connects
    needs no listen endpoint. `simulated` sets FLAG_SIMULATED on every message sent.
    """

    node_id: int
    rig: str = "default"
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    max_message_bytes: int = DEFAULT_MAX_BYTES
    queue_size: int = 256  # default depth of an Inbox's queue
    simulated: bool = False
    auth: LinkAuth | None = None  # sign and check every protected topic (module docstring)
    # the listener: a connection has this long to finish Zenoh's handshake, and this many may
    # wait at once (Zenoh's defaults, 10 s and 100, let 200 idle TCP connections lock new
    # peers out for 10 s; a loopback handshake takes milliseconds; issue 14)
    accept_timeout_ms: int = 3000
    accept_pending: int = 512

    def __post_init__(self) -> None:
        if not isinstance(self.node_id, int) or not 0 <= self.node_id < BROADCAST:
            raise ConfigError(f"node_id {self.node_id!r}: expected an int in 0..{BROADCAST - 1}")
        if not isinstance(self.rig, str) or not re.fullmatch(_CHUNK, self.rig):
            raise ConfigError(f"rig {self.rig!r}: expected letters, digits, '_' or '-'")
        for name in ("listen", "connect"):
            eps = getattr(self, name)
            eps = (eps,) if isinstance(eps, str) else tuple(eps)
            for ep in eps:
                m = _ENDPOINT.fullmatch(ep) if isinstance(ep, str) else None
                if m is None or int(m.group(3)) > 65535:
                    raise ConfigError(f"{name} endpoint {ep!r}: expected 'tcp/<host>:<port>' "
                                      f"(or udp/...), port 0..65535")
            object.__setattr__(self, name, eps)
        if not self.listen and not self.connect:
            raise ConfigError("a link needs at least one listen or connect endpoint")
        if not HEADER_BYTES < self.max_message_bytes <= 1 << 24:
            raise ConfigError(f"max_message_bytes {self.max_message_bytes}: expected "
                              f"{HEADER_BYTES + 1}..{1 << 24}")
        if self.queue_size < 1:
            raise ConfigError(f"queue_size {self.queue_size}: expected >= 1")

    def key(self, topic: str) -> str:
        return f"brahma/{self.rig}/{_topic(topic)}"

    def zenoh_config(self) -> zenoh.Config:
        """Peer mode, these endpoints only: no multicast scouting and no gossip, so the node
        talks to exactly the peers it was told about."""
        cfg = zenoh.Config()
        cfg.insert_json5("mode", json.dumps("peer"))
        cfg.insert_json5("scouting/multicast/enabled", "false")
        cfg.insert_json5("scouting/gossip/enabled", "false")
        cfg.insert_json5("listen/endpoints", json.dumps(list(self.listen)))
        cfg.insert_json5("connect/endpoints", json.dumps(list(self.connect)))
        # return at once instead of waiting (up to 0.5 s, seen intermittently) for the peers'
        # declarations: callers wait explicitly (wait_for_peers / wait_for_subscribers)
        cfg.insert_json5("open/return_conditions/declares", "false")
        cfg.insert_json5("transport/unicast/accept_timeout", str(int(self.accept_timeout_ms)))
        cfg.insert_json5("transport/unicast/accept_pending", str(int(self.accept_pending)))
        return cfg


class Inbox:
    """What one subscription receives: a bounded FIFO (oldest dropped when full, counted), a
    latest-value mailbox, per-sender `LinkStats`, and counts of rejected messages.

    `_receive` runs in Zenoh's thread; everything else is for the reader's side. A polled
    inbox (`Link.subscribe(polled=True)`) has no thread: Zenoh keeps the newest `queue_size`
    samples in its own ring (older ones dropped there, seen as lost by the stream statistics)
    and the reader's `poll`, `drain`, `latest` and `wait` take them in, in the reader's thread.
    So a real-time loop reading a fast stream does not share the GIL with a callback thread
    waking for every message; the latency its statistics show includes the time a message
    waited in the ring for the read. One reader thread only; `stats` and `snapshot` (any
    thread) show what was taken in so far.
    """

    def __init__(self, topic: str, kind: type[Body] | None, queue_size: int, max_bytes: int,
                 callback: Callable[[Message], None] | None, clock: Clock,
                 auth: tuple[LinkAuth, str, Refusals] | None = None,
                 dedupe: bool = True) -> None:
        self.topic = topic
        self._dedupe = dedupe  # False: a message is delivered even if its seq is not new
        self._auth = auth  # (the run's auth, the Zenoh key, where refusals are reported)
        self.kind = kind
        self._queue: deque[Message] = deque(maxlen=queue_size)
        self._mailbox: Mailbox[Message] = Mailbox(topic)
        self._callback = callback
        self._max_bytes = max_bytes
        self._clock = clock
        self._streams: dict[int, LinkStats] = {}
        self._errors: dict[str, int] = {}
        self._last_error = ""
        self._counts = {"overflow": 0, "wrong_kind": 0}
        self._lock = threading.Lock()  # guards creation of streams and the error counts
        self._ready = threading.Event()
        self._ring: Any = None  # a polled inbox: the Zenoh subscriber holding the ring

    # --- Zenoh side
    def _on_sample(self, sample: zenoh.Sample) -> None:
        recv_ns = self._clock()
        try:
            self._receive(sample.payload.to_bytes(), recv_ns)
        except Exception as e:  # nothing may escape into Zenoh's thread
            self._count_error("internal", f"{type(e).__name__}: {e}")

    def _receive(self, data: bytes, recv_ns: int) -> None:
        auth = self._auth
        if auth is not None:
            try:
                data = auth[0].check(auth[1], data)
            except AuthRefusedError as e:
                self._refuse(e.reason, _claimed_id(data), str(e))
                return
        try:
            msg = decode(data, self._max_bytes)
        except MessageError as e:
            self._count_error(e.reason.value, str(e))
            return
        if auth is not None and not auth[0].allows(msg.node_id):
            self._refuse("unknown_sender", msg.node_id,
                         f"node {msg.node_id} is not in the rig's plan")
            return
        if self.kind is not None and not isinstance(msg.body, self.kind):
            self._bump("wrong_kind")
            return
        stats = self._streams.get(msg.node_id)
        if stats is None:
            with self._lock:
                stats = self._streams.setdefault(msg.node_id, LinkStats())
        arrival = stats.record(msg.seq, msg.stamp_ns, recv_ns)
        if not arrival.deliver and (self._dedupe or auth is not None):
            if auth is not None:
                self._refuse("replay", msg.node_id, f"seq {msg.seq} from node {msg.node_id} "
                             f"is not above its newest ({stats.last_seq})")
            return
        if arrival.newest:
            self._mailbox.write(msg, msg.tick)
        if len(self._queue) == self._queue.maxlen:
            self._bump("overflow")
        self._queue.append(msg)
        self._ready.set()
        if self._callback is not None:
            try:
                self._callback(msg)
            except Exception as e:  # a user callback must not break the link
                self._count_error("callback", f"{type(e).__name__}: {e}")

    def _bump(self, name: str) -> None:
        with self._lock:
            self._counts[name] += 1

    def _refuse(self, reason: str, claimed: int | None, text: str) -> None:
        self._count_error(reason, text)
        assert self._auth is not None
        self._auth[2].add(reason, claimed, self.topic, text)

    def _count_error(self, reason: str, text: str) -> None:
        with self._lock:
            self._errors[reason] = self._errors.get(reason, 0) + 1
            self._last_error = text

    # --- reader side
    @property
    def polled(self) -> bool:
        return self._ring is not None

    def _take_in(self) -> None:
        """A polled inbox: receive what waits in Zenoh's ring (the reader's thread)."""
        ring = self._ring
        if ring is not None:
            while (sample := ring.try_recv()) is not None:
                self._on_sample(sample)

    def poll(self) -> Message | None:
        """The oldest queued message, or None; never blocks."""
        self._take_in()
        try:
            return self._queue.popleft()
        except IndexError:
            return None

    def drain(self) -> list[Message]:
        """Every queued message, oldest first; never blocks."""
        out = []
        while (m := self.poll()) is not None:
            out.append(m)
        return out

    def latest(self) -> Sample[Message] | None:
        """The newest message (by sequence) and the tick it was written at; not dequeued."""
        self._take_in()
        return self._mailbox.read()

    def wait(self, timeout_s: float) -> Message | None:
        """The oldest queued message, waiting up to `timeout_s`. Not for real-time loops."""
        deadline = time.monotonic() + timeout_s
        while True:
            m = self.poll()
            if m is not None:
                return m
            self._ready.clear()
            m = self.poll()
            if m is not None:
                return m
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return None
            if self._ring is not None:  # nobody sets `_ready`: look again in a moment
                time.sleep(min(remaining, _POLL_S))
            elif not self._ready.wait(remaining):
                return None

    def stats(self, node_id: int) -> LinkStats | None:
        """The stream statistics of messages from `node_id`, if any arrived."""
        return self._streams.get(node_id)

    @property
    def errors(self) -> dict[str, int]:
        """Rejected messages by reason (`schema.Reason` values, 'callback', 'internal')."""
        with self._lock:
            return dict(self._errors)

    def snapshot(self) -> dict[str, Any]:
        with self._lock:
            out: dict[str, Any] = {"errors": dict(self._errors), "last_error": self._last_error,
                                   **self._counts, "queued": len(self._queue)}
            streams = dict(self._streams)
        out["streams"] = {str(n): s.snapshot() for n, s in sorted(streams.items())}
        return out


def _claimed_id(data: bytes) -> int | None:
    """The sender id a frame's header claims (unchecked), or None if it has no header."""
    if len(data) < HEADER_BYTES or not data.startswith(MAGIC):
        return None
    return int.from_bytes(data[8:10], "little")


@dataclass
class _Outlet:
    """One published topic: its Zenoh publisher, next sequence number and counters."""

    publisher: Any
    key_expr: str = ""
    signed: bool = False  # the link's auth signs this topic
    seq: int = 0
    messages: int = 0
    raw: int = 0
    bytes: int = 0
    lock: threading.Lock = field(default_factory=threading.Lock)


class Link:
    """One node's session on the rig's network. Open with `Link.open`; close with `close`."""

    def __init__(self, config: LinkConfig, clock: Clock = time.monotonic_ns) -> None:
        self.config = config
        self._clock = clock
        self._flags = FLAG_SIMULATED if config.simulated else 0
        try:
            self._session = zenoh.open(config.zenoh_config())
        except zenoh.ZError as e:
            raise LinkError(f"node {config.node_id}: cannot open the link (listen "
                            f"{list(config.listen)}, connect {list(config.connect)}): "
                            f"{e}") from None
        self._closed = False
        self._lock = threading.Lock()
        self._outlets: dict[str, _Outlet] = {}
        self._inboxes: list[Inbox] = []
        self._entities: list[Any] = []  # declared Zenoh subscribers and publishers
        # Zenoh runs each subscriber's Python callback in its own non-daemon Python thread,
        # which blocks the interpreter's exit while the session is open
        # (eclipse-zenoh/zenoh-python#434). So a link nobody closed is closed at exit, before
        # those threads are joined (threading's pre-join hook, as concurrent.futures uses).
        self._finalizer = weakref.finalize(self, _shutdown, self._session, self._entities)
        threading._register_atexit(self._finalizer)
        self._rtt: dict[int, LatencyRecorder] = {}
        self.refusals = Refusals()  # messages refused by the link's auth (any inbox)
        me = config.node_id
        self._subscribe(f"{_INTERNAL}/ping/{me}", Ping, 4, self._answer_ping)
        self._pongs = self._subscribe(f"{_INTERNAL}/pong/{me}", Pong, 64, self._record_pong)

    @classmethod
    def open(cls, node_id: int, *, rig: str = "default", listen: Sequence[str] = (),
             connect: Sequence[str] = (), clock: Clock = time.monotonic_ns,
             **options: Any) -> Link:
        """Open a peer session; `options` are the other `LinkConfig` fields."""
        return cls(LinkConfig(node_id, rig, listen, connect, **options), clock)

    @property
    def node_id(self) -> int:
        return self.config.node_id

    @property
    def closed(self) -> bool:
        return self._closed

    def _check_open(self) -> None:
        if self._closed:
            raise LinkError(f"node {self.node_id}: the link is closed")

    # --- publishing
    def _outlet(self, topic: str, qos: tuple[Any, Any]) -> _Outlet:
        """The topic's publisher, declared on first use with `qos` (congestion, priority)."""
        out = self._outlets.get(topic)
        if out is None:
            with self._lock:
                self._check_open()
                out = self._outlets.get(topic)
                if out is None:
                    auth = self.config.auth
                    out = self._outlets[topic] = _Outlet(
                        self._declare_publisher(topic, qos), self.config.key(topic),
                        auth is not None and auth.protects(topic))
                    self._entities.append(out.publisher)
        return out

    def _declare_publisher(self, topic: str, qos: tuple[Any, Any]) -> Any:
        congestion, priority = qos
        return self._session.declare_publisher(self.config.key(topic), express=True,
                                               congestion_control=congestion, priority=priority)

    def publish(self, topic: str, body: Body, *, tick: int, reliable: bool = False) -> Message:
        """Send `body` on `topic` as data of base tick `tick`; returns the message sent.

        Sequence numbers count per topic from 0. The first message on a topic sets its QoS:
        I/O frames, heartbeats and pings are dropped when the send queue is full (a control
        loop wants the next sample, not an old one; the receiver counts it lost); commands,
        parameters and status wait for room instead, as does any topic first sent `reliable`
        (a lockstep run, which must not lose a sample).
        """
        if _topic(topic).startswith(_INTERNAL):
            raise ConfigError(f"topic {topic!r}: '{_INTERNAL}...' is reserved for the link")
        return self._publish(topic, body, tick, reliable)

    def _publish(self, topic: str, body: Body, tick: int, reliable: bool = False) -> Message:
        congestion, priority = _QOS[body.KIND]
        out = self._outlet(topic, (_BLOCK if reliable else congestion, priority))
        with out.lock:
            msg = Message(body, self.node_id, out.seq, tick, self._clock(), self._flags)
            data = encode(msg, self.config.max_message_bytes)
            self._put(out, data if not out.signed else self.config.auth.sign(out.key_expr, data))
            out.seq += 1
            out.messages += 1
        return msg

    def publish_raw(self, topic: str, data: bytes) -> None:
        """Send bytes as they are (pre-encoded or deliberately malformed); for tests and tools.
        A topic first used here waits for room in the send queue rather than dropping."""
        out = self._outlet(topic, _RAW_QOS)
        with out.lock:
            data = bytes(data)
            self._put(out, data if not out.signed else self.config.auth.sign(out.key_expr, data))
            out.raw += 1

    def _put(self, out: _Outlet, data: bytes) -> None:
        self._check_open()
        try:
            out.publisher.put(data)
        except zenoh.ZError as e:
            raise LinkError(f"node {self.node_id}: put on {out.publisher.key_expr} failed: "
                            f"{e}") from None
        out.bytes += len(data)

    # --- subscribing
    def subscribe(self, topic: str, kind: type[Body] | None = None, *,
                  callback: Callable[[Message], None] | None = None,
                  queue_size: int | None = None, polled: bool = False,
                  dedupe: bool = True) -> Inbox:
        """An Inbox for `topic`. With `kind`, messages of other kinds are counted and dropped.
        `callback(msg)` runs in Zenoh's thread after the message is queued: it must not block.
        `polled`: no thread; the reader takes the messages in (`Inbox`), no callback.
        `dedupe` False (an unauthenticated topic whose reader checks each message itself, e.g.
        External Mode's requests): duplicates and old sequence numbers are counted but still
        delivered, so a forger claiming a sender's id with a higher seq cannot silence it."""
        if polled and callback is not None:
            raise ConfigError(f"topic {topic!r}: a polled inbox has no callback (no thread "
                              "runs it)")
        return self._subscribe(_topic(topic), kind, queue_size or self.config.queue_size,
                               callback, polled, dedupe)

    def _subscribe(self, topic: str, kind: type[Body] | None, queue_size: int,
                   callback: Callable[[Message], None] | None, polled: bool = False,
                   dedupe: bool = True) -> Inbox:
        auth = self.config.auth
        inbox = Inbox(topic, kind, queue_size, self.config.max_message_bytes, callback,
                      self._clock, None if auth is None or not auth.protects(topic)
                      else (auth, self.config.key(topic), self.refusals), dedupe)
        with self._lock:
            self._check_open()
            handler = zenoh.handlers.RingChannel(queue_size) if polled else inbox._on_sample
            sub = self._session.declare_subscriber(self.config.key(topic), handler)
            if polled:
                inbox._ring = sub
            self._inboxes.append(inbox)
            self._entities.append(sub)
        return inbox

    # --- connection state
    def peers(self) -> list[str]:
        """Zenoh ids of the peers this session is connected to now."""
        self._check_open()
        return [str(z) for z in self._session.info.peers_zid()]

    def wait_for_peers(self, count: int = 1, timeout_s: float = 10.0) -> bool:
        """Whether at least `count` peers were connected within `timeout_s`."""
        return _poll_until(lambda: len(self.peers()) >= count, timeout_s)

    def wait_for_subscribers(self, topic: str, timeout_s: float = 10.0) -> bool:
        """Whether some subscriber (anywhere) matched `topic` within `timeout_s`."""
        out = self._outlets.get(_topic(topic))
        if out is not None:
            return _poll_until(lambda: out.publisher.matching_status.matching, timeout_s)
        with self._lock:  # a probe, so that the first real message still chooses the QoS
            self._check_open()
            probe = self._declare_publisher(topic, _RAW_QOS)
        try:
            return _poll_until(lambda: probe.matching_status.matching, timeout_s)
        finally:
            probe.undeclare()

    # --- round trips
    def _answer_ping(self, msg: Message) -> None:
        self._publish(f"{_INTERNAL}/pong/{msg.node_id}",
                      Pong(msg.node_id, msg.seq, msg.stamp_ns), msg.tick)

    def _record_pong(self, msg: Message) -> None:
        rtt = self._clock() - msg.body.ping_stamp_ns
        rec = self._rtt.get(msg.node_id)
        if rec is None:
            with self._lock:
                rec = self._rtt.setdefault(msg.node_id, LatencyRecorder())
        rec.add(rtt)

    def send_ping(self, target_node: int, tick: int = 0) -> Message:
        """Send a ping to `target_node` without waiting; its pong lands in the RTT statistics."""
        return self._publish(f"{_INTERNAL}/ping/{target_node}", Ping(target_node), tick)

    def ping(self, target_node: int, timeout_s: float = 1.0) -> float | None:
        """Round-trip time to `target_node` in seconds, or None without a pong in `timeout_s`.
        Call from one thread at a time (pongs of other pings are discarded)."""
        sent = self.send_ping(target_node)
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            m = self._pongs.wait(left)
            if m is not None and m.node_id == target_node and m.body.ping_seq == sent.seq:
                return (self._clock() - m.body.ping_stamp_ns) * 1e-9
        return None

    def wait_for_node(self, target_node: int, timeout_s: float = 10.0) -> bool:
        """Whether `target_node` answered a ping within `timeout_s`: both directions work."""
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            if self.ping(target_node, timeout_s=min(0.2, left)) is not None:
                return True
        return False

    def rtt_ns(self, target_node: int) -> LatencyRecorder | None:
        """Round-trip times of all pongs from `target_node` so far."""
        return self._rtt.get(target_node)

    # --- reports and lifecycle
    def snapshot(self) -> dict[str, Any]:
        """Everything counted so far, JSON-ready, for run logs."""
        with self._lock:
            outlets = dict(self._outlets)
            inboxes = list(self._inboxes)
            rtt = dict(self._rtt)
        received: dict[str, Any] = {}
        for inbox in inboxes:
            name, n = inbox.topic, 2
            while name in received:
                name, n = f"{inbox.topic}[{n}]", n + 1
            received[name] = inbox.snapshot()
        return {
            "node_id": self.node_id, "rig": self.config.rig, "schema_version": SCHEMA_VERSION,
            "clock": "CLOCK_MONOTONIC (time.monotonic_ns)",
            "sent": {t: {"messages": o.messages, "raw": o.raw, "bytes": o.bytes,
                         "next_seq": o.seq} for t, o in sorted(outlets.items())},
            "received": received,
            "rtt": {str(n): r.summary() for n, r in sorted(rtt.items())},
            "authenticated": self.config.auth is not None,
            "refused": self.refusals.snapshot(),
        }

    def close(self) -> None:
        """Undeclare everything and close the session; idempotent."""
        with self._lock:
            self._closed = True
        self._finalizer()  # runs _shutdown once

    def __enter__(self) -> Link:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _shutdown(session: Any, entities: list[Any]) -> None:
    for entity in entities:
        entity.undeclare()
    session.close()


def _poll_until(condition: Callable[[], bool], timeout_s: float, period_s: float = 0.005) -> bool:
    deadline = time.monotonic() + timeout_s
    while True:
        if condition():
            return True
        if time.monotonic() >= deadline:
            return False
        time.sleep(period_s)


def free_local_port(host: str = "127.0.0.1") -> int:
    """A TCP port that was free on `host` a moment ago (bound to port 0, then released); for
    tests and benchmarks. Another process may take it before it is used."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]
