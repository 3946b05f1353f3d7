"""The versioned, compact binary schema of the messages between HIL nodes (spec §0, §6).

What crosses the link is what the Industry Pack boards carry (§5.3.5), so a node on the other
side cannot be told from dedicated control hardware: DAC codes out (IP220, 12 bit), quadrature
counter readings (IP-Quadrature, signed 24 bit, any number of channels) and ADC codes (IP320,
12 bit) in. Besides those: heartbeat, command, parameter write and acknowledgement (External
Mode: name, dtype, shape, data), status/fault report, and ping/pong for round trips. EXTERNAL
carries the External Mode protocol between host and target (`brahma.hil.external.protocol`
defines and validates its operations; here it is an operation code and opaque bytes).

Every message is one fixed little-endian header followed by the kind's payload:

    offset size  field        type    meaning
       0    4    magic        4s      b"BRHM"
       4    1    version      u8      SCHEMA_VERSION
       5    1    kind         u8      Kind
       6    2    flags        u16     FLAG_* bits; unknown bits are rejected
       8    2    node_id      u16     sender, 0 .. 65534 (65535 = BROADCAST, never a sender)
      10    2    reserved     u16     0
      12    4    payload_len  u32     bytes after the header
      16    8    seq          u64     per sender and topic, from 0, +1 per message
      24    8    tick         i64     base tick of the sender's loop the data belongs to
      32    8    stamp_ns     i64     send time, CLOCK_MONOTONIC ns of the sender's host
      40    4    crc32        u32     zlib.crc32 of bytes 0..39 then the payload

`decode` validates all of it and raises only `MessageError`, whose `reason` says what was wrong.
"""

from __future__ import annotations

import enum
import math
import operator
import struct
import zlib
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, ClassVar, Protocol

import numpy as np

from brahma.errors import BrahmaError
from brahma.io.codes import IP_BIPOLAR_10V_12BIT
from brahma.io.counter import COUNTER_BITS

MAGIC = b"BRHM"
SCHEMA_VERSION = 1
HEADER = struct.Struct("<4sBBHHHIQqqI")
HEADER_BYTES = HEADER.size  # 44
_CRC_AT = HEADER_BYTES - 4
DEFAULT_MAX_BYTES = 65536
BROADCAST = 0xFFFF
FLAG_SIMULATED = 0x0001  # the sender's data comes from a simulation, not from a physical part
KNOWN_FLAGS = FLAG_SIMULATED

DAC_MAX_CODE = IP_BIPOLAR_10V_12BIT.max_code  # IP220: 12 bit, 4095
ADC_MAX_CODE = IP_BIPOLAR_10V_12BIT.max_code  # IP320: 12 bit, 4095
COUNT_MIN = -(1 << (COUNTER_BITS - 1))  # IP-Quadrature: signed 24-bit counter reading
COUNT_MAX = (1 << (COUNTER_BITS - 1)) - 1
MAX_NDIM = 8
MAX_NAME_BYTES = 255

_I64 = (-(1 << 63), (1 << 63) - 1)
_U64 = (0, (1 << 64) - 1)


class Reason(enum.StrEnum):
    """What was wrong with a message; the key its decoding errors are counted under."""

    OVERSIZED = "oversized"
    TRUNCATED = "truncated"
    BAD_MAGIC = "bad_magic"
    BAD_VERSION = "bad_version"
    LENGTH_MISMATCH = "length_mismatch"
    CRC_MISMATCH = "crc_mismatch"
    UNKNOWN_KIND = "unknown_kind"
    BAD_HEADER = "bad_header"
    BAD_PAYLOAD = "bad_payload"
    NON_FINITE = "non_finite"
    OUT_OF_RANGE = "out_of_range"


class MessageError(BrahmaError, ValueError):
    """A message that cannot be encoded or decoded; `reason` is a `Reason`."""

    def __init__(self, reason: Reason, detail: str) -> None:
        super().__init__(f"{reason.value}: {detail}")
        self.reason = reason


