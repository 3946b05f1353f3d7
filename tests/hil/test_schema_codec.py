"""The message schema: layout, round trips of every kind, and each rejection with its reason."""

import struct
import zlib

import numpy as np
import pytest
from helpers.link_peer import DAMAGE, damaged

from brahma.errors import BrahmaError
from brahma.wire import schema as sch
from brahma.wire.schema import (
    AckStatus,
    Command,
    CommandCode,
    DacOut,
    Heartbeat,
    Kind,
    Message,
    MessageError,
    NodeState,
    ParamAck,
    ParamWrite,
    Ping,
    Pong,
    Reason,
    SensorsIn,
    Severity,
    Status,
    decode,
    encode,
    frame,
)

BODIES = [
    DacOut(tuple(range(0, 4096, 273))),
    DacOut(()),
    SensorsIn((0, -1, sch.COUNT_MIN, sch.COUNT_MAX, 12345), (0, 2048, 4095)),
    SensorsIn(tuple(range(-8, 8)), ()),
    Heartbeat(NodeState.RUNNING),
    Command(CommandCode.ESTOP, 3),
    Command(CommandCode.START),
    ParamWrite("servo/K", np.arange(12.0).reshape(3, 4) - 5.5),
    ParamWrite("gain", 2.5),
    ParamWrite("mode", "half-wave sine"),
    ParamWrite("enable", np.array([True, False, True])),
    ParamWrite("n", np.int32(-7)),
    ParamWrite("raw", np.arange(5, dtype=np.uint8)),
    ParamWrite("big", np.arange(6, dtype=np.int64).reshape(1, 2, 3)),
    ParamWrite("f32", np.array([1.5, -2.25], dtype=np.float32)),
    ParamWrite("empty", np.zeros((0, 3))),
    ParamAck(17, AckStatus.BAD_VALUE, "gain", "expected 0..10, got 12"),
    Status(Severity.FAULT, NodeState.FAULT, 42, "overrun of the 4 ms task\nsecond line"),
    Ping(2),
    Pong(1, 2**64 - 1, -(2**63)),
    sch.Signal(np.array([0.25, -1e300, 3.0])),
    sch.Signal(np.array([-(2**63), 7], dtype=np.int64)),
]


def msg(body, **kw):
    fields = {"node_id": 7, "seq": 2**40 + 3, "tick": -5, "stamp_ns": 123456789} | kw
    return Message(body, **fields)


@pytest.mark.parametrize("body", BODIES, ids=lambda b: type(b).__name__)
def test_every_kind_round_trips(body):
    m = msg(body, flags=sch.FLAG_SIMULATED)
    data = encode(m)
    back = decode(data)
    assert back == m
    assert back.kind == body.KIND
    assert len(data) == sch.HEADER_BYTES + len(body.pack())
    if isinstance(body, ParamWrite) and not isinstance(body.value, str):
        assert back.body.value.dtype == body.value.dtype
        assert not back.body.value.flags.writeable


def test_header_layout_is_the_documented_little_endian_one():
    m = Message(DacOut((1, 4095)), node_id=0x0102, seq=0x0A0B0C0D0E0F1011, tick=-2,
                stamp_ns=0x7000000000000001)
    data = encode(m)
    assert data[0:4] == b"BRHM" and data[4] == sch.SCHEMA_VERSION and data[5] == Kind.DAC_OUT
    assert struct.unpack_from("<HHHI", data, 6) == (0, 0x0102, 0, 6)
    assert struct.unpack_from("<Qqq", data, 16) == (0x0A0B0C0D0E0F1011, -2, 0x7000000000000001)
    (crc,) = struct.unpack_from("<I", data, 40)
    assert crc == zlib.crc32(data[:40] + data[44:])
    assert data[44:] == struct.pack("<HHH", 2, 1, 4095)


def test_message_error_is_a_brahma_error():
    with pytest.raises(BrahmaError):
        decode(b"")


