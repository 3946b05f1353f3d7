"""The host side of External Mode: a Python client for a running target (spec §0, §6).

    with ExternalModeClient.connect("tcp/127.0.0.1:7450", token="s3cret") as c:
        c.params()                        # [ParamInfo]: name, kind, shape, range, unit, value...
        c.signals()                       # [SignalInfo]: name, shape, rate_hz
        c.get("kp")                       # 0.85
        ack = c.set("kp", 2.0)            # Ack: status OK, tick it took effect at, versions
        c.set_many({"kp": 1.0, "mode": "p"})   # atomic: same tick, or none
        c.start(); c.stop(); c.reset(); c.estop()
        with c.stream(["voltage", "error"], sample_hz=100) as s:
            for frame in s:               # SignalFrame: one SignalBlock per signal
                ...
        c.status()                        # RunReport: state, tick, task timing, counters
        c.upload_gains_for_eigs("motor.npz", "-8+8j,-20")   # K by eigenstructure assignment

A request that the target refuses raises `RejectedError` (its `ack` has the status and the reason);
no answer in `timeout_s` raises `TimeoutError`. With a token, every request carries it (so the
server serves even reads in its authenticated lane, ahead of unauthenticated traffic), and
E-stop goes on its own topic (the server's reserved path, docs/external_mode.md "Abuse").
"""

from __future__ import annotations

import os
import secrets
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from brahma.control.eigenstructure import EigenstructureDesign
from brahma.control.eigsets import parse_eigenvalues
from brahma.control.linear_model import LinearModel, load_linear_model
from brahma.control.servo_design import servo_gain
from brahma.errors import BrahmaError, ConfigError
from brahma.hil.external.protocol import (
    Ack,
    ExtBody,
    GetStatus,
    ListParams,
    ListSignals,
    ParamInfo,
    ParamList,
    RunCommand,
    RunReport,
    SetParams,
    SignalFrame,
    SignalInfo,
    SignalList,
    StreamRequest,
    decode_body,
    encode_body,
)
from brahma.hil.external.server import (
    ESTOP_TOPIC,
    REQUEST_TOPIC,
    SERVER_NODE,
    estop_reply_topic,
    reply_topic,
    stream_topic,
)
from brahma.host.client_defaults import TOKEN_ENV
from brahma.wire.link import Link
from brahma.wire.schema import BROADCAST, CommandCode, External, Message, MessageError


class ExternalModeError(BrahmaError):
    """The client cannot reach the target, or got an answer it cannot use."""


class RejectedError(ExternalModeError):
    """The target answered with an error status; `ack.status` and `ack.text` say why."""

    def __init__(self, what: str, ack: Ack) -> None:
        super().__init__(f"{what}: {ack.status.name.lower()}: {ack.text}")
        self.ack = ack


@dataclass(frozen=True)
class GainUpload:
    """What `upload_gains_for_eigs` designed and what the target answered."""

    ack: Ack
    design: EigenstructureDesign