class Kind(enum.IntEnum):
    DAC_OUT = 1
    SENSORS_IN = 2
    HEARTBEAT = 3
    COMMAND = 4
    PARAM_WRITE = 5
    PARAM_ACK = 6
    STATUS = 7
    PING = 8
    PONG = 9
    EXTERNAL = 10
    SIGNAL = 11


class NodeState(enum.IntEnum):
    """Lifecycle state a node reports (ros2_control-like, plus the run states)."""

    INIT = 0
    READY = 1
    RUNNING = 2
    STOPPED = 3
    FAULT = 4
    ESTOP = 5


class CommandCode(enum.IntEnum):
    START = 1
    STOP = 2
    RESET = 3
    ESTOP = 4


class Severity(enum.IntEnum):
    INFO = 0
    WARNING = 1
    FAULT = 2


class AckStatus(enum.IntEnum):
    OK = 0
    UNKNOWN_NAME = 1
    BAD_VALUE = 2
    REJECTED = 3


class DType(enum.IntEnum):
    """Element types of a parameter value; STR is a UTF-8 string of shape ()."""

    F64 = 1
    F32 = 2
    I64 = 3
    I32 = 4
    U8 = 5
    BOOL = 6
    STR = 7


_NP_DTYPES: Mapping[DType, np.dtype] = MappingProxyType({
    DType.F64: np.dtype("<f8"), DType.F32: np.dtype("<f4"), DType.I64: np.dtype("<i8"),
    DType.I32: np.dtype("<i4"), DType.U8: np.dtype("u1"), DType.BOOL: np.dtype("?"),
})
_FROM_NP: Mapping[np.dtype, DType] = MappingProxyType(
    {dt.newbyteorder("="): k for k, dt in _NP_DTYPES.items()})


# --------------------------------------------------------------------------- value checks

def _enum(cls: type[enum.IntEnum], value: Any, what: str) -> Any:
    try:
        return cls(value)
    except (ValueError, TypeError):
        names = ", ".join(f"{m.name}={m.value}" for m in cls)
        raise MessageError(Reason.BAD_PAYLOAD, f"{what} {value!r} is not one of {names}") from None


def _int(value: Any, lo: int, hi: int, what: str, reason: Reason = Reason.OUT_OF_RANGE) -> int:
    try:
        v = operator.index(value)
    except TypeError:
        raise MessageError(Reason.BAD_PAYLOAD,
                           f"{what} must be an integer, got {type(value).__name__}") from None
    if not lo <= v <= hi:
        raise MessageError(reason, f"{what} {v} is out of range {lo}..{hi}")
    return v


IntField = tuple[str, int, int, str, Reason]


def _check_ints(obj: Any, fields: tuple[IntField, ...]) -> None:
    """Check the integer fields of a frozen dataclass; one is rewritten only if it was not a
    plain int (e.g. a numpy integer), so the common case costs no attribute writes."""
    for name, lo, hi, what, reason in fields:
        v = getattr(obj, name)
        if type(v) is not int or not lo <= v <= hi:
            object.__setattr__(obj, name, _int(v, lo, hi, what, reason))


def _ints(values: Iterable[Any], lo: int, hi: int, what: str) -> tuple[int, ...]:
    """A tuple of ints, each in lo..hi; the error names the channel."""
    try:
        out = tuple(map(operator.index, values))
    except TypeError:
        raise MessageError(Reason.BAD_PAYLOAD, f"{what}s must be a sequence of integers") from None
    if len(out) > 0xFFFF:
        raise MessageError(Reason.BAD_PAYLOAD, f"{len(out)} {what}s, at most 65535")
    if out and not (lo <= min(out) and max(out) <= hi):
        ch = next(i for i, v in enumerate(out) if not lo <= v <= hi)
        raise MessageError(Reason.OUT_OF_RANGE,
                           f"{what} {out[ch]} on channel {ch} is out of range {lo}..{hi}")
    return out


