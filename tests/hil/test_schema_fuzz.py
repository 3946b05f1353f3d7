"""Fuzzing the decoder: for any bytes it returns a message or raises MessageError, nothing else;
what it accepts re-encodes to the same bytes; valid messages round-trip.
(bench/bench_fuzz_schema.py runs the same idea over >= 100 000 inputs.)"""

import struct

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from brahma.wire import schema as sch
from brahma.wire.schema import Message, MessageError, decode, encode, frame


def fuzz(n: int) -> settings:
    return settings(max_examples=n, deadline=None, suppress_health_check=[HealthCheck.too_slow])



ints16 = st.lists(st.integers(0, sch.DAC_MAX_CODE), max_size=20)
counts = st.lists(st.integers(sch.COUNT_MIN, sch.COUNT_MAX), max_size=12)
text = st.text(st.characters(codec="utf-8", categories=["L", "N", "P", "Zs"]), max_size=40)
name = text.filter(lambda s: s.strip() != "")
finite = st.floats(allow_nan=False, allow_infinity=False)
arrays = st.one_of(
    st.lists(finite, max_size=8).map(np.array),
    st.lists(finite, min_size=6, max_size=6).map(lambda v: np.array(v).reshape(2, 3)),
    st.lists(st.integers(-(2**63), 2**63 - 1), max_size=5).map(lambda v: np.array(v, np.int64)),
    st.lists(st.integers(-(2**31), 2**31 - 1), max_size=5).map(lambda v: np.array(v, np.int32)),
    st.lists(st.booleans(), max_size=5).map(lambda v: np.array(v, dtype=bool)),
    st.lists(st.integers(0, 255), max_size=5).map(lambda v: np.array(v, np.uint8)),
    finite, text)

bodies = st.one_of(
    ints16.map(sch.DacOut),
    st.builds(sch.SensorsIn, counts, ints16),
    st.sampled_from(sch.NodeState).map(sch.Heartbeat),
    st.builds(sch.Command, st.sampled_from(sch.CommandCode), st.integers(0, sch.BROADCAST)),
    st.builds(sch.ParamWrite, name, arrays),
    st.builds(sch.ParamAck, st.integers(0, 2**64 - 1), st.sampled_from(sch.AckStatus), name,
              text),
    st.builds(sch.Status, st.sampled_from(sch.Severity), st.sampled_from(sch.NodeState),
              st.integers(0, 0xFFFF), text),
    st.builds(sch.Ping, st.integers(0, sch.BROADCAST)),
    st.builds(sch.External, st.integers(0, 255), st.binary(max_size=40)),
    st.lists(finite, max_size=5).map(lambda v: sch.Signal(np.array(v, dtype=float))),
    st.lists(st.integers(-(2**63), 2**63 - 1), max_size=5).map(
        lambda v: sch.Signal(np.array(v, dtype=np.int64))),
    st.builds(sch.Pong, st.integers(0, sch.BROADCAST - 1), st.integers(0, 2**64 - 1),
              st.integers(-(2**63), 2**63 - 1)))

messages = st.builds(Message, bodies, st.integers(0, sch.BROADCAST - 1),
                     st.integers(0, 2**64 - 1), st.integers(-(2**63), 2**63 - 1),
                     st.integers(-(2**63), 2**63 - 1), st.sampled_from([0, sch.FLAG_SIMULATED]))


def check_decoder(data: bytes) -> None:
    try:
        m = decode(data)
    except MessageError as e:
        assert isinstance(e.reason, sch.Reason)
        return
    assert encode(m) == data  # what is accepted is canonical


@fuzz(1500)
@given(st.binary(max_size=300))
def test_random_bytes(data):
    check_decoder(data)


@fuzz(1500)
@given(st.binary(max_size=200))
def test_random_bytes_behind_a_valid_magic_and_version(tail):
    check_decoder(sch.MAGIC + bytes([sch.SCHEMA_VERSION]) + tail)


@fuzz(1000)
@given(messages, st.data())
def test_mutations_of_valid_messages(m, data):
    raw = bytearray(encode(m))
    op = data.draw(st.sampled_from(["flip", "truncate", "extend", "overwrite"]))
    if op == "flip":
        for bit in data.draw(st.lists(st.integers(0, len(raw) * 8 - 1), min_size=1, max_size=4)):
            raw[bit // 8] ^= 1 << (bit % 8)
    elif op == "truncate":
        del raw[data.draw(st.integers(0, len(raw) - 1)):]
    elif op == "extend":
        raw += data.draw(st.binary(min_size=1, max_size=20))
    else:
        at = data.draw(st.integers(0, len(raw) - 1))
        raw[at:at + 4] = data.draw(st.binary(min_size=1, max_size=4))
    check_decoder(bytes(raw))


@fuzz(1000)
@given(messages, st.data())
def test_resealed_payload_mutations_reach_the_payload_parsers(m, data):
    """Mutate the payload, then frame it with a correct CRC and length, so that the kind's own
    parser (not the CRC) has to catch the damage."""
    payload = bytearray(m.body.pack())
    for _ in range(data.draw(st.integers(1, 3))):
        op = data.draw(st.sampled_from(["flip", "cut", "grow", "set"]))
        if op == "flip" and payload:
            i = data.draw(st.integers(0, len(payload) - 1))
            payload[i] ^= 1 << data.draw(st.integers(0, 7))
        elif op == "cut" and payload:
            del payload[data.draw(st.integers(0, len(payload) - 1)):]
        elif op == "grow":
            payload += data.draw(st.binary(min_size=1, max_size=12))
        elif payload:
            i = data.draw(st.integers(0, len(payload) - 1))
            payload[i:i + 2] = struct.pack("<H", data.draw(st.integers(0, 0xFFFF)))
    kind = data.draw(st.sampled_from([m.kind, m.kind, data.draw(st.integers(0, 255))]))
    check_decoder(frame(kind, bytes(payload), node_id=m.node_id, seq=m.seq, tick=m.tick,
                        stamp_ns=m.stamp_ns, flags=m.flags))


@fuzz(500)
@given(messages)
def test_valid_messages_round_trip(m):
    assert decode(encode(m)) == m
