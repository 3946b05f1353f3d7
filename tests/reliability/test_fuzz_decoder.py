"""Fuzzing the receive paths (tests/hil/test_schema_fuzz.py fuzzes `schema.decode` itself):

- an Inbox (what a subscription runs in Zenoh's thread) takes any bytes without raising and
  accounts for every input exactly once: a rejection under its reason, a wrong kind, or an
  arrival in the sender's stream statistics;
- the External Mode server takes any EXTERNAL request (random or mutated valid ones) without
  an internal error, answers or counts each, and changes a parameter only for a valid write
  with the token.
"""

import time

import numpy as np
import pytest
from helpers.external_standins import StandInRunControl
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from brahma.hil.external.protocol import (
    ExtOp,
    GetStatus,
    ListParams,
    ListSignals,
    RunCommand,
    SetParams,
    StreamRequest,
    encode_body,
)
from brahma.hil.external.server import ExternalModeServer
from brahma.rt import ParamServer, ParamSpec, TapSet
from brahma.wire import schema as sch
from brahma.wire.link import Inbox, Link, free_local_port
from brahma.wire.schema import DacOut, Message, encode

FUZZ = settings(max_examples=700, deadline=None, suppress_health_check=[HealthCheck.too_slow])
TOKEN = "fuzz-token"


def valid_frames():
    return st.builds(
        lambda codes, node, seq: encode(Message(DacOut(tuple(codes)), node, seq, seq, 1000 + seq)),
        st.lists(st.integers(0, sch.DAC_MAX_CODE), max_size=16), st.integers(0, 3),
        st.integers(0, 50))


def mutated(frames):
    """A valid frame, then truncated, extended, or with bytes overwritten."""
    return st.tuples(frames, st.integers(0, 3), st.binary(max_size=8), st.integers(0, 200)).map(
        lambda t: (t[0] if t[1] == 0 else t[0][:t[3]] if t[1] == 1 else t[0] + t[2] if t[1] == 2
                   else t[0][:t[3]] + t[2] + t[0][t[3] + len(t[2]):]))


inputs = st.lists(st.one_of(st.binary(max_size=120), valid_frames(), mutated(valid_frames())),
                  max_size=30)


@FUZZ
@given(inputs)
def test_an_inbox_takes_any_bytes_and_accounts_for_each_once(batch):
    delivered = []
    inbox = Inbox("dac", DacOut, 8, sch.DEFAULT_MAX_BYTES, delivered.append, time.monotonic_ns)
    for data in batch:
        inbox._receive(data, time.monotonic_ns())
    snap = inbox.snapshot()
    arrivals = sum(s["received"] for s in snap["streams"].values())
    assert sum(snap["errors"].values()) + snap["wrong_kind"] + arrivals == len(batch)
    assert "internal" not in snap["errors"] and "callback" not in snap["errors"]
    assert len(delivered) == sum(s["delivered"] for s in snap["streams"].values())
    assert all(isinstance(m.body, DacOut) for m in delivered)


# --------------------------------------------------------------------------- External Mode

VALID = [encode_body(b) for b in (
    GetStatus(), ListParams(()), ListParams(("kp",)), ListSignals(()),
    RunCommand(sch.CommandCode.ESTOP, TOKEN), RunCommand(sch.CommandCode.START, "bad"),
    SetParams.of({"kp": 2.0}, TOKEN), SetParams.of({"kp": 2.0}, "bad"),
    SetParams.of({"kp": np.array([1.0, 2.0])}, TOKEN), StreamRequest(("u",), 10.0))]

requests = st.one_of(
    st.builds(sch.External, st.integers(0, 255), st.binary(max_size=64)),
    st.builds(lambda v, pos, junk, how: sch.External(v.op, (
        v.data[:pos] if how == 0 else v.data + junk if how == 1 else
        v.data[:pos] + junk + v.data[pos + len(junk):])),
        st.sampled_from(VALID), st.integers(0, 80), st.binary(min_size=1, max_size=6),
        st.integers(0, 2)),
    st.sampled_from(VALID))


AUTHORIZED = bytes([len(TOKEN)]) + TOKEN.encode()  # the token field (SET_PARAMS: first;
# COMMAND: after the command byte)


@pytest.fixture(scope="module")
def server_setup():
    """A server on its own link, its threads not started: the test thread runs what the
    request thread would (`_handle` of each queued request), so every request is finished when
    the counters are read."""
    params = ParamServer()
    params.declare("kp", ParamSpec("float", range=(0.0, 10.0)), 1.0)
    taps = TapSet()
    taps.add("u")
    control = StandInRunControl(tick=100)  # returns at once, thread-safe
    link = Link.open(0, rig="fuzz", listen=[f"tcp/127.0.0.1:{free_local_port()}"])
    server = ExternalModeServer(link, params, taps, control, TOKEN)
    yield server, params, control
    link.close()


@FUZZ
@given(st.lists(requests, min_size=1, max_size=12))
def test_the_external_mode_server_answers_or_counts_any_request(server_setup, batch):
    server, params, control = server_setup
    before, calls0 = server.counters(), len(control.calls)
    kp0 = params.get("kp")
    for i, body in enumerate(batch):
        server._on_message(Message(body, 4000 + i % 3, i, -1, time.monotonic_ns()))
        while (item := server._lanes.get(0.0)) is not None:  # both lanes, as served
            server._handle(*item)
    after = server.counters()
    assert after["errors"] == before["errors"]  # no internal error, whatever came in
    assert after["requests"] - before["requests"] == len(batch)
    params.apply_pending(1)
    kp = params.get("kp")
    if kp != kp0:  # only a write that carried the token can change a parameter
        assert any(b.op == ExtOp.SET_PARAMS and b.data.startswith(AUTHORIZED) for b in batch)
        assert 0.0 <= kp <= 10.0
        params.request("kp", kp0)
        params.apply_pending(2)
    if len(control.calls) > calls0:  # and only a command with the token runs one
        assert any(b.op == ExtOp.COMMAND and b.data[1:].startswith(AUTHORIZED) for b in batch)