def _text(value: Any, max_bytes: int, what: str) -> str:
    if not isinstance(value, str):
        raise MessageError(Reason.BAD_PAYLOAD, f"{what} must be a str, got {type(value).__name__}")
    n = len(value.encode("utf-8", "surrogatepass"))
    if n > max_bytes:
        raise MessageError(Reason.BAD_PAYLOAD, f"{what} is {n} bytes in UTF-8, at most {max_bytes}")
    if any((c < " " and c not in "\t\n") or 0xD800 <= ord(c) <= 0xDFFF for c in value):
        raise MessageError(Reason.BAD_PAYLOAD, f"{what} {value[:40]!r} has control characters")
    return value


def _name(value: Any) -> str:
    name = _text(value, MAX_NAME_BYTES, "parameter name")
    if not name.strip() or "\n" in name or "\t" in name:
        raise MessageError(Reason.BAD_PAYLOAD,
                           f"parameter name {name!r} must be one non-blank line")
    return name


# --------------------------------------------------------------------------- payload I/O

class _Reader:
    """Reads a payload front to back; every shortfall is a MessageError naming the field."""

    def __init__(self, buf: bytes, kind: Kind) -> None:
        self.buf, self.pos, self.kind = buf, 0, kind

    def _advance(self, n: int, what: str) -> int:
        """Move past the next `n` bytes; their start."""
        at, end = self.pos, self.pos + n
        if end > len(self.buf):
            raise MessageError(Reason.BAD_PAYLOAD,
                               f"{self.kind.name} payload of {len(self.buf)} bytes is too "
                               f"short for {what} ({n} bytes at byte {at})")
        self.pos = end
        return at

    def take(self, n: int, what: str) -> bytes:
        at = self._advance(n, what)
        return self.buf[at:self.pos]

    def fmt(self, fmt: str, what: str) -> tuple[Any, ...]:
        fmt = "<" + fmt
        return struct.unpack_from(fmt, self.buf, self._advance(struct.calcsize(fmt), what))

    def one(self, fmt: str, what: str) -> Any:
        return self.fmt(fmt, what)[0]

    def array(self, code: str, n: int, what: str) -> tuple[int, ...]:
        return self.fmt(f"{n}{code}", f"{n} {what}s")

    def string(self, len_fmt: str, what: str) -> str:
        return _utf8(self.take(self.one(len_fmt, f"{what} length"), what), what)

    def end(self) -> None:
        if self.pos != len(self.buf):
            raise MessageError(Reason.BAD_PAYLOAD,
                               f"{self.kind.name} payload has {len(self.buf) - self.pos} bytes "
                               f"after its last field")


def _utf8(raw: bytes, what: str) -> str:
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise MessageError(Reason.BAD_PAYLOAD, f"{what} is not UTF-8 ({e.reason})") from None


def _check_ndim(ndim: int) -> None:
    if ndim > MAX_NDIM:
        raise MessageError(Reason.BAD_PAYLOAD,
                           f"parameter has {ndim} dimensions, at most {MAX_NDIM}")


def _pack_string(len_fmt: str, s: str) -> bytes:
    raw = s.encode("utf-8")
    return struct.pack("<" + len_fmt, len(raw)) + raw


# --------------------------------------------------------------------------- bodies

@dataclass(frozen=True, slots=True)
class DacOut:
    """IP220 DAC codes, one per channel (12-bit offset binary; `brahma.io.codes`)."""

    KIND: ClassVar[Kind] = Kind.DAC_OUT
    codes: tuple[int, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "codes", _ints(self.codes, 0, DAC_MAX_CODE, "DAC code"))

    def pack(self) -> bytes:
        n = len(self.codes)
        return struct.pack(f"<H{n}H", n, *self.codes)

    @classmethod
    def unpack(cls, r: _Reader) -> DacOut:
        return cls(r.array("H", r.one("H", "channel count"), "DAC code"))


