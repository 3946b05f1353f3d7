"""The External Mode protocol between host and target (spec §0, §6; thesis §5: Simulink External
Mode, "update model parameters instantly, without stopping the simulation").

Every External Mode message is one link message of kind EXTERNAL (`brahma.wire.schema.External`):
the link header (sender, per-topic seq, tick, stamp, CRC) and then `op` (u8) and the op's payload,
little-endian, laid out below. A reply names the request it answers by the request's `seq`.

    host -> target                            target -> host
    LIST_PARAMS   names (none = all)[, token] PARAM_LIST   acked_seq, ParamInfo...
    LIST_SIGNALS  names (none = all)[, token] SIGNAL_LIST  acked_seq, SignalInfo...
    GET_STATUS    [token]                     RUN_REPORT   acked_seq, state, tick, timing...
    COMMAND       token, START/STOP/RESET/ESTOP   ACK      acked_seq, status, tick, text,
    SET_PARAMS    token, (name, value)...                  (name, version)...
    STREAM        sample_hz, names[, token]   ACK
                                              SIGNAL_FRAME frame number, SignalBlock... (pushed)
                                              RUN_REPORT   (pushed on the stream, acked_seq 0)

Field encodings: str8/str16 = u8/u16 byte length + UTF-8; a value = u32 length + the bytes of a
`schema.ParamWrite` (name, dtype, ndim, u32 dims, data), so values are checked by the link
schema's own rules (supported dtypes, finite floats, shape vs data length). `decode_body` raises
only `MessageError`; `reason` NON_FINITE/OUT_OF_RANGE mark a bad value, others a bad request.
A read's token is optional (a str8 after its fields): a valid one puts the read in the server's
authenticated lane. A token's text never appears in an error (replies and logs show errors).
"""

from __future__ import annotations

import enum
import hmac
import math
import struct
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, ClassVar, Self

import numpy as np

from brahma.wire.schema import (
    CommandCode,
    External,
    Kind,
    MessageError,
    NodeState,
    ParamWrite,
    Reason,
    _check_ndim,
    _enum,
    _name,
    _pack_string,
    _Reader,
    _text,
)

MAX_NAMES = 1024  # names in one request or list
MAX_TOKEN_BYTES = 255
PARAM_KINDS = ("float", "int", "bool", "enum")


class ExtOp(enum.IntEnum):
    LIST_PARAMS = 1
    LIST_SIGNALS = 2
    GET_STATUS = 3
    COMMAND = 4
    SET_PARAMS = 5
    STREAM = 6
    ACK = 16
    PARAM_LIST = 17
    SIGNAL_LIST = 18
    RUN_REPORT = 19
    SIGNAL_FRAME = 20


class ReplyStatus(enum.IntEnum):
    """How the target answered a request."""

    OK = 0  # done; a write took effect at `tick`
    QUEUED = 1  # a write was validated and queued; it takes effect at the next tick boundary
    UNKNOWN_NAME = 2
    BAD_VALUE = 3  # the parameter server rejected the value (shape, kind, range, finiteness)
    UNAUTHORIZED = 4  # no token or a wrong one
    BAD_REQUEST = 5  # malformed or not a request
    REFUSED = 6  # the run control refused the command (e.g. start while running)
    ERROR = 7  # the server failed; the text says why


# --------------------------------------------------------------------------- field helpers

def _pack_names(names: tuple[str, ...]) -> bytes:
    return struct.pack("<H", len(names)) + b"".join(_pack_string("B", n) for n in names)


def _read_names(r: _Reader) -> tuple[str, ...]:
    return tuple(r.string("B", "name") for _ in range(r.one("H", "name count")))


def _names(values: Iterable[str], what: str = "names") -> tuple[str, ...]:
    if isinstance(values, str):
        raise MessageError(Reason.BAD_PAYLOAD, f"{what} must be a sequence of str, not one str")
    out = tuple(_name(v) for v in values)
    if len(out) > MAX_NAMES:
        raise MessageError(Reason.BAD_PAYLOAD, f"{len(out)} {what}, at most {MAX_NAMES}")
    if len(set(out)) != len(out):
        raise MessageError(Reason.BAD_PAYLOAD, f"{what} repeat a name: {list(out)}")
    return out


