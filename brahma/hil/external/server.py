"""The External Mode server on the target (spec §0, §6; thesis §5: Simulink External Mode).

The host lists parameters and signals, changes parameters live, runs and stops the model,
E-stops it, and watches decimated signals and the task timing, over the Zenoh link, while the
real-time loop runs. As in the thesis, the host link is a separate task: the server has its own
threads and never blocks the loop. It touches the loop only through the `ParamServer` (changes
are validated at once and applied together at a tick boundary), the `TapSet` (read without
blocking the writer) and the target's `RunControl`.

    server = ExternalModeServer("tcp/127.0.0.1:7450", params, taps, control, token="s3cret")
    server.start()          # threads: requests, stream; E-stop is handled in the link's thread
    ...
    server.close()

Access: every write and every command (E-stop included) needs the token, compared with
`hmac.compare_digest`; reads (listings, status, streams) are open. Rejected attempts are counted,
logged (logger "brahma.hil.external.server") and passed to `on_reject`. Endpoints must be loopback
unless `allow_remote=True`. A malformed request is counted and, when its sender is known (the
link header decoded), answered with BAD_REQUEST.

Abuse (issue 14; docs/external_mode.md "Abuse"): the token is checked as a request arrives,
before any queue. Requests with a valid token (any request may carry one) go to the
authenticated lane, served first and never budgeted; the others (reads, refusals, malformed
requests) cost their claimed sender's `Budget` and a shared one: beyond it they are dropped
unanswered (counter "throttled"), so a flood cannot fill the queue, and its log lines are
limited (`LogLimiter`). E-stop has its own topic and subscriber (its own thread), never behind
a queue or a flood of requests. Of `max_streams` stream slots, `reserved_streams` are for token
holders only, an unauthenticated request cannot replace or stop a token holder's stream, and a
stream without the token gets at most OPEN_STREAM_MAX_HZ samples/s per signal.

Topics (under the link's rig): requests on `ext/request`, E-stop on `ext/estop`; replies to node
N on `ext/reply/N` (an E-stop's on `ext/reply/N/estop`); its stream on `ext/stream/N`.
"""

from __future__ import annotations

import hmac
import ipaddress
import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Protocol, runtime_checkable

import numpy as np

from brahma.errors import BrahmaError, ConfigError
from brahma.hil.external.budget import Budget, LogLimiter
from brahma.hil.external.defaults import DEFAULT_PORT
from brahma.hil.external.protocol import (
    VALUE_REASONS,
    Ack,
    ExtBody,
    ExtOp,
    GetStatus,
    ListParams,
    ListSignals,
    ParamInfo,
    ParamList,
    ReplyStatus,
    RunCommand,
    RunReport,
    SetParams,
    SignalBlock,
    SignalFrame,
    SignalInfo,
    SignalList,
    StreamRequest,
    carries_token,
    decode_body,
    encode_body,
    token_field,
)
from brahma.rates import BASE_RATE_HZ
from brahma.rt.params import ParameterError, ParamServer
from brahma.rt.taps import TapSet
from brahma.rt.threads import NamedThread
from brahma.wire.link import Link
from brahma.wire.schema import (
    HEADER_BYTES,
    CommandCode,
    External,
    Message,
    MessageError,
    NodeState,
)

log = logging.getLogger("brahma.hil.external.server")

REQUEST_TOPIC = "ext/request"
ESTOP_TOPIC = "ext/estop"
SERVER_NODE = 0
LOG_LINES_PER_WINDOW = 64  # refusal and malformed-request lines per 10 s; the rest summed
OPEN_STREAM_MAX_HZ = 100.0  # samples/s per signal of a stream asked for without the token


def reply_topic(node_id: int) -> str:
    return f"ext/reply/{node_id}"


def estop_reply_topic(node_id: int) -> str:
    return f"ext/reply/{node_id}/estop"


def stream_topic(node_id: int) -> str:
    return f"ext/stream/{node_id}"


class RunControlError(BrahmaError):
    """The target refuses a run command; the message says why (sent back as REFUSED)."""