@dataclass(frozen=True, slots=True)
class SensorsIn:
    """Quadrature counter readings (signed 24 bit, any number of channels) and IP320 ADC codes."""

    KIND: ClassVar[Kind] = Kind.SENSORS_IN
    counts: tuple[int, ...]
    adc_codes: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        counts = _ints(self.counts, COUNT_MIN, COUNT_MAX, "counter value")
        object.__setattr__(self, "counts", counts)
        object.__setattr__(self, "adc_codes", _ints(self.adc_codes, 0, ADC_MAX_CODE, "ADC code"))

    def pack(self) -> bytes:
        nc, na = len(self.counts), len(self.adc_codes)
        return struct.pack(f"<HH{nc}i{na}H", nc, na, *self.counts, *self.adc_codes)

    @classmethod
    def unpack(cls, r: _Reader) -> SensorsIn:
        nc, na = r.fmt("HH", "channel counts")
        return cls(r.array("i", nc, "counter value"), r.array("H", na, "ADC code"))


@dataclass(frozen=True, slots=True)
class Heartbeat:
    KIND: ClassVar[Kind] = Kind.HEARTBEAT
    state: NodeState

    def __post_init__(self) -> None:
        object.__setattr__(self, "state", _enum(NodeState, self.state, "node state"))

    def pack(self) -> bytes:
        return struct.pack("<B", self.state)

    @classmethod
    def unpack(cls, r: _Reader) -> Heartbeat:
        return cls(r.one("B", "state"))


@dataclass(frozen=True, slots=True)
class Command:
    """START / STOP / RESET / ESTOP for `target_node` (BROADCAST: every node)."""

    KIND: ClassVar[Kind] = Kind.COMMAND
    command: CommandCode
    target_node: int = BROADCAST

    def __post_init__(self) -> None:
        object.__setattr__(self, "command", _enum(CommandCode, self.command, "command"))
        _check_ints(self, (("target_node", 0, BROADCAST, "target node", Reason.OUT_OF_RANGE),))

    def pack(self) -> bytes:
        return struct.pack("<BH", self.command, self.target_node)

    @classmethod
    def unpack(cls, r: _Reader) -> Command:
        return cls(*r.fmt("BH", "command, target node"))


class _Polled(Protocol):
    def poll(self) -> Any: ...


def commands_for(inbox: _Polled, node_id: int, sender: int | None = None,
                 counts: dict[str, int] | None = None,
                 foreign: str = "foreign_commands") -> Iterator[CommandCode]:
    """The commands waiting in `inbox` (an Inbox of Command) that address `node_id` or every
    node, oldest first; the others are consumed and skipped. With `sender`, only its commands
    count (the others are skipped and counted in `counts[foreign]`)."""
    while (m := inbox.poll()) is not None:
        if sender is not None and m.node_id != sender:
            if counts is not None:
                counts[foreign] = counts.get(foreign, 0) + 1
            continue
        if m.body.target_node in (node_id, BROADCAST):
            yield m.body.command


def _param_value(value: Any, what: str = "parameter") -> np.ndarray | str:
    """A read-only little-endian-typed array of a supported dtype, or a str."""
    if isinstance(value, str):
        return _text(value, DEFAULT_MAX_BYTES, f"{what} string value")
    try:
        a = np.array(value, copy=True)
    except (ValueError, TypeError) as e:
        raise MessageError(Reason.BAD_PAYLOAD, f"{what} value is not an array ({e})") from None
    dt = _FROM_NP.get(a.dtype.newbyteorder("="))
    if dt is None:
        ok = ", ".join(str(d) for d in _NP_DTYPES.values())
        raise MessageError(Reason.BAD_PAYLOAD, f"{what} dtype {a.dtype} is not one of {ok}")
    _check_ndim(a.ndim)
    if a.dtype.kind == "f" and not np.isfinite(a).all():
        raise MessageError(Reason.NON_FINITE, f"{what} value has NaN or Inf elements")
    a = a.astype(_NP_DTYPES[dt].newbyteorder("="), copy=False)
    a.flags.writeable = False
    return a


