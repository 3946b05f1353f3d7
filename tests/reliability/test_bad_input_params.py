"""Parameter writes of the wrong shape, type or range into a running `brahma target --ext`,
through the External Mode client (and, for what the client refuses to send, as crafted bytes).

Expected: each is rejected with a reason naming the parameter and what it expects (BAD_VALUE /
UNKNOWN_NAME), nothing is applied (versions unchanged), and the run goes on (RUNNING, the tick
advancing, the servo driving the DAC)."""

import struct
import time

import numpy as np
import pytest
from reliability_rig import EXT_TOKEN

from brahma.hil.external.protocol import ReplyStatus, SetParams, decode_body, encode_body
from brahma.hil.external.server import REQUEST_TOPIC, reply_topic
from brahma.hil.target_params import param_specs
from brahma.host.client import RejectedError
from brahma.rt.params import ParameterError, validate
from brahma.wire.link import Link
from brahma.wire.schema import External, MessageError, NodeState, Reason

BAD_WRITES = [  # (name, value, status, words in the reason)
    ("reference.omega", [1.0, 2.0], ReplyStatus.BAD_VALUE, "got shape (2,)"),
    ("reference.omega", "fast", ReplyStatus.BAD_VALUE, "got str 'fast'"),
    ("reference.omega", True, ReplyStatus.BAD_VALUE, "got dtype bool"),
    ("reference.omega", -1.0, ReplyStatus.BAD_VALUE, "outside the range"),
    ("reference.omega", 1e300, ReplyStatus.BAD_VALUE, "outside the range"),
    ("reference.duty", 2.0, ReplyStatus.BAD_VALUE, "outside the range [0.001, 1.0]"),
    ("reference.amplitude", [0.1, 0.2], ReplyStatus.BAD_VALUE, "got shape (2,)"),
    ("reference.amplitude", [[0.1] * 4], ReplyStatus.BAD_VALUE, "got shape (1, 4)"),
    ("reference.amplitude", [9.0, 0, 0, 0], ReplyStatus.BAD_VALUE, "outside the range"),
    ("reference.kind", "square", ReplyStatus.BAD_VALUE, "'square' is not a valid choice"),
    ("reference.kind", 3, ReplyStatus.BAD_VALUE, "got ndarray array(3)"),
    ("output.enable", "yes", ReplyStatus.BAD_VALUE, "got str 'yes'"),
    ("output.enable", 1, ReplyStatus.BAD_VALUE, "got dtype int64"),
    ("K", 1.0, ReplyStatus.BAD_VALUE, "got shape () (expected float of shape (4, 12))"),
    ("K", np.zeros((12, 36)), ReplyStatus.BAD_VALUE, "got shape (12, 36)"),
    ("K", np.zeros((4, 12), dtype=bool), ReplyStatus.BAD_VALUE, "got dtype bool"),
    ("gain", 1.0, ReplyStatus.UNKNOWN_NAME, "no parameter named ['gain']"),
    ("reference", 1.0, ReplyStatus.UNKNOWN_NAME, "no parameter named ['reference']"),
]


def versions(client):
    return {p.name: p.version for p in client.params()}


def still_running(client, before):
    after = client.status()
    return after.state == NodeState.RUNNING and after.tick > before.tick, after


def test_bad_writes_are_rejected_with_a_reason_and_the_run_goes_on(ext_client, record):
    c = ext_client
    v0, before = versions(c), c.status()
    for name, value, status, words in BAD_WRITES:
        with pytest.raises(RejectedError) as e:
            c.set(name, value)
        assert e.value.ack.status == status, (name, value, e.value.ack)
        assert words in e.value.ack.text, (name, value, e.value.ack.text)
        assert name in e.value.ack.text
    ok, after = still_running(c, before)
    assert ok, after
    assert versions(c) == v0  # nothing applied
    assert after.counter("writes_rejected") - before.counter("writes_rejected") == len(
        BAD_WRITES)
    with c.stream(["dac_code"], sample_hz=250) as s:  # the servo still drives the outputs
        frame = s.get(10.0)
    assert frame is not None and np.any(frame.blocks[0].values != 2048)
    record("bad input", "wrong shape / type / range / name writes into a running target",
           expected="rejected with the reason, nothing applied, run goes on",
           detection=f"{len(BAD_WRITES)} of {len(BAD_WRITES)} rejected (BAD_VALUE / "
                     "UNKNOWN_NAME naming the parameter)",
           data_lost="none", state=f"RUNNING, tick {before.tick} -> {after.tick}",
           n=len(BAD_WRITES))


def test_an_atomic_write_with_one_bad_value_applies_none(ext_client):
    v0 = versions(ext_client)
    with pytest.raises(RejectedError, match=r"reference\.duty.*outside the range") as e:
        ext_client.set_many({"reference.omega": 4.0, "reference.duty": 2.0})
    assert e.value.ack.status == ReplyStatus.BAD_VALUE
    assert versions(ext_client) == v0 and ext_client.get("reference.omega") == 5.0


def test_nan_and_inf_never_leave_the_client(ext_client):
    for value in (float("nan"), float("inf"), [0.1, float("nan"), 0, 0]):
        name = "reference.omega" if np.ndim(value) == 0 else "reference.amplitude"
        with pytest.raises(MessageError) as e:
            ext_client.set(name, value)
        assert e.value.reason == Reason.NON_FINITE


@pytest.mark.parametrize("value", [float("nan"), float("inf"), float("-inf")])
def test_crafted_non_finite_writes_reach_the_server_and_are_refused(ext_target, ext_client,
                                                                    value):
    """The bytes a client without the encoder's checks would send: counted BAD_VALUE, not
    applied."""
    link = Link.open(4343, connect=[ext_target.endpoint])
    try:
        replies = link.subscribe(reply_topic(4343), External)
        assert link.wait_for_subscribers(REQUEST_TOPIC, 10.0)
        good = encode_body(SetParams.of({"reference.omega": 1.0}, EXT_TOKEN))
        crafted = External(good.op, good.data[:-8] + struct.pack("<d", value))  # the value
        deadline = time.monotonic() + 10.0
        ack = None
        while ack is None and time.monotonic() < deadline:  # the reply path may need a moment
            sent = link.publish(REQUEST_TOPIC, crafted, tick=-1)
            m = replies.wait(0.5)
            ack = None if m is None else decode_body(m.body)
        assert ack is not None and ack.acked_seq >= sent.seq - 20
        assert ack.status == ReplyStatus.BAD_VALUE and "NaN or Inf" in ack.text
    finally:
        link.close()
    assert ext_client.get("reference.omega") == 5.0


def test_a_physically_impossible_gain_is_refused():
    spec = param_specs(4)["K"]
    assert spec.range is not None
    with pytest.raises(ParameterError, match="range"):
        validate("K", spec, np.full((4, 12), 1e300))