def _pack_value(name: str, value: np.ndarray | str) -> bytes:
    raw = ParamWrite(name, value).pack()
    return struct.pack("<I", len(raw)) + raw


def _read_value(r: _Reader) -> ParamWrite:
    raw = r.take(r.one("I", "value length"), "value")
    inner = _Reader(raw, Kind.PARAM_WRITE)
    w = ParamWrite.unpack(inner)
    inner.end()
    return w


def _shape(shape: Iterable[int], what: str) -> tuple[int, ...]:
    out = tuple(int(n) for n in shape)
    _check_ndim(len(out))
    if any(not 0 <= n <= 0xFFFFFFFF for n in out):
        raise MessageError(Reason.BAD_PAYLOAD, f"{what} shape {out} has a bad dimension")
    return out


def _pack_shape(shape: tuple[int, ...]) -> bytes:
    return struct.pack(f"<B{len(shape)}I", len(shape), *shape)


def _read_shape(r: _Reader, what: str) -> tuple[int, ...]:
    ndim = r.one("B", f"{what} ndim")
    _check_ndim(ndim)
    return r.array("I", ndim, f"{what} dimension")


def _u64(v: Any, what: str) -> int:
    v = int(v)
    if not 0 <= v < 1 << 64:
        raise MessageError(Reason.OUT_OF_RANGE, f"{what} {v} is out of range 0..2^64-1")
    return v


def _i64(v: Any, what: str) -> int:
    v = int(v)
    if not -(1 << 63) <= v < 1 << 63:
        raise MessageError(Reason.OUT_OF_RANGE, f"{what} {v} is out of the int64 range")
    return v


def _token(token: Any) -> str:
    """A token as given (None: ""); a bad one is refused without its text in the error, which
    goes into replies and logs (issue 14: a malformed token is never echoed)."""
    token = "" if token is None else token
    if not isinstance(token, str):
        raise MessageError(Reason.BAD_PAYLOAD, f"token must be a str, got {type(token).__name__}")
    n = len(token.encode("utf-8", "surrogatepass"))
    if n > MAX_TOKEN_BYTES:
        raise MessageError(Reason.BAD_PAYLOAD, f"token is {n} bytes, at most {MAX_TOKEN_BYTES}")
    if any(c < " " or c == "\x7f" or 0xD800 <= ord(c) <= 0xDFFF for c in token):
        raise MessageError(Reason.BAD_PAYLOAD, "token has control characters (not shown)")
    return token


def _read_token(r: _Reader) -> str:
    """The token of a request: invalid UTF-8 is refused without showing the bytes."""
    raw = r.take(r.one("B", "token length"), "token")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        raise MessageError(Reason.BAD_PAYLOAD, "token is not UTF-8 (not shown)") from None


def _pack_optional_token(token: str) -> bytes:
    """A read's token field: none without a token (the request as older clients send it)."""
    return _pack_string("B", token) if token else b""


def _read_optional_token(r: _Reader) -> str:
    """A read's token, if it carries one (after its other fields; older clients send none).
    An empty one is never sent: its length byte is a byte after the last field."""
    if r.pos < len(r.buf) and r.buf[r.pos] == 0:
        r.end()
    return _read_token(r) if r.pos < len(r.buf) else ""


def _pack_items(head: int, items: tuple[Any, ...]) -> bytes:
    """u64 head (acked seq or frame number), u16 count, then each item's own packing."""
    return struct.pack("<QH", head, len(items)) + b"".join(i.pack() for i in items)


def _read_items(r: _Reader, item: type, what: str) -> tuple[int, tuple[Any, ...]]:
    head, n = r.fmt("QH", what)
    return head, tuple(item.unpack(r) for _ in range(n))


def _counts(pairs: Iterable[tuple[str, int]], what: str) -> tuple[tuple[str, int], ...]:
    return tuple((_name(n), _u64(v, what)) for n, v in pairs)


def _pack_counts(pairs: tuple[tuple[str, int], ...]) -> bytes:
    """u16 count, then (str8 name, u64 value) pairs."""
    return struct.pack("<H", len(pairs)) + b"".join(
        _pack_string("B", n) + struct.pack("<Q", v) for n, v in pairs)