@dataclass(frozen=True, slots=True, eq=False)
class ParamWrite:
    """External Mode parameter write: name, dtype, shape and data (`brahma.rt.params`)."""

    KIND: ClassVar[Kind] = Kind.PARAM_WRITE
    name: str
    value: np.ndarray | str

    def __post_init__(self) -> None:
        object.__setattr__(self, "name", _name(self.name))
        object.__setattr__(self, "value", _param_value(self.value))

    @property
    def dtype(self) -> DType:
        return DType.STR if isinstance(self.value, str) else _FROM_NP[self.value.dtype]

    @property
    def shape(self) -> tuple[int, ...]:
        return () if isinstance(self.value, str) else self.value.shape

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, ParamWrite):
            return NotImplemented
        return (self.name == other.name and self.dtype == other.dtype
                and self.shape == other.shape and self._data() == other._data())

    __hash__ = None  # type: ignore[assignment]

    def _data(self) -> bytes:
        if isinstance(self.value, str):
            return self.value.encode("utf-8")
        return np.ascontiguousarray(self.value, dtype=_NP_DTYPES[self.dtype]).tobytes()

    def pack(self) -> bytes:
        shape = self.shape
        return b"".join((_pack_string("B", self.name),
                         struct.pack(f"<BB{len(shape)}I", self.dtype, len(shape), *shape),
                         self._data()))

    @classmethod
    def unpack(cls, r: _Reader) -> ParamWrite:
        name = r.string("B", "parameter name")
        dt = _enum(DType, r.one("B", "dtype"), "parameter dtype")
        ndim = r.one("B", "ndim")
        _check_ndim(ndim)
        shape = r.array("I", ndim, "dimension")
        rest = len(r.buf) - r.pos
        if dt == DType.STR:
            if shape:
                raise MessageError(Reason.BAD_PAYLOAD,
                                   f"a string parameter has shape (), got {shape}")
            return cls(name, _utf8(r.take(rest, "string value"), "string value"))
        npdt = _NP_DTYPES[dt]
        n = math.prod(shape)
        if n * npdt.itemsize != rest:
            raise MessageError(Reason.BAD_PAYLOAD,
                               f"parameter {name!r}: shape {shape} of {npdt} needs "
                               f"{n * npdt.itemsize} data bytes, the payload has {rest}")
        raw = r.take(rest, "data")
        if dt == DType.BOOL and raw.translate(None, b"\x00\x01"):
            raise MessageError(Reason.OUT_OF_RANGE,
                               f"parameter {name!r}: bool bytes must be 0 or 1")
        try:
            value = np.frombuffer(raw, dtype=npdt).reshape(shape)
        except ValueError as e:  # a shape numpy cannot represent, e.g. sizes beyond intp
            raise MessageError(Reason.BAD_PAYLOAD,
                               f"parameter {name!r}: shape {shape} ({e})") from None
        return cls(name, value)


@dataclass(frozen=True, slots=True)
class ParamAck:
    """Answer to the ParamWrite with sequence number `acked_seq` from this node's peer."""

    KIND: ClassVar[Kind] = Kind.PARAM_ACK
    acked_seq: int
    status: AckStatus
    name: str
    text: str = ""

    def __post_init__(self) -> None:
        _check_ints(self, (("acked_seq", *_U64, "acked seq", Reason.OUT_OF_RANGE),))
        object.__setattr__(self, "status", _enum(AckStatus, self.status, "ack status"))
        object.__setattr__(self, "name", _name(self.name))
        object.__setattr__(self, "text", _text(self.text, 0xFFFF, "ack text"))

    def pack(self) -> bytes:
        return b"".join((struct.pack("<QB", self.acked_seq, self.status),
                         _pack_string("B", self.name), _pack_string("H", self.text)))

    @classmethod
    def unpack(cls, r: _Reader) -> ParamAck:
        seq, status = r.fmt("QB", "acked seq, status")
        return cls(seq, status, r.string("B", "parameter name"), r.string("H", "ack text"))