@pytest.mark.parametrize("how", DAMAGE)
def test_each_damage_is_reported_by_its_reason(how):
    expected = {"crc": Reason.CRC_MISMATCH, "extended": Reason.LENGTH_MISMATCH}.get(how, how)
    with pytest.raises(MessageError) as e:
        decode(damaged(how))
    assert e.value.reason == expected


def test_wrong_version_names_the_expected_one():
    with pytest.raises(MessageError, match=f"schema version {sch.SCHEMA_VERSION + 1}, expected "
                                           f"{sch.SCHEMA_VERSION}"):
        decode(damaged("bad_version"))


def test_oversized_by_length_and_by_declared_length():
    data = encode(msg(DacOut(range(100))))
    with pytest.raises(MessageError) as e:
        decode(data, max_bytes=len(data) - 1)
    assert e.value.reason == Reason.OVERSIZED
    decode(data, max_bytes=len(data))
    # a short message whose header claims a huge payload
    head = bytearray(data[:sch.HEADER_BYTES])
    struct.pack_into("<I", head, 12, 2**32 - 1)
    with pytest.raises(MessageError) as e:
        decode(bytes(head))
    assert e.value.reason == Reason.OVERSIZED
    with pytest.raises(MessageError) as e:
        encode(msg(DacOut(range(100))), max_bytes=100)
    assert e.value.reason == Reason.OVERSIZED


def test_foreign_or_newer_messages_are_named_so_even_when_short():
    for data, reason in ((b"hello", Reason.BAD_MAGIC), (b"BRHX", Reason.BAD_MAGIC),
                         (b"BRHM\x02", Reason.BAD_VERSION), (b"BRH", Reason.TRUNCATED),
                         (b"BRHM\x01", Reason.TRUNCATED)):
        with pytest.raises(MessageError) as e:
            decode(data)
        assert e.value.reason == reason, data


def test_truncated_header_and_payload():
    data = encode(msg(SensorsIn((1, 2), (3,))))
    for n in (0, 10, sch.HEADER_BYTES - 1, sch.HEADER_BYTES, len(data) - 1):
        with pytest.raises(MessageError) as e:
            decode(data[:n])
        assert e.value.reason == Reason.TRUNCATED, n