def _read_counts(r: _Reader, what: str) -> tuple[tuple[str, int], ...]:
    return tuple((r.string("B", f"{what} name"), r.one("Q", what))
                 for _ in range(r.one("H", f"{what} count")))


# --------------------------------------------------------------------------- requests

@dataclass(frozen=True, slots=True)
class _NamedQuery:
    """A request whose payload is a list of names; `names` () = all."""

    names: tuple[str, ...] = ()
    token: str = ""  # optional: a valid one puts the read in the authenticated lane

    def __post_init__(self) -> None:
        object.__setattr__(self, "names", _names(self.names))
        object.__setattr__(self, "token", _token(self.token))

    def pack(self) -> bytes:
        return _pack_names(self.names) + _pack_optional_token(self.token)

    @classmethod
    def unpack(cls, r: _Reader) -> Self:
        names = _read_names(r)
        return cls(names, _read_optional_token(r))


@dataclass(frozen=True, slots=True)
class ListParams(_NamedQuery):
    """List parameters with their specs, values and versions; `names` () = all (also GET)."""

    OP: ClassVar[ExtOp] = ExtOp.LIST_PARAMS


@dataclass(frozen=True, slots=True)
class ListSignals(_NamedQuery):
    """List signals (taps): name, shape, rate; `names` () = all."""

    OP: ClassVar[ExtOp] = ExtOp.LIST_SIGNALS


@dataclass(frozen=True, slots=True)
class GetStatus:
    """Ask for a RUN_REPORT: run state, tick, task timing, server counters."""

    OP: ClassVar[ExtOp] = ExtOp.GET_STATUS
    token: str = ""  # optional, as for the listings

    def __post_init__(self) -> None:
        object.__setattr__(self, "token", _token(self.token))

    def pack(self) -> bytes:
        return _pack_optional_token(self.token)

    @classmethod
    def unpack(cls, r: _Reader) -> GetStatus:
        return cls(_read_optional_token(r))


@dataclass(frozen=True, slots=True)
class RunCommand:
    """START / STOP / RESET / ESTOP the run; every command needs the token."""

    OP: ClassVar[ExtOp] = ExtOp.COMMAND
    command: CommandCode
    token: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "command", _enum(CommandCode, self.command, "command"))
        object.__setattr__(self, "token", _token(self.token))

    def pack(self) -> bytes:
        return struct.pack("<B", self.command) + _pack_string("B", self.token)

    @classmethod
    def unpack(cls, r: _Reader) -> RunCommand:
        return cls(r.one("B", "command"), _read_token(r))


@dataclass(frozen=True, slots=True, eq=False)
class SetParams:
    """Change one or more parameters atomically (all in the same tick, or none); needs the token."""

    OP: ClassVar[ExtOp] = ExtOp.SET_PARAMS
    writes: tuple[ParamWrite, ...]
    token: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "token", _token(self.token))  # first: never echoed
        writes = tuple(self.writes)
        if not writes or not all(isinstance(w, ParamWrite) for w in writes):
            raise MessageError(Reason.BAD_PAYLOAD, "SET_PARAMS needs at least one ParamWrite")
        _names([w.name for w in writes], "parameter names")
        object.__setattr__(self, "writes", writes)

    @classmethod
    def of(cls, values: Mapping[str, Any], token: str | None = None) -> SetParams:
        return cls(tuple(ParamWrite(n, v) for n, v in values.items()), token or "")

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, SetParams):
            return NotImplemented
        return self.token == other.token and self.writes == other.writes

    __hash__ = None  # type: ignore[assignment]

    def pack(self) -> bytes:
        parts = [_pack_string("B", self.token), struct.pack("<H", len(self.writes))]
        parts += [_pack_value(w.name, w.value) for w in self.writes]
        return b"".join(parts)

    @classmethod
    def unpack(cls, r: _Reader) -> SetParams:
        token = _read_token(r)
        return cls(tuple(_read_value(r) for _ in range(r.one("H", "write count"))), token)