@dataclass(frozen=True, slots=True)
class Status:
    """Status or fault report: severity, the node's state, a numeric code and a text."""

    KIND: ClassVar[Kind] = Kind.STATUS
    severity: Severity
    state: NodeState
    code: int = 0
    text: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "severity", _enum(Severity, self.severity, "severity"))
        object.__setattr__(self, "state", _enum(NodeState, self.state, "node state"))
        _check_ints(self, (("code", 0, 0xFFFF, "status code", Reason.OUT_OF_RANGE),))
        object.__setattr__(self, "text", _text(self.text, 0xFFFF, "status text"))

    def pack(self) -> bytes:
        head = struct.pack("<BBH", self.severity, self.state, self.code)
        return head + _pack_string("H", self.text)

    @classmethod
    def unpack(cls, r: _Reader) -> Status:
        return cls(*r.fmt("BBH", "severity, state, code"), r.string("H", "status text"))


@dataclass(frozen=True, slots=True)
class Ping:
    KIND: ClassVar[Kind] = Kind.PING
    target_node: int

    def __post_init__(self) -> None:
        _check_ints(self, (("target_node", 0, BROADCAST, "target node", Reason.OUT_OF_RANGE),))

    def pack(self) -> bytes:
        return struct.pack("<H", self.target_node)

    @classmethod
    def unpack(cls, r: _Reader) -> Ping:
        return cls(r.one("H", "target node"))


_PONG_FIELDS: tuple[IntField, ...] = (
    ("ping_node", 0, BROADCAST - 1, "ping node", Reason.OUT_OF_RANGE),
    ("ping_seq", *_U64, "ping seq", Reason.OUT_OF_RANGE),
    ("ping_stamp_ns", *_I64, "ping stamp", Reason.OUT_OF_RANGE))


@dataclass(frozen=True, slots=True)
class Pong:
    """Echo of a Ping's sender, seq and stamp: round trip = arrival time - ping_stamp_ns."""

    KIND: ClassVar[Kind] = Kind.PONG
    ping_node: int
    ping_seq: int
    ping_stamp_ns: int

    def __post_init__(self) -> None:
        _check_ints(self, _PONG_FIELDS)

    def pack(self) -> bytes:
        return struct.pack("<HQq", self.ping_node, self.ping_seq, self.ping_stamp_ns)

    @classmethod
    def unpack(cls, r: _Reader) -> Pong:
        return cls(*r.fmt("HQq", "ping node, seq, stamp"))


@dataclass(frozen=True, slots=True)
class External:
    """An External Mode message: operation code `op` (u8) and its payload `data`, whose layout
    and checks belong to `brahma.hil.external.protocol`."""

    KIND: ClassVar[Kind] = Kind.EXTERNAL
    op: int
    data: bytes = b""

    def __post_init__(self) -> None:
        _check_ints(self, (("op", 0, 0xFF, "external op", Reason.BAD_PAYLOAD),))
        if not isinstance(self.data, bytes):
            raise MessageError(Reason.BAD_PAYLOAD,
                               f"external data must be bytes, got {type(self.data).__name__}")

    def pack(self) -> bytes:
        return struct.pack("<B", self.op) + self.data

    @classmethod
    def unpack(cls, r: _Reader) -> External:
        op = r.one("B", "external op")
        return cls(op, r.take(len(r.buf) - r.pos, "external data"))