@runtime_checkable
class RunControl(Protocol):
    """What the target implements for the host. Each call comes from a server thread (not the
    loop), must be thread-safe and return quickly, and returns the base tick it took effect at.

    estop: latch every output at 0 from the next controller step after the returned tick, until
    reset. status: the run state, current tick and live task timing (`external_timing`).
    """

    def start(self) -> int: ...

    def stop(self) -> int: ...

    def reset(self) -> int: ...

    def estop(self) -> int: ...

    def status(self) -> RunReport: ...


@dataclass(frozen=True)
class RejectRecord:
    """One refused attempt: who, what, why (passed to `on_reject`, logged)."""

    node_id: int
    what: str
    reason: str
    time_s: float


@dataclass
class _Stream:
    """One client's signal stream: names, tick stride and per-tap read state."""

    names: tuple[str, ...]
    stride: int
    cursors: dict[str, int]
    last_bucket: dict[str, int]
    lost: dict[str, int]
    frame: int = 0
    created_s: float = field(default_factory=time.monotonic)
    unmatched_since: float | None = None
    authed: bool = False  # asked for with a valid token (a reserved slot; not displaced)


class _Lanes:
    """The request thread's two bounded queues: the authenticated lane is served first."""

    def __init__(self, auth_size: int, open_size: int) -> None:
        self._lanes: dict[bool, deque[tuple[Message, ExtBody, bool]]] = {
            True: deque(), False: deque()}
        self._sizes = {True: auth_size, False: open_size}
        self._cond = threading.Condition()

    def put(self, item: tuple[Message, ExtBody, bool]) -> bool:
        """Queue `item` (msg, body, authenticated) in its lane; False if that lane is full."""
        lane = self._lanes[item[2]]
        with self._cond:
            if len(lane) >= self._sizes[item[2]]:
                return False
            lane.append(item)
            self._cond.notify()
        return True

    def get(self, timeout_s: float) -> tuple[Message, ExtBody, bool] | None:
        with self._cond:
            self._cond.wait_for(lambda: self._lanes[True] or self._lanes[False], timeout_s)
            for authed in (True, False):
                if self._lanes[authed]:
                    return self._lanes[authed].popleft()
        return None


def _ticking(report: RunReport) -> bool:
    """Whether the loop behind a run report is ticking, so a write applies at its next tick
    boundary: RUNNING, or READY / ESTOP with a tick (the outputs held or latched at 0 V on a
    live loop, as `brahma.hil.external.target_control.TargetControl` reports them; READY or ESTOP
    before the first tick, tick -1, is a run not begun)."""
    return report.state == NodeState.RUNNING or (
        report.state in (NodeState.READY, NodeState.ESTOP) and report.tick >= 0)


def check_loopback(endpoints: Sequence[str], what: str) -> None:
    """ConfigError unless every endpoint's host is a loopback address or 'localhost'."""
    for ep in endpoints:
        host = ep.split("/", 1)[-1].rsplit(":", 1)[0].strip("[]")
        try:
            ok = host == "localhost" or ipaddress.ip_address(host).is_loopback
        except ValueError:
            ok = False
        if not ok:
            raise ConfigError(f"{what} endpoint {ep!r} is not on loopback; External Mode binds "
                              "to 127.0.0.1 unless allow_remote=True")