@dataclass(frozen=True, slots=True)
class StreamRequest:
    """Stream these signals to the sender, each decimated to about `sample_hz` (samples at ticks
    that are multiples of round(base rate / sample_hz)); `names` () stops the stream."""

    OP: ClassVar[ExtOp] = ExtOp.STREAM
    names: tuple[str, ...]
    sample_hz: float = 50.0
    token: str = ""  # optional: a valid one may take a slot reserved for token holders

    def __post_init__(self) -> None:
        object.__setattr__(self, "names", _names(self.names, "signal names"))
        hz = float(self.sample_hz)
        if not (math.isfinite(hz) and hz > 0):
            raise MessageError(Reason.OUT_OF_RANGE, f"sample_hz must be > 0, got {hz}")
        object.__setattr__(self, "sample_hz", hz)
        object.__setattr__(self, "token", _token(self.token))

    def pack(self) -> bytes:
        return (struct.pack("<d", self.sample_hz) + _pack_names(self.names)
                + _pack_optional_token(self.token))

    @classmethod
    def unpack(cls, r: _Reader) -> StreamRequest:
        hz = r.one("d", "sample_hz")
        names = _read_names(r)
        return cls(names, hz, _read_optional_token(r))


# --------------------------------------------------------------------------- replies

@dataclass(frozen=True, slots=True)
class Ack:
    """The answer to a command, a write or a stream request.

    tick: the base tick the change took effect at (a write: the tick boundary it was applied at;
    ESTOP: outputs are 0 from every controller step after it); -1 if none. versions: each written
    parameter's new version (a write with status OK).
    """

    OP: ClassVar[ExtOp] = ExtOp.ACK
    acked_seq: int
    status: ReplyStatus
    tick: int = -1
    text: str = ""
    versions: tuple[tuple[str, int], ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "acked_seq", _u64(self.acked_seq, "acked seq"))
        object.__setattr__(self, "status", _enum(ReplyStatus, self.status, "reply status"))
        object.__setattr__(self, "tick", _i64(self.tick, "tick"))
        object.__setattr__(self, "text", _text(self.text, 0xFFFF, "ack text"))
        object.__setattr__(self, "versions", _counts(self.versions, "version"))

    @property
    def ok(self) -> bool:
        return self.status in (ReplyStatus.OK, ReplyStatus.QUEUED)

    def pack(self) -> bytes:
        return (struct.pack("<QBq", self.acked_seq, self.status, self.tick)
                + _pack_string("H", self.text) + _pack_counts(self.versions))

    @classmethod
    def unpack(cls, r: _Reader) -> Ack:
        seq, status, tick = r.fmt("QBq", "acked seq, status, tick")
        text = r.string("H", "ack text")
        return cls(seq, status, tick, text, _read_counts(r, "version"))