@dataclass(frozen=True, slots=True, eq=False)
class Signal:
    """The value of a diagram edge between two nodes (`brahma.blocks.remote`): a vector of
    one port's dtype (float64 or int64 on the wire, finite); the header's tick is the tick
    the diagram stamped it with."""

    KIND: ClassVar[Kind] = Kind.SIGNAL
    values: np.ndarray

    def __post_init__(self) -> None:
        a = _param_value(self.values, "signal")
        if (isinstance(a, str) or a.ndim != 1 or a.dtype.kind not in "fi" or a.itemsize != 8
                or a.size > 0xFFFF):
            raise MessageError(Reason.BAD_PAYLOAD, "signal values: expected a vector of "
                               f"at most 65535 float64 or int64, got {getattr(a, 'dtype', 'str')} "
                               f"of shape {getattr(a, 'shape', ())}")
        object.__setattr__(self, "values", a)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Signal):
            return NotImplemented
        return (self.values.dtype == other.values.dtype
                and self.values.tobytes() == other.values.tobytes())

    __hash__ = None  # type: ignore[assignment]

    def pack(self) -> bytes:
        dt = _FROM_NP[self.values.dtype.newbyteorder("=")]
        return struct.pack("<BH", dt, self.values.size) + self.values.astype(
            _NP_DTYPES[dt], copy=False).tobytes()

    @classmethod
    def unpack(cls, r: _Reader) -> Signal:
        dt = _enum(DType, r.one("B", "dtype"), "signal dtype")
        if dt not in (DType.F64, DType.I64):
            raise MessageError(Reason.BAD_PAYLOAD, f"signal dtype {dt.name}: expected F64 or I64")
        n = r.one("H", "signal size")
        raw = r.take(8 * n, f"{n} signal values")
        r.end()
        return cls(np.frombuffer(raw, dtype=_NP_DTYPES[dt]))


Body = (DacOut | SensorsIn | Heartbeat | Command | ParamWrite | ParamAck | Status | Ping | Pong
        | External | Signal)
BODIES: Mapping[Kind, type[Body]] = MappingProxyType({
    b.KIND: b for b in (DacOut, SensorsIn, Heartbeat, Command, ParamWrite, ParamAck, Status,
                        Ping, Pong, External, Signal)})


# --------------------------------------------------------------------------- envelope

_HEADER_FIELDS: tuple[IntField, ...] = (
    ("node_id", 0, BROADCAST - 1, "node id", Reason.BAD_HEADER),
    ("seq", *_U64, "seq", Reason.BAD_HEADER),
    ("tick", *_I64, "tick", Reason.BAD_HEADER),
    ("stamp_ns", *_I64, "stamp", Reason.BAD_HEADER),
    ("flags", 0, 0xFFFF, "flags", Reason.BAD_HEADER))


@dataclass(frozen=True, slots=True)
class Message:
    """One message: a body and the header fields of its sender."""

    body: Body
    node_id: int
    seq: int
    tick: int
    stamp_ns: int
    flags: int = 0

    def __post_init__(self) -> None:
        if BODIES.get(getattr(self.body, "KIND", None)) is not type(self.body):
            known = ", ".join(b.__name__ for b in BODIES.values())
            raise MessageError(Reason.BAD_PAYLOAD,
                               f"body must be one of {known}, got {type(self.body).__name__}")
        _check_ints(self, _HEADER_FIELDS)
        if self.flags & ~KNOWN_FLAGS:
            raise MessageError(Reason.BAD_HEADER, f"flags 0x{self.flags:04x} has bits unknown to "
                               f"schema v{SCHEMA_VERSION} (known: 0x{KNOWN_FLAGS:04x})")

    @property
    def kind(self) -> Kind:
        return self.body.KIND


def encode(msg: Message, max_bytes: int = DEFAULT_MAX_BYTES) -> bytes:
    """The wire bytes of `msg`; MessageError if they would exceed `max_bytes`."""
    payload = msg.body.pack()
    if HEADER_BYTES + len(payload) > max_bytes:
        raise MessageError(Reason.OVERSIZED, f"{msg.kind.name} message of "
                           f"{HEADER_BYTES + len(payload)} bytes exceeds the maximum {max_bytes}")
    return frame(msg.kind, payload, node_id=msg.node_id, seq=msg.seq, tick=msg.tick,
                 stamp_ns=msg.stamp_ns, flags=msg.flags)


