"""The External Mode server under abuse (issue 14), in process with a stand-in run control:
the E-stop's own path, the token checked before any queue, the budget of unauthenticated
requests, the stream slots held for token holders, no malformed token echoed."""

import threading
import time

import pytest
from helpers.external_standins import StandInRunControl

from brahma.hil.external.budget import Budget, LogLimiter
from brahma.hil.external.protocol import (
    Ack,
    ExtOp,
    GetStatus,
    ReplyStatus,
    RunCommand,
    decode_body,
    encode_body,
)
from brahma.hil.external.server import REQUEST_TOPIC, ExternalModeServer, _Lanes, reply_topic
from brahma.host.client import ExternalModeClient, RejectedError
from brahma.rt import ParamServer, ParamSpec, TapSet
from brahma.wire.link import Link, free_local_port
from brahma.wire.schema import CommandCode, External, Message

TOKEN = "abuse-test-token"
DEADLINE_S = 10.0


def make_server(control=None, **options):
    params = ParamServer()
    params.declare("kp", ParamSpec("float", range=(0, 10)), 1.0)
    taps = TapSet()
    taps.add("u").write(0, 0.0, 0.0)
    ep = f"tcp/127.0.0.1:{free_local_port()}"
    return ExternalModeServer(ep, params, taps, control or StandInRunControl(tick=3), TOKEN,
                              **options), ep


def raw_link(ep, node):
    link = Link.open(node, connect=[ep])
    replies = link.subscribe(reply_topic(node), External)
    assert link.wait_for_subscribers(REQUEST_TOPIC, DEADLINE_S)
    return link, replies


def test_estop_has_its_own_path_while_the_request_path_is_stuck():
    """A refusal's on_reject that never returns holds the request topic's Zenoh thread (as a
    flood would): the E-stop, on its own topic and thread, is still handled and answered."""
    release = threading.Event()
    stuck = threading.Event()

    def hold(_rec):
        if not stuck.is_set():
            stuck.set()
            release.wait(DEADLINE_S)

    control = StandInRunControl(tick=3)
    server, ep = make_server(control, on_reject=hold)
    with server, ExternalModeClient.connect(ep, token=TOKEN, timeout_s=DEADLINE_S) as c:
        bad, _ = raw_link(ep, 777)
        try:
            bad.publish(REQUEST_TOPIC, encode_body(RunCommand(CommandCode.STOP, "wrong")),
                        tick=-1)
            assert stuck.wait(DEADLINE_S)
            ack = c.estop()
            assert ack.status == ReplyStatus.OK and ack.tick == 3
            assert control.calls == ["estop"] and stuck.is_set() and not release.is_set()
            with pytest.raises(TimeoutError):  # the stuck path answers nothing meanwhile
                c._request(GetStatus(TOKEN), object, timeout_s=0.3)
        finally:
            release.set()
            bad.close()
        assert c.status().tick == 3  # and serves again once freed


def test_the_estop_topic_takes_an_estop_with_the_token_only():
    control = StandInRunControl(tick=3)
    server, ep = make_server(control)
    with server, ExternalModeClient.connect(ep, token="wrong", timeout_s=DEADLINE_S) as c:
        with pytest.raises(RejectedError) as e:
            c.estop()
        assert e.value.ack.status == ReplyStatus.UNAUTHORIZED
        with pytest.raises(RejectedError) as e:
            c._request(RunCommand(CommandCode.STOP, TOKEN), Ack, topic="ext/estop")
        assert e.value.ack.status == ReplyStatus.BAD_REQUEST and "ESTOP" in e.value.ack.text
        assert control.calls == []


def test_the_lanes_serve_token_holders_first_and_are_bounded():
    lanes = _Lanes(auth_size=2, open_size=1)
    m = Message(External(ExtOp.GET_STATUS, b""), 1, 0, -1, 0)
    assert lanes.put((m, "open", False)) and not lanes.put((m, "open2", False))
    assert lanes.put((m, "a1", True)) and lanes.put((m, "a2", True))
    assert not lanes.put((m, "a3", True))
    assert [lanes.get(0.1)[1] for _ in range(3)] == ["a1", "a2", "open"]
    assert lanes.get(0.01) is None


def test_an_unauthenticated_flood_is_dropped_within_its_budget_and_the_token_holder_served():
    server, ep = make_server(budget=Budget(per_client=(1.0, 20), shared=(1.0, 40)))
    with server, ExternalModeClient.connect(ep, token=TOKEN, timeout_s=DEADLINE_S) as c:
        flood, replies = raw_link(ep, 4242)
        try:
            n = 500
            for _ in range(n):
                flood.publish(REQUEST_TOPIC, encode_body(RunCommand(CommandCode.STOP, "x")),
                              tick=-1)
            for _ in range(n):
                flood.publish(REQUEST_TOPIC, encode_body(GetStatus()), tick=-1)
            assert c.status().counter("requests") > 0  # the token holder's reads: served
            assert c.set("kp", 2.0).status == ReplyStatus.QUEUED  # and its writes
            deadline = time.monotonic() + DEADLINE_S
            while server.counters()["requests"] < 2 * n and time.monotonic() < deadline:
                time.sleep(0.05)
            counts = server.counters()
            assert counts["auth_rejected"] == n  # every refusal counted...
            answered = len(replies.drain())
            # ...but one client gets at most its burst (20) of answers, plus the refill
            assert answered <= 20 + 1.0 * DEADLINE_S + 1
            assert counts["throttled"] >= 2 * n - answered
        finally:
            flood.close()