@dataclass(frozen=True, slots=True, eq=False)
class ParamInfo:
    """One parameter as the target declares it (`brahma.rt.ParamSpec`), with its current value
    and version. `range` None = unbounded; `choices` for an enum."""

    name: str
    kind: str
    shape: tuple[int, ...]
    value: np.ndarray | str
    version: int
    range: tuple[float, float] | None = None
    unit: str = ""
    doc: str = ""
    choices: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "name", _name(self.name))
        if self.kind not in PARAM_KINDS:
            raise MessageError(Reason.BAD_PAYLOAD,
                               f"parameter kind {self.kind!r} is not one of {PARAM_KINDS}")
        object.__setattr__(self, "shape", _shape(self.shape, f"parameter {self.name!r}"))
        object.__setattr__(self, "value", ParamWrite(self.name, self.value).value)
        object.__setattr__(self, "version", _u64(self.version, "version"))
        if self.range is not None:
            lo, hi = (float(v) for v in self.range)
            if not lo <= hi:
                raise MessageError(Reason.BAD_PAYLOAD, f"range {self.range} needs min <= max")
            object.__setattr__(self, "range", (lo, hi))
        object.__setattr__(self, "unit", _text(self.unit, 0xFF, "unit"))
        object.__setattr__(self, "doc", _text(self.doc, 0xFFFF, "doc"))
        object.__setattr__(self, "choices", _names(self.choices, "choices"))

    def python_value(self) -> Any:
        """The value as the parameter server holds it: a Python scalar for shape (), else an
        array."""
        v = self.value
        return v if isinstance(v, str) or v.shape else v.item()

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, ParamInfo):
            return NotImplemented
        same_value = ParamWrite(self.name, self.value) == ParamWrite(other.name, other.value)
        return same_value and all(getattr(self, f) == getattr(other, f) for f in (
            "name", "kind", "shape", "version", "range", "unit", "doc", "choices"))

    __hash__ = None  # type: ignore[assignment]

    def pack(self) -> bytes:
        lo, hi = self.range if self.range is not None else (0.0, 0.0)
        return b"".join((
            _pack_value(self.name, self.value),
            struct.pack("<BB", PARAM_KINDS.index(self.kind), self.range is not None),
            _pack_shape(self.shape), struct.pack("<ddQ", lo, hi, self.version),
            _pack_string("B", self.unit), _pack_string("H", self.doc), _pack_names(self.choices)))

    @classmethod
    def unpack(cls, r: _Reader) -> ParamInfo:
        w = _read_value(r)
        kind, has_range = r.fmt("BB", "kind, range flag")
        if kind >= len(PARAM_KINDS) or has_range > 1:
            raise MessageError(Reason.BAD_PAYLOAD, f"parameter {w.name!r}: kind {kind} or range "
                               f"flag {has_range} is not valid")
        shape = _read_shape(r, "parameter")
        lo, hi, version = r.fmt("ddQ", "range, version")
        unit, doc = r.string("B", "unit"), r.string("H", "doc")
        return cls(w.name, PARAM_KINDS[kind], shape, w.value, version,
                   (lo, hi) if has_range else None, unit, doc, _read_names(r))


@dataclass(frozen=True, slots=True)
class ParamList:
    OP: ClassVar[ExtOp] = ExtOp.PARAM_LIST
    acked_seq: int
    params: tuple[ParamInfo, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "acked_seq", _u64(self.acked_seq, "acked seq"))
        object.__setattr__(self, "params", tuple(self.params))

    def pack(self) -> bytes:
        return _pack_items(self.acked_seq, self.params)

    @classmethod
    def unpack(cls, r: _Reader) -> ParamList:
        return cls(*_read_items(r, ParamInfo, "acked seq, count"))


@dataclass(frozen=True, slots=True)
class SignalInfo:
    """One tap: name, sample shape (() or (n,)), sample rate in Hz (0 if not yet known)."""

    name: str
    shape: tuple[int, ...]
    rate_hz: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "name", _name(self.name))
        object.__setattr__(self, "shape", _shape(self.shape, f"signal {self.name!r}"))
        object.__setattr__(self, "rate_hz", float(self.rate_hz))

    def pack(self) -> bytes:
        return _pack_string("B", self.name) + _pack_shape(self.shape) + struct.pack(
            "<d", self.rate_hz)

    @classmethod
    def unpack(cls, r: _Reader) -> SignalInfo:
        name = r.string("B", "signal name")
        return cls(name, _read_shape(r, "signal"), r.one("d", "rate"))


@dataclass(frozen=True, slots=True)
class SignalList:
    OP: ClassVar[ExtOp] = ExtOp.SIGNAL_LIST
    acked_seq: int
    signals: tuple[SignalInfo, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "acked_seq", _u64(self.acked_seq, "acked seq"))
        object.__setattr__(self, "signals", tuple(self.signals))

    def pack(self) -> bytes:
        return _pack_items(self.acked_seq, self.signals)

    @classmethod
    def unpack(cls, r: _Reader) -> SignalList:
        return cls(*_read_items(r, SignalInfo, "acked seq, count"))