def frame(kind: int, payload: bytes, *, node_id: int = 0, seq: int = 0, tick: int = 0,
          stamp_ns: int = 0, flags: int = 0, version: int = SCHEMA_VERSION, magic: bytes = MAGIC,
          reserved: int = 0) -> bytes:
    """Header + `payload` with a correct CRC and no other checks. `encode` uses it; tests and
    tools use it directly to make well-framed messages with bad contents."""
    head = HEADER.pack(magic, version, kind, flags, node_id, reserved, len(payload), seq, tick,
                       stamp_ns, 0)[:_CRC_AT]
    crc = zlib.crc32(payload, zlib.crc32(head))
    return b"".join((head, struct.pack("<I", crc), payload))


def decode(data: bytes | bytearray | memoryview, max_bytes: int = DEFAULT_MAX_BYTES) -> Message:
    """The message in `data`, fully validated; raises MessageError (and nothing else)."""
    if type(data) is not bytes:
        if not isinstance(data, bytearray | memoryview):
            raise MessageError(Reason.TRUNCATED, f"expected bytes, got {type(data).__name__}")
        data = bytes(data)
    n = len(data)
    if n > max_bytes:
        raise MessageError(Reason.OVERSIZED, f"{n} bytes exceeds the maximum {max_bytes}")
    # magic and version first, so that foreign or newer messages are named as such even short
    if not (data.startswith(MAGIC) or MAGIC.startswith(data)):
        raise MessageError(Reason.BAD_MAGIC, f"magic {data[:4]!r}, expected {MAGIC!r}")
    if n > len(MAGIC) and data[len(MAGIC)] != SCHEMA_VERSION:
        raise MessageError(Reason.BAD_VERSION,
                           f"schema version {data[len(MAGIC)]}, expected {SCHEMA_VERSION}")
    if n < HEADER_BYTES:
        raise MessageError(Reason.TRUNCATED,
                           f"{n} bytes, shorter than the {HEADER_BYTES}-byte header")
    (_, _, kind, flags, node_id, reserved, payload_len, seq, tick, stamp_ns,
     crc) = HEADER.unpack_from(data)
    if HEADER_BYTES + payload_len > max_bytes:
        raise MessageError(Reason.OVERSIZED, f"header declares {payload_len} payload bytes, "
                           f"more than the maximum message of {max_bytes} bytes allows")
    if n < HEADER_BYTES + payload_len:
        raise MessageError(Reason.TRUNCATED,
                           f"header declares {payload_len} payload bytes, got {n - HEADER_BYTES}")
    if n > HEADER_BYTES + payload_len:
        raise MessageError(Reason.LENGTH_MISMATCH, f"header declares {payload_len} payload bytes, "
                           f"got {n - HEADER_BYTES} ({n - HEADER_BYTES - payload_len} extra)")
    payload = data[HEADER_BYTES:]
    got = zlib.crc32(payload, zlib.crc32(data[:_CRC_AT]))
    if got != crc:
        raise MessageError(Reason.CRC_MISMATCH, f"CRC32 0x{got:08x} of the message, header says "
                           f"0x{crc:08x}")
    body_cls = BODIES.get(kind)
    if body_cls is None:
        known = ", ".join(f"{k.name}={k.value}" for k in Kind)
        raise MessageError(Reason.UNKNOWN_KIND,
                           f"kind {kind} is not in schema v{SCHEMA_VERSION} (known: {known})")
    if reserved:
        raise MessageError(Reason.BAD_HEADER, f"reserved header field is {reserved}, expected 0")
    r = _Reader(payload, body_cls.KIND)
    body = body_cls.unpack(r)
    r.end()
    return Message(body, node_id, seq, tick, stamp_ns, flags)