def test_the_shared_budget_holds_a_flood_that_claims_many_ids():
    b = Budget(per_client=(1.0, 5), shared=(1.0, 12), clock=lambda: 0.0)
    assert sum(b.take(node) for node in range(100)) == 12  # 100 claimed ids: 12 get through
    now = [0.0]
    b = Budget(per_client=(10.0, 2), shared=(100.0, 100), clock=lambda: now[0])
    assert [b.take(1) for _ in range(3)] == [True, True, False]
    now[0] = 0.1  # one token refilled
    assert [b.take(1), b.take(1), b.take(2)] == [True, False, True]
    with pytest.raises(ValueError, match="burst"):
        Budget(per_client=(1.0, 0))


def test_the_log_limiter_sums_up_what_it_did_not_log(caplog):
    now = [0.0]
    import logging

    lim = LogLimiter(logging.getLogger("test.limiter"), per_window=3, window_s=10.0,
                     clock=lambda: now[0])
    with caplog.at_level(logging.WARNING, "test.limiter"):
        logged = [lim.warning("refused %d", i) for i in range(1000)]
        now[0] = 11.0
        lim.flush()
    assert logged.count(True) == 3
    assert [r.getMessage() for r in caplog.records][:3] == ["refused 0", "refused 1",
                                                            "refused 2"]
    assert "997 more" in caplog.records[-1].getMessage() and len(caplog.records) == 4


def test_stream_slots_are_held_for_token_holders():
    server, ep = make_server(max_streams=4, reserved_streams=2)
    with server:
        anon = [ExternalModeClient.connect(ep, token="", timeout_s=DEADLINE_S)
                for _ in range(3)]
        admin = ExternalModeClient.connect(ep, token=TOKEN, timeout_s=DEADLINE_S)
        try:
            anon[0].stream(["u"], sample_hz=1000)
            anon[1].stream(["u"])
            # without the token, at most OPEN_STREAM_MAX_HZ (100) at the base rate of 1 kHz
            assert server._streams[anon[0]._link.node_id].stride == 10
            with pytest.raises(RejectedError, match="for token holders"):
                anon[2].stream(["u"])
            admin.stream(["u"], sample_hz=1000)
            assert server._streams[admin._link.node_id].stride == 1
            assert len(server._streams) == 3 and server._streams[admin._link.node_id].authed
        finally:
            for c in (*anon, admin):
                c.close()


def test_an_unauthenticated_request_cannot_stop_a_token_holders_stream():
    from brahma.hil.external.protocol import StreamRequest

    server, ep = make_server(max_streams=2, reserved_streams=1)
    with server, ExternalModeClient.connect(ep, token=TOKEN, timeout_s=DEADLINE_S) as admin:
        admin.stream(["u"])
        node = admin._link.node_id
        # the same node id, claimed by another sender without the token
        ack = server._subscribe(Message(External(ExtOp.STREAM, b""), node, 0, -1, 0),
                                StreamRequest((), 1.0), authed=False)
        assert ack.status == ReplyStatus.UNAUTHORIZED and node in server._streams
        # a token holder takes the slot of an open stream when all are taken
        others = [ExternalModeClient.connect(ep, token="", timeout_s=DEADLINE_S)]
        try:
            others[0].stream(["u"])
            assert len(server._streams) == 2
            got = server._subscribe(Message(External(ExtOp.STREAM, b""), 99, 0, -1, 0),
                                    StreamRequest(("u",), 10.0, TOKEN), authed=True)
            assert got.status == ReplyStatus.OK
            assert set(server._streams) == {node, 99}
        finally:
            others[0].close()


def test_a_malformed_token_is_never_echoed_in_the_reply_or_the_log(caplog):
    import logging
    import struct

    server, ep = make_server()
    secret = b"MY-SECRET\x01\xfe"
    with server, caplog.at_level(logging.WARNING, "brahma.hil.external.server"):
        link, replies = raw_link(ep, 555)
        try:
            for op, data in ((ExtOp.COMMAND, struct.pack("<BB", CommandCode.STOP, len(secret))
                              + secret),
                             (ExtOp.SET_PARAMS, struct.pack("<B", 10) + b"MY-SECRET\x01"
                              + b"\x00\x00")):
                link.publish(REQUEST_TOPIC, External(op, data), tick=-1)
                m = replies.wait(DEADLINE_S)
                assert m is not None
                ack = decode_body(m.body)
                assert ack.status == ReplyStatus.UNAUTHORIZED and "token" in ack.text
                assert "SECRET" not in ack.text
        finally:
            link.close()
    assert caplog.records and not any("SECRET" in r.getMessage() for r in caplog.records)