def test_every_single_bit_flip_is_caught():
    data = encode(msg(SensorsIn((1, -2, 3), (4, 5))))
    for i in range(len(data) * 8):
        bad = bytearray(data)
        bad[i // 8] ^= 1 << (i % 8)
        with pytest.raises(MessageError):
            decode(bytes(bad))


@pytest.mark.parametrize("kind, payload, reason, words", [
    (Kind.DAC_OUT, struct.pack("<HHH", 2, 5, 4096), Reason.OUT_OF_RANGE,
     "DAC code 4096 on channel 1"),
    (Kind.SENSORS_IN, struct.pack("<HHiH", 1, 1, 0, 5000), Reason.OUT_OF_RANGE, "ADC code 5000"),
    (Kind.SENSORS_IN, struct.pack("<HHi", 1, 0, 1 << 23), Reason.OUT_OF_RANGE, "counter value"),
    (Kind.DAC_OUT, struct.pack("<HH", 2, 5), Reason.BAD_PAYLOAD, "too short for 2 DAC codes"),
    (Kind.DAC_OUT, struct.pack("<HHB", 1, 5, 0), Reason.BAD_PAYLOAD, "1 bytes after"),
    (Kind.HEARTBEAT, b"\x09", Reason.BAD_PAYLOAD, "node state 9"),
    (Kind.COMMAND, struct.pack("<BH", 9, 1), Reason.BAD_PAYLOAD, "command 9"),
    (Kind.PARAM_WRITE, b"\x01k\x01\x00" + struct.pack("<d", float("nan")), Reason.NON_FINITE,
     "NaN or Inf"),
    (Kind.PARAM_WRITE, b"\x01k\x02\x01\x01\x00\x00\x00" + struct.pack("<f", float("-inf")),
     Reason.NON_FINITE, "NaN or Inf"),
    (Kind.PARAM_WRITE, b"\x01k\x01\x01\x02\x00\x00\x00" + bytes(8), Reason.BAD_PAYLOAD,
     "needs 16 data bytes"),
    (Kind.PARAM_WRITE, b"\x01k\x09\x00", Reason.BAD_PAYLOAD, "parameter dtype 9"),
    (Kind.PARAM_WRITE, b"\x01k\x01\x09", Reason.BAD_PAYLOAD, "9 dimensions"),
    (Kind.PARAM_WRITE, b"\x01k\x06\x00\x02", Reason.OUT_OF_RANGE, "bool bytes"),
    (Kind.PARAM_WRITE, b"\x02\xff\xfe\x01\x00" + bytes(8), Reason.BAD_PAYLOAD, "not UTF-8"),
    (Kind.PARAM_WRITE, b"\x01k\x07\x01\x01\x00\x00\x00a", Reason.BAD_PAYLOAD, "shape ()"),
    (Kind.PARAM_WRITE, b"\x00\x01\x00" + bytes(8), Reason.BAD_PAYLOAD, "non-blank"),
    (Kind.STATUS, b"\x00\x00\x00\x00\x01\x00\x07", Reason.BAD_PAYLOAD, "control characters"),
    (Kind.PONG, struct.pack("<HQq", 0xFFFF, 0, 0), Reason.OUT_OF_RANGE, "ping node 65535"),
    (Kind.SIGNAL, struct.pack("<BHd", 1, 1, float("inf")), Reason.NON_FINITE, "signal value"),
    (Kind.SIGNAL, struct.pack("<BHd", 2, 1, 0.0), Reason.BAD_PAYLOAD, "expected F64 or I64"),
    (Kind.SIGNAL, struct.pack("<BHd", 1, 2, 0.0), Reason.BAD_PAYLOAD, "too short for 2 signal"),
    (Kind.SIGNAL, struct.pack("<BHdB", 1, 1, 0.0, 0), Reason.BAD_PAYLOAD, "1 bytes after"),
])
def test_well_framed_bad_payloads(kind, payload, reason, words):
    with pytest.raises(MessageError, match=words) as e:
        decode(frame(kind, payload))
    assert e.value.reason == reason


def test_header_fields_are_checked():
    with pytest.raises(MessageError, match="reserved") as e:
        decode(frame(Kind.PING, struct.pack("<H", 1), reserved=3))
    assert e.value.reason == Reason.BAD_HEADER
    with pytest.raises(MessageError, match="0x0004") as e:
        decode(frame(Kind.PING, struct.pack("<H", 1), flags=0x0004))
    assert e.value.reason == Reason.BAD_HEADER
    with pytest.raises(MessageError, match="node id 65535") as e:
        decode(frame(Kind.PING, struct.pack("<H", 1), node_id=0xFFFF))
    assert e.value.reason == Reason.BAD_HEADER


def test_unknown_kind_lists_the_known_ones():
    with pytest.raises(MessageError, match="DAC_OUT=1"):
        decode(frame(0, b""))


def test_non_bytes_input_is_a_message_error():
    for bad in (None, "BRHM", 12, [1, 2]):
        with pytest.raises(MessageError):
            decode(bad)
    data = encode(msg(Ping(1)))
    assert decode(bytearray(data)) == decode(memoryview(data)) == decode(data)


@pytest.mark.parametrize("make, reason, words", [
    (lambda: DacOut((0, 4096)), Reason.OUT_OF_RANGE, "DAC code 4096 on channel 1"),
    (lambda: DacOut((-1,)), Reason.OUT_OF_RANGE, "out of range 0..4095"),
    (lambda: DacOut((1.5,)), Reason.BAD_PAYLOAD, "integers"),
    (lambda: DacOut(range(70000)), Reason.BAD_PAYLOAD, "at most 65535"),
    (lambda: SensorsIn((sch.COUNT_MAX + 1,)), Reason.OUT_OF_RANGE, "counter value"),
    (lambda: SensorsIn((0,), (4096,)), Reason.OUT_OF_RANGE, "ADC code"),
    (lambda: ParamWrite("k", [1.0, float("nan")]), Reason.NON_FINITE, "NaN"),
    (lambda: ParamWrite("k", np.inf), Reason.NON_FINITE, "NaN"),
    (lambda: ParamWrite("k", np.zeros(2, dtype=np.complex128)), Reason.BAD_PAYLOAD, "dtype"),
    (lambda: ParamWrite("k", [[1.0], [1.0, 2.0]]), Reason.BAD_PAYLOAD, "not an array"),
    (lambda: ParamWrite("k", np.zeros((1,) * 9)), Reason.BAD_PAYLOAD, "9 dimensions"),
    (lambda: ParamWrite("", 1.0), Reason.BAD_PAYLOAD, "non-blank"),
    (lambda: ParamWrite("x" * 256, 1.0), Reason.BAD_PAYLOAD, "at most 255"),
    (lambda: Heartbeat(17), Reason.BAD_PAYLOAD, "node state 17"),
    (lambda: sch.Signal(np.zeros((2, 2))), Reason.BAD_PAYLOAD, "vector"),
    (lambda: sch.Signal(np.zeros(2, dtype=np.float32)), Reason.BAD_PAYLOAD, "float64 or int64"),
    (lambda: sch.Signal([1.0, float("nan")]), Reason.NON_FINITE, "signal value"),
    (lambda: Command(CommandCode.STOP, 70000), Reason.OUT_OF_RANGE, "target node"),
    (lambda: Status(Severity.INFO, NodeState.READY, text=1), Reason.BAD_PAYLOAD, "a str"),
    (lambda: Message(DacOut(()), 65535, 0, 0, 0), Reason.BAD_HEADER, "node id"),
    (lambda: Message(DacOut(()), 1, -1, 0, 0), Reason.BAD_HEADER, "seq -1"),
    (lambda: Message(DacOut(()), 1, 0, 2**63, 0), Reason.BAD_HEADER, "tick"),
    (lambda: Message(DacOut(()), 1, 0, 0, 0, flags=0x8000), Reason.BAD_HEADER, "unknown"),
    (lambda: Message("not a body", 1, 0, 0, 0), Reason.BAD_PAYLOAD, "body must be one of"),
])
def test_invalid_values_are_refused_at_construction(make, reason, words):
    with pytest.raises(MessageError, match=words) as e:
        make()
    assert e.value.reason == reason


def test_numpy_values_become_plain_ints_and_arrays_are_copied():
    codes = np.array([1, 2, 3], dtype=np.int64)
    m = Message(DacOut(codes), np.uint16(4), np.uint64(5), np.int64(6), 7)
    codes[0] = 99
    assert m.body.codes == (1, 2, 3) and all(type(c) is int for c in m.body.codes)
    assert type(m.node_id) is int and m.seq == 5
    value = np.ones(3)
    p = ParamWrite("k", value)
    value[0] = 5.0
    assert p.value[0] == 1.0 and not p.value.flags.writeable


def test_param_write_equality_compares_dtype_shape_and_data():
    assert ParamWrite("k", [1.0, 2.0]) == ParamWrite("k", np.array([1.0, 2.0]))
    assert ParamWrite("k", [1.0, 2.0]) != ParamWrite("k", [1.0, 3.0])
    assert ParamWrite("k", [1.0, 2.0]) != ParamWrite("k", np.array([1.0, 2.0], dtype=np.float32))
    assert ParamWrite("k", [1.0, 2.0]) != ParamWrite("k", [[1.0, 2.0]])
    assert ParamWrite("k", 1) != ParamWrite("j", 1)


def test_big_endian_arrays_travel_as_their_values():
    be = np.array([1.25, -3.5], dtype=">f8")
    back = decode(encode(msg(ParamWrite("k", be)))).body.value
    np.testing.assert_array_equal(back, [1.25, -3.5])