@dataclass(frozen=True, slots=True)
class TaskTiming:
    """Live execution-time and overrun figures of one task (see `external_timing`)."""

    name: str
    rate_hz: float
    runs: int = 0
    overruns: int = 0
    skipped: int = 0
    exec_mean_s: float = 0.0
    exec_p99_s: float = 0.0
    exec_max_s: float = 0.0
    latency_p99_s: float = 0.0

    _FMT: ClassVar[struct.Struct] = struct.Struct("<dQQQdddd")

    def __post_init__(self) -> None:
        object.__setattr__(self, "name", _name(self.name))
        for f in ("runs", "overruns", "skipped"):
            object.__setattr__(self, f, _u64(getattr(self, f), f))

    def pack(self) -> bytes:
        return _pack_string("B", self.name) + self._FMT.pack(
            self.rate_hz, self.runs, self.overruns, self.skipped, self.exec_mean_s,
            self.exec_p99_s, self.exec_max_s, self.latency_p99_s)

    @classmethod
    def unpack(cls, r: _Reader) -> TaskTiming:
        name = r.string("B", "task name")
        return cls(name, *cls._FMT.unpack(r.take(cls._FMT.size, "task timing")))


@dataclass(frozen=True, slots=True)
class RunReport:
    """The target's run state, its current tick, a text, per-task timing, and counters (the
    server's: requests, rejected writes, auth failures, malformed messages, ...)."""

    OP: ClassVar[ExtOp] = ExtOp.RUN_REPORT
    state: NodeState
    tick: int
    text: str = ""
    tasks: tuple[TaskTiming, ...] = ()
    counters: tuple[tuple[str, int], ...] = ()
    acked_seq: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "state", _enum(NodeState, self.state, "node state"))
        object.__setattr__(self, "tick", _i64(self.tick, "tick"))
        object.__setattr__(self, "text", _text(self.text, 0xFFFF, "report text"))
        object.__setattr__(self, "tasks", tuple(self.tasks))
        object.__setattr__(self, "counters", _counts(self.counters, "counter"))
        object.__setattr__(self, "acked_seq", _u64(self.acked_seq, "acked seq"))

    def counter(self, name: str) -> int:
        return dict(self.counters).get(name, 0)

    def pack(self) -> bytes:
        return b"".join((
            struct.pack("<QBq", self.acked_seq, self.state, self.tick),
            _pack_string("H", self.text), struct.pack("<H", len(self.tasks)),
            *(t.pack() for t in self.tasks), _pack_counts(self.counters)))

    @classmethod
    def unpack(cls, r: _Reader) -> RunReport:
        seq, state, tick = r.fmt("QBq", "acked seq, state, tick")
        text = r.string("H", "report text")
        tasks = tuple(TaskTiming.unpack(r) for _ in range(r.one("H", "task count")))
        return cls(state, tick, text, tasks, _read_counts(r, "counter"), seq)


@dataclass(frozen=True, slots=True, eq=False)
class SignalBlock:
    """Samples of one signal: ticks (int64, n), times (s, float64, n), values (float64,
    (n, *shape)); `lost`: samples of this signal the server could not read since the last block
    (overwritten in the tap before it read them)."""

    name: str
    ticks: np.ndarray
    times: np.ndarray
    values: np.ndarray
    lost: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "name", _name(self.name))
        ticks = np.ascontiguousarray(self.ticks, dtype="<i8")
        times = np.ascontiguousarray(self.times, dtype="<f8")
        values = np.ascontiguousarray(self.values, dtype="<f8")
        n = len(ticks)
        if ticks.ndim != 1 or times.shape != (n,) or values.ndim < 1 or len(values) != n:
            raise MessageError(Reason.BAD_PAYLOAD, f"signal {self.name!r}: ticks {ticks.shape}, "
                               f"times {times.shape} and values {values.shape} must have the "
                               "same length n")
        _shape(values.shape[1:], f"signal {self.name!r}")
        object.__setattr__(self, "ticks", ticks)
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "values", values)
        object.__setattr__(self, "lost", _u64(self.lost, "lost"))

    def __len__(self) -> int:
        return len(self.ticks)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, SignalBlock):
            return NotImplemented
        return (self.name == other.name and self.lost == other.lost
                and self.values.shape == other.values.shape
                and np.array_equal(self.ticks, other.ticks)
                and self.times.tobytes() == other.times.tobytes()
                and self.values.tobytes() == other.values.tobytes())

    __hash__ = None  # type: ignore[assignment]

    def pack(self) -> bytes:
        return b"".join((_pack_string("B", self.name), _pack_shape(self.values.shape[1:]),
                         struct.pack("<IQ", len(self.ticks), self.lost), self.ticks.tobytes(),
                         self.times.tobytes(), self.values.tobytes()))

    @classmethod
    def unpack(cls, r: _Reader) -> SignalBlock:
        name = r.string("B", "signal name")
        shape = _read_shape(r, "signal")
        n, lost = r.fmt("IQ", "sample count, lost")
        width = math.prod(shape)
        ticks = np.frombuffer(r.take(8 * n, "ticks"), "<i8")
        times = np.frombuffer(r.take(8 * n, "times"), "<f8")
        values = np.frombuffer(r.take(8 * n * width, "values"), "<f8").reshape((n, *shape))
        return cls(name, ticks, times, values, lost)

    def packed_size(self) -> int:
        return 1 + len(self.name.encode()) + 1 + 4 * (self.values.ndim - 1) + 12 + \
            16 * len(self.ticks) + self.values.nbytes