class SignalStream:
    """Frames of one stream subscription: iterate (blocks until a frame, ends when closed),
    `get(timeout_s)`, or a callback. `latest_report` is the newest RunReport pushed with it."""

    def __init__(self, client: ExternalModeClient, names: tuple[str, ...], sample_hz: float,
                 callback: Callable[[SignalFrame], None] | None,
                 on_report: Callable[[RunReport], None] | None, maxlen: int) -> None:
        self.client, self.names, self.sample_hz = client, names, sample_hz
        self._callback, self._on_report = callback, on_report
        self._frames: deque[SignalFrame] = deque(maxlen=maxlen)
        self._cond = threading.Condition()
        self.dropped = 0  # frames pushed out of the queue unread
        self.received = 0
        self.latest_report: RunReport | None = None
        self.closed = False

    def _deliver(self, body: ExtBody) -> None:  # Zenoh's thread
        if isinstance(body, RunReport):
            self.latest_report = body
            if self._on_report is not None:
                self._on_report(body)
            return
        if not isinstance(body, SignalFrame):
            return
        self.received += 1
        if self._callback is not None:
            self._callback(body)
            return
        with self._cond:
            if len(self._frames) == self._frames.maxlen:
                self.dropped += 1
            self._frames.append(body)
            self._cond.notify_all()

    def get(self, timeout_s: float | None = None) -> SignalFrame | None:
        """The oldest unread frame, waiting up to `timeout_s` (None: until closed)."""
        with self._cond:
            self._cond.wait_for(lambda: self._frames or self.closed, timeout_s)
            return self._frames.popleft() if self._frames else None

    def __iter__(self) -> Iterator[SignalFrame]:
        while (f := self.get()) is not None:
            yield f

    def close(self) -> None:
        """Stop the stream at the target and end iteration; idempotent."""
        if self.closed:
            return
        with self._cond:
            self.closed = True
            self._cond.notify_all()
        self.client._end_stream(self)

    def __enter__(self) -> SignalStream:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class ExternalModeClient:
    """A connection to one target's External Mode server; see the module docstring."""

    def __init__(self, link: Link, token: str | None, timeout_s: float,
                 server_node: int = SERVER_NODE) -> None:
        self._link = link
        self.token = token or ""
        self.timeout_s = timeout_s
        self.server_node = server_node
        # replies by (request topic, seq): each topic counts its own sequence numbers
        self._replies: dict[tuple[str, int], ExtBody] = {}
        self._waiting: set[tuple[str, int]] = set()
        self._cond = threading.Condition()
        self._stream: SignalStream | None = None
        self.stream_errors = 0
        link.subscribe(reply_topic(link.node_id), External,
                       callback=lambda m: self._on_reply(REQUEST_TOPIC, m), queue_size=1)
        link.subscribe(estop_reply_topic(link.node_id), External,
                       callback=lambda m: self._on_reply(ESTOP_TOPIC, m), queue_size=1)
        link.subscribe(stream_topic(link.node_id), External, callback=self._on_stream,
                       queue_size=1)

    @classmethod
    def connect(cls, endpoint: str, token: str | None = None, *, rig: str = "default",
                timeout_s: float = 10.0, node_id: int | None = None) -> ExternalModeClient:
        """Connect to the server at `endpoint` ("tcp/127.0.0.1:7450"); token None takes env
        BRAHMA_TOKEN (none: read-only). Waits until the server answers (at most timeout_s)."""
        if token is None:
            token = os.environ.get(TOKEN_ENV)
        node = node_id if node_id is not None else 1 + secrets.randbelow(BROADCAST - 2)
        link = Link.open(node, rig=rig, connect=[endpoint])
        try:
            client = cls(link, token, timeout_s)
            client._handshake(endpoint, timeout_s)
        except BaseException:
            link.close()
            raise
        return client

    def _handshake(self, endpoint: str, timeout_s: float) -> None:
        """Ask for the status until the first answer: then both directions work."""
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            try:
                self._request(GetStatus(self.token), RunReport, timeout_s=min(0.25, left))
                return
            except TimeoutError:
                continue
        raise ExternalModeError(f"no External Mode server answered at {endpoint} within "
                                f"{timeout_s} s")

    # ---- plumbing
    def _on_reply(self, topic: str, msg: Message) -> None:  # Zenoh's thread
        try:
            body = decode_body(msg.body)
        except MessageError:
            return
        key = (topic, getattr(body, "acked_seq", -1))
        with self._cond:
            if key in self._waiting:
                self._replies[key] = body
                self._cond.notify_all()

    def _on_stream(self, msg: Message) -> None:  # Zenoh's thread
        try:
            body = decode_body(msg.body)
        except MessageError:
            self.stream_errors += 1
            return
        stream = self._stream
        if stream is not None and not stream.closed:
            stream._deliver(body)

    def _request(self, body: ExtBody, expect: type, timeout_s: float | None = None,
                 topic: str = REQUEST_TOPIC) -> Any:
        """Send `body` on `topic`, wait for its reply; an error Ack raises RejectedError."""
        timeout_s = self.timeout_s if timeout_s is None else timeout_s
        with self._cond:  # hold the lock so the reply cannot be dropped before we wait for it
            sent = self._link.publish(topic, encode_body(body), tick=-1)
            key = (topic, sent.seq)
            self._waiting.add(key)
            try:
                got = self._cond.wait_for(lambda: key in self._replies, timeout_s)
                reply = self._replies.pop(key, None)
            finally:
                self._waiting.discard(key)
        if not got or reply is None:
            raise TimeoutError(f"no answer to {type(body).__name__} within {timeout_s} s")
        if isinstance(reply, Ack) and (expect is not Ack or not reply.ok):
            raise RejectedError(type(body).__name__, reply)
        if not isinstance(reply, expect):
            raise ExternalModeError(f"{type(body).__name__} was answered by "
                                    f"{type(reply).__name__}")
        return reply

    # ---- reading
    def params(self, names: Sequence[str] = ()) -> list[ParamInfo]:
        """The parameters (all, or these), with spec, current value and version."""
        return list(self._request(ListParams(tuple(names), self.token), ParamList).params)

    def param(self, name: str) -> ParamInfo:
        return self.params([name])[0]

    def get(self, name: str) -> Any:
        """The current value: a Python scalar for shape (), else an array."""
        return self.param(name).python_value()

    def signals(self, names: Sequence[str] = ()) -> list[SignalInfo]:
        return list(self._request(ListSignals(tuple(names), self.token), SignalList).signals)

    def status(self) -> RunReport:
        return self._request(GetStatus(self.token), RunReport)

    # ---- writing
    def set(self, name: str, value: Any) -> Ack:
        """Change one parameter; the Ack has the tick it took effect at and its new version."""
        return self.set_many({name: value})

    def set_many(self, values: Mapping[str, Any]) -> Ack:
        """Change several parameters atomically: all at the same tick, or none (RejectedError)."""
        return self._request(SetParams.of(values, self.token), Ack)

    def _command(self, code: CommandCode) -> Ack:
        return self._request(RunCommand(code, self.token), Ack)

    def start(self) -> Ack:
        return self._command(CommandCode.START)

    def stop(self) -> Ack:
        return self._command(CommandCode.STOP)

    def reset(self) -> Ack:
        return self._command(CommandCode.RESET)

    def estop(self) -> Ack:
        """Latch the target's outputs at 0; Ack.tick: outputs are 0 after this tick. Sent on
        the server's E-stop topic (its own path, never behind other requests)."""
        return self._request(RunCommand(CommandCode.ESTOP, self.token), Ack, topic=ESTOP_TOPIC)

    # ---- streaming
    def stream(self, names: Sequence[str],
               callback: Callable[[SignalFrame], None] | None = None, *,
               sample_hz: float = 50.0, on_report: Callable[[RunReport], None] | None = None,
               maxlen: int = 10000) -> SignalStream:
        """Stream these signals, decimated to about `sample_hz`; one stream per client (a new
        call replaces the old). With `callback`, frames go to it (in the link's thread: it
        must not block) instead of the iterator."""
        old = self._stream
        stream = SignalStream(self, tuple(names), sample_hz, callback, on_report, maxlen)
        self._stream = stream
        try:
            self._request(StreamRequest(tuple(names), sample_hz, self.token), Ack)
        except BaseException:
            self._stream = old
            raise
        if old is not None:
            old.closed = True
        return stream

    def _end_stream(self, stream: SignalStream) -> None:
        if self._stream is stream:
            self._stream = None
            if not self._link.closed:
                self._request(StreamRequest((), 1.0, self.token), Ack,
                              timeout_s=min(1.0, self.timeout_s))

    # ---- design on the host, upload to the target
    def upload_gains_for_eigs(self, model: str | Path | LinearModel,
                              eigs: str | Sequence[complex], *, param: str = "K") -> GainUpload:
        """Design K for the servo on `model` (a linear model .npz or a LinearModel) by
        eigenstructure assignment (Eq. 4.5, 4.12-4.15) of `eigs` ("-8+8j,-20" syntax of
        `brahma.control.eigsets`, or values), and upload it to `param` atomically."""
        lm = model if isinstance(model, LinearModel) else load_linear_model(model)
        if isinstance(eigs, str):
            try:
                lam = parse_eigenvalues(eigs)
            except ValueError as e:
                raise ConfigError(f"eigenvalues: {e}") from None
        else:
            lam = np.asarray(eigs, dtype=complex)
        _, design = servo_gain(lm, lam)
        info = self.param(param)
        if tuple(design.K.shape) != info.shape:
            raise ConfigError(f"the model gives K of shape {design.K.shape}, the target's "
                              f"{param!r} has shape {info.shape}: wrong model file?")
        return GainUpload(self.set(param, np.array(design.K)), design)

    # ---- lifecycle
    def close(self) -> None:
        """Stop the stream (if any) and close the link; idempotent."""
        if self._link.closed:
            return
        stream = self._stream
        if stream is not None:
            try:
                stream.close()
            except (TimeoutError, ExternalModeError):
                pass
        self._link.close()

    def __enter__(self) -> ExternalModeClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