class ExternalModeServer:
    """The target side of External Mode; see the module docstring.

    link_or_endpoints: an open `Link` to share, or listen endpoint(s) for a link of its own.
    stream_hz: signal frames per second to each streaming client; report_hz: timing reports.
    signal_rates: sample rate (Hz) per tap, for the listing; otherwise inferred from the ticks
    of its last samples and `base_rate_hz`.
    apply_timeout_s: how long a write waits for its tick boundary before it is acked QUEUED.
    """

    def __init__(self, link_or_endpoints: Link | str | Sequence[str], params: ParamServer,
                 taps: TapSet, control: RunControl, token: str, *, stream_hz: float = 25.0,
                 report_hz: float = 5.0, base_rate_hz: float = BASE_RATE_HZ, rig: str = "default",
                 node_id: int = SERVER_NODE, signal_rates: Mapping[str, float] | None = None,
                 allow_remote: bool = False,
                 apply_timeout_s: float = 1.0, max_streams: int = 8, reserved_streams: int = 4,
                 budget: Budget | None = None,
                 on_reject: Callable[[RejectRecord], None] | None = None) -> None:
        if not isinstance(token, str) or not token:
            raise ConfigError("External Mode needs a non-empty token for writes and E-stop")
        for name, v in (("stream_hz", stream_hz), ("report_hz", report_hz),
                        ("base_rate_hz", base_rate_hz), ("apply_timeout_s", apply_timeout_s)):
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"{name} must be > 0, got {v}")
        if not 0 <= reserved_streams <= max_streams:
            raise ConfigError(f"reserved_streams must be 0..max_streams ({max_streams}), got "
                              f"{reserved_streams}")
        if isinstance(link_or_endpoints, Link):
            self._link, self._own_link = link_or_endpoints, False
            endpoints: Sequence[str] = link_or_endpoints.config.listen
        else:
            endpoints = ((link_or_endpoints,) if isinstance(link_or_endpoints, str)
                         else tuple(link_or_endpoints))
            if not endpoints:
                raise ConfigError("External Mode needs a listen endpoint, e.g. "
                                  f"tcp/127.0.0.1:{DEFAULT_PORT}")
            self._link, self._own_link = None, True
        if not allow_remote:
            check_loopback(endpoints, "listen")
        self._endpoints = tuple(endpoints)
        self._rig, self._node_id = rig, node_id
        self.params, self.taps, self.control = params, taps, control
        self._token = token.encode()
        try:
            self._token_field = token_field(token)  # as a request carries it
        except MessageError as e:
            raise ConfigError(f"External Mode token: {e}") from None
        self.stream_hz, self.report_hz = float(stream_hz), float(report_hz)
        self.base_rate_hz = float(base_rate_hz)
        self._rates = dict(signal_rates or {})
        self.apply_timeout_s = apply_timeout_s
        self.max_streams, self.reserved_streams = max_streams, reserved_streams
        self._on_reject = on_reject
        self.budget = budget or Budget()
        self._limiter = LogLimiter(log, LOG_LINES_PER_WINDOW)
        self._lanes = _Lanes(auth_size=256, open_size=64)
        self._streams: dict[int, _Stream] = {}
        self._lock = threading.Lock()
        self._counts = dict.fromkeys((
            "requests", "writes_applied", "writes_queued", "writes_rejected", "commands",
            "commands_refused", "auth_rejected", "malformed", "busy", "throttled",
            "stream_frames", "stream_lost", "errors"), 0)
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._inbox = None
        self._estop_inbox = None
        self._link_errors_logged = 0
        self.last_request_s = time.monotonic()

    # ---- lifecycle
    @property
    def link(self) -> Link:
        if self._link is None:
            raise BrahmaError("the External Mode server is not started")
        return self._link

    def start(self) -> ExternalModeServer:
        if self._threads:
            raise BrahmaError("the External Mode server is already started")
        if self._link is None:
            self._link = Link.open(self._node_id, rig=self._rig, listen=self._endpoints)
        # no dedupe: a request claiming another client's id with a higher seq must not make
        # that client's own requests look old (each request is checked on its own)
        self._inbox = self._link.subscribe(REQUEST_TOPIC, callback=self._on_message,
                                           queue_size=1, dedupe=False)
        # its own subscriber, so its own Zenoh callback thread: never behind a request flood
        self._estop_inbox = self._link.subscribe(ESTOP_TOPIC, callback=self._on_estop,
                                                 queue_size=1, dedupe=False)
        self._threads = [NamedThread(target=self._serve, name="ext:requests", daemon=True),
                         NamedThread(target=self._stream_loop, name="ext:stream",
                                          daemon=True)]
        for th in self._threads:
            th.start()
        log.info("External Mode server on %s (rig %r)", list(self._endpoints), self._rig)
        return self

    def close(self) -> None:
        """Stop the threads and (if it opened it) close the link; idempotent."""
        self._stop.set()
        for th in self._threads:
            th.join(2.0)
        if self._own_link and self._link is not None:
            self._link.close()

    def __enter__(self) -> ExternalModeServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def counters(self) -> dict[str, int]:
        """Requests, writes (applied/queued/rejected), commands, auth failures, malformed
        messages (including those the link could not decode), stream frames, ..."""
        with self._lock:
            out = dict(self._counts)
        for inbox in (self._inbox, self._estop_inbox):
            if inbox is not None:
                out["malformed"] += sum(inbox.errors.values())
        return out

    def _bump(self, name: str, n: int = 1) -> None:
        with self._lock:
            self._counts[name] += n

    # ---- receiving (Zenoh's threads: decode, check the token, E-stop at once, queue the rest)
    def _on_message(self, msg: Message) -> None:
        self.last_request_s = time.monotonic()
        self._bump("requests")
        topic = reply_topic(msg.node_id)
        # the token first, from its place in the payload: refused or budgeted before parsing
        ext = msg.body if isinstance(msg.body, External) else None
        authed = ext is not None and carries_token(ext, self._token_field)
        if not authed and ext is not None and ext.op in (ExtOp.COMMAND, ExtOp.SET_PARAMS):
            self._refuse(msg, ext, topic)
            return
        if not authed and not self._within_budget(msg, "request"):
            return
        body = self._decode(msg, topic, budgeted=not authed)
        if body is None:
            return
        if authed and not self._token_ok(getattr(body, "token", "")):
            # the token's bytes ended the payload but were a name: an open read after all
            authed = False
            if not self._within_budget(msg, "request"):
                return
        if isinstance(body, RunCommand) and body.command == CommandCode.ESTOP:
            self._handle(msg, body, authed)  # never behind a queue
            return
        if not self._lanes.put((msg, body, authed)):
            self._bump("busy")
            self._reply(msg, Ack(msg.seq, ReplyStatus.ERROR, text="server busy: request queue "
                                 "full, try again"))

    def _on_estop(self, msg: Message) -> None:
        """ext/estop: an E-stop with the token, answered on the sender's E-stop reply topic."""
        self._bump("requests")
        topic = estop_reply_topic(msg.node_id)
        ext = msg.body if isinstance(msg.body, External) else None
        only = f"{ESTOP_TOPIC} takes an ESTOP command with the token only"
        if ext is None or ext.op != ExtOp.COMMAND:  # not parsed: not what this topic is for
            if self._within_budget(msg, "request"):
                self._malformed(msg, only, topic=topic, charge=False)
            return
        if not carries_token(ext, self._token_field):
            self._refuse(msg, ext, topic)
            return
        body = self._decode(msg, topic, budgeted=False)
        if body is None:
            return
        if isinstance(body, RunCommand) and body.command == CommandCode.ESTOP:
            self._handle(msg, body, True, topic)
        else:
            self._malformed(msg, f"{only}, got {body.command.name}"
                            if isinstance(body, RunCommand) else only, topic=topic)

    def _decode(self, msg: Message, topic: str, budgeted: bool) -> ExtBody | None:
        """The request in `msg`, or None (counted and answered: `budgeted`, its sender's
        budget was charged already; else it is charged for the answer)."""
        why, status = "", ReplyStatus.BAD_REQUEST
        body = None
        if not isinstance(msg.body, External):
            why = f"expected an EXTERNAL message, got {msg.kind.name}"
        else:
            try:
                body = decode_body(msg.body)
            except MessageError as e:
                why = str(e)
                if e.reason in VALUE_REASONS:
                    status = ReplyStatus.BAD_VALUE
        if body is not None and not isinstance(body, ListParams | ListSignals | GetStatus
                                               | RunCommand | SetParams | StreamRequest):
            why = f"{type(body).__name__} is not a request"
        if why:
            self._malformed(msg, why, status, topic, charge=not budgeted)
            return None
        return body

    def _token_ok(self, token: str) -> bool:
        return bool(token) and hmac.compare_digest(token.encode(), self._token)

    def _within_budget(self, msg: Message, what: str) -> bool:
        """Whether an unauthenticated `what` from msg's sender is within its budget (else
        counted and dropped unanswered)."""
        if self.budget.take(msg.node_id):
            return True
        self._bump("throttled")
        self._limiter.warning("External Mode: %s from node %d over its budget: dropped", what,
                              msg.node_id)
        return False

    def _refuse(self, msg: Message, ext: External, topic: str) -> None:
        """A write or command without the valid token: refused unparsed (its payload is not
        read beyond the token's length byte and the command code)."""
        data = ext.data
        if ext.op == ExtOp.COMMAND:
            code = data[0] if data else -1
            known = code in CommandCode._value2member_map_
            what = "command " + (CommandCode(code).name if known else f"code {code}")
            empty = len(data) < 2 or data[1] == 0
        else:
            what, empty = "parameter write", not data or data[0] == 0
        self._reject(msg, what, "no token" if empty else "wrong token")
        if self._within_budget(msg, "refused " + what.split(" ", 1)[0]):
            self._reply(msg, self._unauthorized(msg), topic)

    def _malformed(self, msg: Message, why: str, status: ReplyStatus = ReplyStatus.BAD_REQUEST,
                   topic: str | None = None, charge: bool = True) -> None:
        self._bump("malformed")
        self._limiter.warning("malformed External Mode request from node %d: %s", msg.node_id,
                              why[:500])
        if not charge or self._within_budget(msg, "malformed request"):
            self._reply(msg, Ack(msg.seq, status, text=why[:2000]), topic)

    def _reply(self, msg: Message, body: ExtBody, topic: str | None = None) -> None:
        topic = topic or reply_topic(msg.node_id)
        try:
            self.link.publish(topic, encode_body(body), tick=getattr(body, "tick", -1))
        except MessageError as e:  # e.g. a listing larger than a message
            self._bump("errors")
            fallback = Ack(msg.seq, ReplyStatus.ERROR, text=f"reply not sent: {e}")
            self.link.publish(topic, encode_body(fallback), tick=-1)
        except Exception as e:
            self._bump("errors")
            log.error("cannot reply to node %d: %s", msg.node_id, e)

    def _tick(self) -> int:
        try:
            return self.control.status().tick
        except Exception:
            return -1

    # ---- serving (the request thread)
    def _serve(self) -> None:
        while not self._stop.is_set():
            item = self._lanes.get(0.1)
            if item is not None:
                self._handle(*item)

    def _handle(self, msg: Message, body: ExtBody, authed: bool,
                topic: str | None = None) -> None:
        try:
            reply = self._answer(msg, body, authed)
        except Exception as e:  # a server bug must not kill the server
            self._bump("errors")
            log.exception("External Mode request %s failed", type(body).__name__)
            reply = Ack(msg.seq, ReplyStatus.ERROR, text=f"{type(e).__name__}: {e}"[:2000])
        self._reply(msg, reply, topic)

    def _authorized(self, msg: Message, token: str, what: str) -> bool:
        if hmac.compare_digest(token.encode(), self._token):
            return True
        self._reject(msg, what, "no token" if not token else "wrong token")
        return False

    def _reject(self, msg: Message, what: str, reason: str) -> None:
        """Count, log (within the log's limit) and report one refused attempt."""
        rec = RejectRecord(msg.node_id, what, reason, time.monotonic())
        self._bump("auth_rejected")
        self._limiter.warning("External Mode: %s from node %d rejected (%s)", what[:200],
                              rec.node_id, rec.reason)
        if self._on_reject is not None:
            try:
                self._on_reject(rec)
            except Exception:
                log.exception("on_reject callback failed")

    def _unauthorized(self, msg: Message) -> Ack:
        return Ack(msg.seq, ReplyStatus.UNAUTHORIZED, text="a valid token is required for "
                   "this request (writes, commands and E-stop)")

    def _answer(self, msg: Message, body: ExtBody, authed: bool) -> ExtBody:
        if isinstance(body, SetParams):
            if not self._authorized(msg, body.token, "parameter write " +
                                    ", ".join(w.name for w in body.writes)):
                return self._unauthorized(msg)
            return self._set(msg, body)
        if isinstance(body, RunCommand):
            if not self._authorized(msg, body.token, f"command {body.command.name}"):
                return self._unauthorized(msg)
            return self._command(msg, body)
        if isinstance(body, ListParams):
            return self._list_params(msg, body)
        if isinstance(body, ListSignals):
            return self._list_signals(msg, body)
        if isinstance(body, StreamRequest):
            return self._subscribe(msg, body, authed)
        return replace(self.control.status(), acked_seq=msg.seq, counters=tuple(
            self.counters().items()))

    def _unknown(self, msg: Message, names: Sequence[str], known: Sequence[str],
                 what: str) -> Ack | None:
        missing = [n for n in names if n not in known]
        if not missing:
            return None
        return Ack(msg.seq, ReplyStatus.UNKNOWN_NAME,
                   text=f"no {what} named {missing}; known: {sorted(known)}"[:4000])

    def _set(self, msg: Message, body: SetParams) -> Ack:
        names = [w.name for w in body.writes]
        bad = self._unknown(msg, names, self.params.names(), "parameter")
        if bad is not None:
            self._bump("writes_rejected")
            return bad
        log_start = len(self.params.change_log)
        before = self.params.snapshot().versions
        try:
            self.params.request_all({w.name: w.value for w in body.writes})
        except ParameterError as e:
            self._bump("writes_rejected")
            return Ack(msg.seq, ReplyStatus.BAD_VALUE, text=str(e))
        applied = self._wait_applied(names, before, log_start)
        if applied is None:
            self._bump("writes_queued")
            return Ack(msg.seq, ReplyStatus.QUEUED, text="validated and queued; takes effect at "
                       "the next tick boundary (the run is not ticking, or its boundary did not "
                       "come within the server's apply timeout)")
        self._bump("writes_applied")
        tick, versions = applied
        return Ack(msg.seq, ReplyStatus.OK, tick=tick, text="applied",
                   versions=tuple(versions.items()))

    def _wait_applied(self, names: list[str], before: Mapping[str, int],
                      log_start: int) -> tuple[int, dict[str, int]] | None:
        """(tick, versions) of the apply that took these writes, or None if the run is not
        ticking or the boundary did not come within apply_timeout_s."""
        if not _ticking(self.control.status()):
            return None
        deadline = time.monotonic() + self.apply_timeout_s
        log_ = self.params.change_log
        found: dict[str, tuple[int, int]] = {}
        pos = log_start
        while True:
            end = len(log_)
            for rec in log_[pos:end]:
                if rec.name in names and rec.name not in found and rec.version > before[rec.name]:
                    found[rec.name] = (rec.tick, rec.version)
            pos = end
            if len(found) == len(names):
                return max(t for t, _ in found.values()), {n: v for n, (_, v) in found.items()}
            if time.monotonic() > deadline:
                return None
            time.sleep(0.0005)

    def _command(self, msg: Message, body: RunCommand) -> Ack:
        self._bump("commands")
        action = {CommandCode.START: self.control.start, CommandCode.STOP: self.control.stop,
                  CommandCode.RESET: self.control.reset,
                  CommandCode.ESTOP: self.control.estop}[body.command]
        try:
            tick = action()
        except RunControlError as e:
            self._bump("commands_refused")
            return Ack(msg.seq, ReplyStatus.REFUSED, tick=self._tick(), text=str(e))
        if body.command == CommandCode.ESTOP:
            log.warning("E-stop from node %d at tick %d", msg.node_id, tick)
        return Ack(msg.seq, ReplyStatus.OK, tick=tick)

    def _list_params(self, msg: Message, body: ListParams) -> ExtBody:
        names = body.names or tuple(self.params.names())
        bad = self._unknown(msg, names, self.params.names(), "parameter")
        if bad is not None:
            return bad
        snap = self.params.snapshot()
        infos = []
        for n in names:
            spec = self.params.spec(n)
            infos.append(ParamInfo(n, spec.kind, spec.shape, snap[n], snap.versions[n],
                                   spec.range, spec.unit, spec.doc, spec.choices))
        return ParamList(msg.seq, tuple(infos))

    def _list_signals(self, msg: Message, body: ListSignals) -> ExtBody:
        names = body.names or tuple(self.taps.names())
        bad = self._unknown(msg, names, self.taps.names(), "signal")
        if bad is not None:
            return bad
        return SignalList(msg.seq, tuple(
            SignalInfo(n, self.taps[n].shape, self._rate(n)) for n in names))

    def _rate(self, name: str) -> float:
        if name in self._rates:
            return float(self._rates[name])
        tap = self.taps[name]
        n = tap.count
        if n < 2:
            return 0.0
        r = tap.read_since(n - 2)
        if len(r) < 2 or r.ticks[1] <= r.ticks[0]:
            return 0.0
        return self.base_rate_hz / float(r.ticks[1] - r.ticks[0])

    def _subscribe(self, msg: Message, body: StreamRequest, authed: bool) -> Ack:
        with self._lock:
            mine = self._streams.get(msg.node_id)
        if mine is not None and mine.authed and not authed:
            return Ack(msg.seq, ReplyStatus.UNAUTHORIZED, text="this node's stream was asked "
                       "for with the token: change or stop it with the token")
        if not body.names:
            with self._lock:
                self._streams.pop(msg.node_id, None)
            return Ack(msg.seq, ReplyStatus.OK, tick=self._tick(), text="stream stopped")
        bad = self._unknown(msg, body.names, self.taps.names(), "signal")
        if bad is not None:
            return bad
        with self._lock:
            refused = self._slot_refusal(msg.node_id, authed)
            if refused:
                return Ack(msg.seq, ReplyStatus.REFUSED, text=refused)
            hz = body.sample_hz if authed else min(body.sample_hz, OPEN_STREAM_MAX_HZ)
            stride = max(1, round(self.base_rate_hz / hz))
            self._streams[msg.node_id] = _Stream(
                names=body.names, stride=stride,
                cursors={n: self.taps[n].count for n in body.names},
                last_bucket=dict.fromkeys(body.names, -(1 << 62)),
                lost=dict.fromkeys(body.names, 0), authed=authed)
        return Ack(msg.seq, ReplyStatus.OK, tick=self._tick(),
                   text=f"streaming {len(body.names)} signal(s), one sample per {stride} ticks")

    def _slot_refusal(self, node: int, authed: bool) -> str:
        """Why `node` gets no new stream slot ('' if it does; under the lock). A token holder
        takes an open stream's slot when every slot is taken."""
        others = [(n, st) for n, st in self._streams.items() if n != node]
        if len(others) < self.max_streams and (authed or sum(
                not st.authed for _, st in others) < self.max_streams - self.reserved_streams):
            return ""
        open_ = [(st.created_s, n) for n, st in others if not st.authed]
        if authed and open_:
            dropped = min(open_)[1]
            del self._streams[dropped]
            log.warning("stream to node %d dropped for a token holder's (node %d)", dropped,
                        node)
            return ""
        if authed:
            return f"at most {self.max_streams} streams at once"
        open_slots = self.max_streams - self.reserved_streams
        return (f"every stream slot open without the token is taken ({open_slots} of "
                f"{self.max_streams}; the others are for token holders)")

    # ---- streaming (the stream thread)
    def _stream_loop(self) -> None:
        period = 1.0 / self.stream_hz
        report_every = max(1, round(self.stream_hz / self.report_hz))
        n = 0
        next_t = time.monotonic()
        while not self._stop.is_set():
            next_t += period
            try:
                self._stream_once(report=(n % report_every == 0))
                self._log_link_errors()
                self._limiter.flush()
            except Exception:
                self._bump("errors")
                log.exception("External Mode stream failed")
            n += 1
            delay = next_t - time.monotonic()
            if delay < -period:  # far behind: do not try to catch up
                next_t = time.monotonic()
            self._stop.wait(max(0.0, delay))

    def _stream_once(self, report: bool) -> None:
        with self._lock:
            streams = dict(self._streams)
        if not streams:
            return
        status = None
        if report:
            status = replace(self.control.status(), counters=tuple(self.counters().items()))
        for node, st in streams.items():
            topic = stream_topic(node)
            if not self._still_wanted(node, st, topic):
                continue
            blocks = [b for b in (self._read_block(st, name) for name in st.names) if b]
            for frame_blocks in self._split(blocks):
                self.link.publish(topic, encode_body(SignalFrame(st.frame, frame_blocks)),
                                  tick=self._tick_of(frame_blocks))
                st.frame += 1
                self._bump("stream_frames")
            if status is not None:
                self.link.publish(topic, encode_body(status), tick=status.tick)

    def _still_wanted(self, node: int, st: _Stream, topic: str) -> bool:
        """Drop a stream whose subscriber has been gone for 3 s (a client that died)."""
        now = time.monotonic()
        if now - st.created_s < 3.0 or self.link.wait_for_subscribers(topic, timeout_s=0):
            st.unmatched_since = None
            return True
        st.unmatched_since = st.unmatched_since or now
        if now - st.unmatched_since > 3.0:
            with self._lock:
                if self._streams.get(node) is st:
                    del self._streams[node]
            log.info("stream to node %d dropped: no subscriber", node)
        return False

    def _read_block(self, st: _Stream, name: str) -> SignalBlock | None:
        """New samples of `name`, decimated to one per `stride` ticks (the first sample of each
        tick bucket k // stride), or None if there are none."""
        r = self.taps[name].read_since(st.cursors[name])
        st.cursors[name] = r.cursor
        if r.lost:
            st.lost[name] += r.lost
            self._bump("stream_lost", r.lost)
        if not len(r):
            return None
        bucket = r.ticks // st.stride
        keep = np.empty(len(bucket), dtype=bool)
        keep[0] = bucket[0] != st.last_bucket[name]
        np.not_equal(bucket[1:], bucket[:-1], out=keep[1:])  # a new run (ticks from 0) too
        if not keep.any():
            return None
        st.last_bucket[name] = int(bucket[keep][-1])
        lost, st.lost[name] = st.lost[name], 0
        return SignalBlock(name, r.ticks[keep], r.times[keep], r.values[keep], lost)

    def _split(self, blocks: list[SignalBlock]) -> list[tuple[SignalBlock, ...]]:
        """Group blocks into frames that fit one message; split blocks that alone do not."""
        room = self.link.config.max_message_bytes - HEADER_BYTES - 64
        frames: list[list[SignalBlock]] = []
        size = room + 1
        for b in blocks:
            for part in _chunks(b, room):
                s = part.packed_size()
                if size + s > room:
                    frames.append([])
                    size = 0
                frames[-1].append(part)
                size += s
        return [tuple(f) for f in frames]

    @staticmethod
    def _tick_of(blocks: tuple[SignalBlock, ...]) -> int:
        return max(int(b.ticks[-1]) for b in blocks)

    def _log_link_errors(self) -> None:
        if self._inbox is None:
            return
        n = sum(self._inbox.errors.values())
        if n > self._link_errors_logged:
            snap = self._inbox.snapshot()
            log.warning("External Mode: %d undecodable message(s) on %s (last: %s)",
                        n - self._link_errors_logged, REQUEST_TOPIC, snap["last_error"])
            self._link_errors_logged = n


def _chunks(block: SignalBlock, room: int) -> list[SignalBlock]:
    if block.packed_size() <= room:
        return [block]
    per = 16 + block.values[0].nbytes
    n = max(1, (room - 300) // per)
    return [SignalBlock(block.name, block.ticks[i:i + n], block.times[i:i + n],
                        block.values[i:i + n], block.lost if i == 0 else 0)
            for i in range(0, len(block), n)]