@dataclass(frozen=True, slots=True)
class SignalFrame:
    """Streamed samples: frame number (per stream, from 0) and one block per signal."""

    OP: ClassVar[ExtOp] = ExtOp.SIGNAL_FRAME
    frame: int
    blocks: tuple[SignalBlock, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "frame", _u64(self.frame, "frame"))
        object.__setattr__(self, "blocks", tuple(self.blocks))

    def block(self, name: str) -> SignalBlock | None:
        return next((b for b in self.blocks if b.name == name), None)

    def pack(self) -> bytes:
        return _pack_items(self.frame, self.blocks)

    @classmethod
    def unpack(cls, r: _Reader) -> SignalFrame:
        return cls(*_read_items(r, SignalBlock, "frame, block count"))


ExtBody = (ListParams | ListSignals | GetStatus | RunCommand | SetParams | StreamRequest | Ack
           | ParamList | SignalList | RunReport | SignalFrame)
EXT_BODIES: Mapping[ExtOp, type[ExtBody]] = MappingProxyType({
    b.OP: b for b in (ListParams, ListSignals, GetStatus, RunCommand, SetParams, StreamRequest,
                      Ack, ParamList, SignalList, RunReport, SignalFrame)})
REQUESTS = (ListParams, ListSignals, GetStatus, RunCommand, SetParams, StreamRequest)
VALUE_REASONS = (Reason.NON_FINITE, Reason.OUT_OF_RANGE)


def carries_token(ext: External, field: bytes) -> bool:
    """Whether the request in `ext` carries the token whose packed field (str8: length byte,
    then the bytes) is `field`, where its op puts it, compared in constant time without
    decoding the rest: so an unauthenticated request can be refused or budgeted before any
    parsing of its payload."""
    data, n = ext.data, len(field)
    if ext.op == ExtOp.COMMAND:
        part = data[1:1 + n]
    elif ext.op == ExtOp.SET_PARAMS:
        part = data[:n]
    elif ext.op in (ExtOp.LIST_PARAMS, ExtOp.LIST_SIGNALS, ExtOp.GET_STATUS, ExtOp.STREAM):
        part = data[-n:] if len(data) >= n else b""
    else:
        return False
    return hmac.compare_digest(part, field)


def token_field(token: str) -> bytes:
    """The packed token field (str8) that `carries_token` looks for."""
    return _pack_string("B", _token(token))


def encode_body(body: ExtBody) -> External:
    """The link body (`schema.External`) that carries `body`."""
    return External(body.OP, body.pack())


def decode_body(ext: External) -> ExtBody:
    """The External Mode body in `ext`, fully validated; raises only MessageError."""
    cls = EXT_BODIES.get(ext.op)
    if cls is None:
        known = ", ".join(f"{o.name}={o.value}" for o in ExtOp)
        raise MessageError(Reason.UNKNOWN_KIND, f"external op {ext.op} is unknown (known: "
                           f"{known})")
    r = _Reader(ext.data, Kind.EXTERNAL)
    try:
        body = cls.unpack(r)
    except (struct.error, ValueError, OverflowError) as e:
        if isinstance(e, MessageError):
            raise
        raise MessageError(Reason.BAD_PAYLOAD, f"{cls.__name__}: {e}") from None
    r.end()
    return body
