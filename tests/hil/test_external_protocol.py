"""The External Mode protocol inside the link schema: round trips of every op, and rejections."""

import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from brahma.hil.external.protocol import (
    Ack,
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
    TaskTiming,
    decode_body,
    encode_body,
)
from brahma.wire import schema as sch
from brahma.wire.schema import CommandCode, External, Message, MessageError, NodeState, Reason

BODIES = [
    ListParams(), ListParams(("kp", "K")), ListSignals(("voltage",)), GetStatus(),
    RunCommand(CommandCode.ESTOP, "s3cret"), RunCommand(CommandCode.START),
    SetParams.of({"kp": 2.5, "K": np.arange(6.0).reshape(2, 3), "mode": "servo",
                  "on": True, "n": np.int64(3)}, "tok"),
    StreamRequest(("voltage", "error"), 125.0), StreamRequest((), 1.0),
    ListParams(("kp",), "tok"), GetStatus("tok"), StreamRequest(("voltage",), 50.0, "tok"),
    Ack(7, ReplyStatus.OK, 1234, "applied", (("kp", 3), ("K", 1))),
    Ack(2**64 - 1, ReplyStatus.UNAUTHORIZED, -1, "no token"),
    ParamList(3, (ParamInfo("kp", "float", (), 0.85, 2, (0.0, 20.0), "V/rad", "P gain"),
                  ParamInfo("K", "float", (1, 3), np.array([[1.0, -2.0, 3.5]]), 0),
                  ParamInfo("mode", "enum", (), "p", 1, choices=("p", "servo")))),
    SignalList(4, (SignalInfo("voltage", (), 250.0), SignalInfo("q", (3,), 1000.0))),
    RunReport(NodeState.RUNNING, 99, "mode p",
              (TaskTiming("plant", 1000.0, 10, 1, 2, 2e-5, 5e-5, 1e-4, 3e-6),),
              (("requests", 5), ("auth_rejected", 1)), acked_seq=8),
    SignalFrame(12, (SignalBlock("voltage", [4, 8], [0.004, 0.008], [0.5, -0.25], lost=3),
                     SignalBlock("q", [1], [0.001], [[1.0, 2.0, 3.0]]),
                     SignalBlock("empty", np.zeros(0, int), np.zeros(0), np.zeros((0, 2))))),
]


@pytest.mark.parametrize("body", BODIES, ids=lambda b: type(b).__name__)
def test_every_op_round_trips_through_the_link_schema(body):
    msg = Message(encode_body(body), node_id=3, seq=5, tick=-1, stamp_ns=1)
    back = sch.decode(sch.encode(msg))
    assert isinstance(back.body, External) and back.body.op == body.OP
    assert decode_body(back.body) == body


def test_values_keep_their_dtype_and_shape():
    s = decode_body(encode_body(SetParams.of({"K": np.ones((2, 3)), "n": np.int64(-4),
                                              "b": np.array([True, False])}, "t")))
    vals = {w.name: w.value for w in s.writes}
    assert vals["K"].shape == (2, 3) and vals["K"].dtype == np.float64
    assert vals["n"].dtype == np.int64 and vals["n"].item() == -4
    assert vals["b"].dtype == bool and vals["b"].tolist() == [True, False]
    info = ParamInfo("K", "float", (1, 3), np.array([[1.0, 2.0, 3.0]]), 0)
    assert info.python_value().shape == (1, 3)
    assert ParamInfo("kp", "float", (), 2.5, 0).python_value() == 2.5


@pytest.mark.parametrize("make, words", [
    (lambda: ListParams(("a", "a")), "repeat"),
    (lambda: ListParams("kp"), "not one str"),
    (lambda: RunCommand(9), "command 9"),
    (lambda: RunCommand(CommandCode.STOP, 5), "token must be a str"),
    (lambda: SetParams(()), "at least one"),
    (lambda: SetParams.of({"kp": float("nan")}), "NaN"),
    (lambda: StreamRequest(("v",), 0.0), "sample_hz"),
    (lambda: StreamRequest(("v",), float("inf")), "sample_hz"),
    (lambda: Ack(1, 42), "reply status"),
    (lambda: ParamInfo("kp", "complex", (), 1.0, 0), "kind"),
    (lambda: ParamInfo("kp", "float", (), 1.0, 0, (2.0, 1.0)), "min <= max"),
    (lambda: SignalBlock("v", [1, 2], [0.0], [1.0, 2.0]), "same length"),
    (lambda: RunReport(7, 0), "node state"),
])
def test_bad_bodies_are_refused_at_construction(make, words):
    with pytest.raises(MessageError, match=words):
        make()


def test_unknown_op_and_trailing_bytes_are_message_errors():
    with pytest.raises(MessageError, match="op 99 is unknown") as e:
        decode_body(External(99, b""))
    assert e.value.reason == Reason.UNKNOWN_KIND
    good = encode_body(ListParams(("kp",)))
    with pytest.raises(MessageError, match="after its last field"):
        decode_body(External(good.op, good.data + b"\x00"))


@pytest.mark.parametrize("body", BODIES, ids=lambda b: type(b).__name__)
def test_every_truncation_is_a_message_error(body):
    ext = encode_body(body)
    for n in range(len(ext.data)):
        try:
            decode_body(External(ext.op, ext.data[:n]))
        except MessageError:
            continue
        # a shorter payload can only be valid if it is a complete, different message: a
        # read without its optional token
        assert getattr(body, "token", "") and not isinstance(body, SetParams | RunCommand)
        assert n == len(ext.data) - 1 - len(body.token.encode())


def test_a_nan_in_a_crafted_write_is_a_value_error():
    good = encode_body(SetParams.of({"kp": 1.0}, "t")).data
    bad = good[:-8] + struct.pack("<d", float("nan"))
    with pytest.raises(MessageError) as e:
        decode_body(External(ExtOp.SET_PARAMS, bad))
    assert e.value.reason == Reason.NON_FINITE


@settings(max_examples=300, deadline=None)
@given(op=st.sampled_from(list(ExtOp)), data=st.binary(max_size=200))
def test_random_payloads_raise_only_message_errors(op, data):
    try:
        decode_body(External(op, data))
    except MessageError:
        pass


@pytest.mark.parametrize("raw", [b"SECRET\x01tok", b"SECRET\xfftok", b"SECRET\x7ftok"])
def test_a_malformed_token_is_refused_without_its_text(raw):
    # issue 14: the error goes into replies and logs, so it must not show what was sent
    for op, data in ((ExtOp.COMMAND, struct.pack("<BB", CommandCode.STOP, len(raw)) + raw),
                     (ExtOp.SET_PARAMS, struct.pack("<B", len(raw)) + raw + b"\x00\x00"),
                     (ExtOp.GET_STATUS, struct.pack("<B", len(raw)) + raw)):
        with pytest.raises(MessageError, match="token") as e:
            decode_body(External(op, data))
        assert "SECRET" not in str(e.value) and "tok" not in str(e.value).replace("token", "")
    if b"\xff" not in raw:  # the others are valid UTF-8 with a control character
        with pytest.raises(MessageError) as e:
            RunCommand(CommandCode.STOP, raw.decode())
        assert "SECRET" not in str(e.value)
