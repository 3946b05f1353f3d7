"""The External Mode server: configuration checks, decimation, access control with its reject
records (in process, with a stand-in run control), and malformed requests sent to the demo
target running in its own process."""

import struct
import threading
import time

import pytest
from helpers.demo_target import DemoTargetProcess
from helpers.external_standins import StandInRunControl

from brahma.errors import ConfigError
from brahma.hil.external.protocol import (
    Ack,
    ExtOp,
    GetStatus,
    ReplyStatus,
    RunReport,
    SetParams,
    decode_body,
    encode_body,
)
from brahma.hil.external.server import (
    REQUEST_TOPIC,
    ExternalModeServer,
    _Stream,
    check_loopback,
    reply_topic,
)
from brahma.host.client import ExternalModeClient, RejectedError
from brahma.rt import ParamServer, ParamSpec, TapSet
from brahma.wire.link import Link, free_local_port
from brahma.wire.schema import DacOut, External, Message, NodeState, encode, frame

TOKEN = "t0ken-for-tests"
DEADLINE_S = 10.0


class StoppedTarget(StandInRunControl):
    """A run control whose run is not ticking (so writes stay queued), at tick 7."""

    def __init__(self):
        super().__init__(tick=7)


def make_params():
    params = ParamServer()
    params.declare("kp", ParamSpec("float", range=(0, 10)), 1.0)
    return params


@pytest.mark.parametrize("endpoint", ["tcp/0.0.0.0:7450", "tcp/192.168.1.5:7450",
                                      "tcp/example.org:7450"])
def test_non_loopback_endpoints_are_refused_unless_allowed(endpoint):
    with pytest.raises(ConfigError, match="not on loopback"):
        ExternalModeServer(endpoint, make_params(), TapSet(), StoppedTarget(), TOKEN)
    check_loopback(["tcp/127.0.0.1:1", "tcp/localhost:2", "tcp/[::1]:3"], "listen")
    ExternalModeServer(endpoint, make_params(), TapSet(), StoppedTarget(), TOKEN,
                       allow_remote=True)  # built, not started


def test_an_empty_token_is_refused():
    for token in ("", None):
        with pytest.raises(ConfigError, match="token"):
            ExternalModeServer("tcp/127.0.0.1:7450", make_params(), TapSet(), StoppedTarget(),
                               token)


def test_decimation_keeps_the_first_sample_of_each_tick_bucket():
    taps = TapSet()
    tap = taps.add("u")
    ticks = [0, 4, 8, 12, 16, 20, 28, 36, 40, 44]  # 24 and 32 skipped by the loop
    for k in ticks:
        tap.write(k, k * 1e-3, float(k))
    server = ExternalModeServer("tcp/127.0.0.1:7450", make_params(), taps, StoppedTarget(),
                                TOKEN)
    st = _Stream(names=("u",), stride=10, cursors={"u": 0}, last_bucket={"u": -1},
                 lost={"u": 0})
    b = server._read_block(st, "u")
    assert b.ticks.tolist() == [0, 12, 20, 36, 40]
    assert b.values.tolist() == [0.0, 12.0, 20.0, 36.0, 40.0]
    assert server._read_block(st, "u") is None  # nothing new
    for k in (48, 52, 0, 4, 8, 12):  # 48 is in bucket 4, already sent; then a new run
        tap.write(k, k * 1e-3, float(k))
    assert server._read_block(st, "u").ticks.tolist() == [52, 0, 12]


def test_token_checks_count_and_report_rejections_and_writes_queue_when_stopped():
    port = free_local_port()
    rejects = []
    control = StoppedTarget()
    params = make_params()
    with ExternalModeServer(f"tcp/127.0.0.1:{port}", params, TapSet(), control, TOKEN,
                            on_reject=rejects.append) as server:
        bad = ExternalModeClient.connect(f"tcp/127.0.0.1:{port}", token="wrong",
                                         timeout_s=DEADLINE_S)
        anon = ExternalModeClient.connect(f"tcp/127.0.0.1:{port}", token="",
                                          timeout_s=DEADLINE_S)
        good = ExternalModeClient.connect(f"tcp/127.0.0.1:{port}", token=TOKEN,
                                          timeout_s=DEADLINE_S)
        try:
            for client in (bad, anon):
                with pytest.raises(RejectedError) as e:
                    client.set("kp", 2.0)
                assert e.value.ack.status == ReplyStatus.UNAUTHORIZED
                with pytest.raises(RejectedError):
                    client.estop()
            assert control.calls == []
            assert [(r.node_id, r.reason) for r in rejects] == [
                (bad._link.node_id, "wrong token"), (bad._link.node_id, "wrong token"),
                (anon._link.node_id, "no token"), (anon._link.node_id, "no token")]
            assert server.counters()["auth_rejected"] == 4
            assert bad.get("kp") == 1.0  # reads are open
            ack = good.set("kp", 2.0)
            assert ack.status == ReplyStatus.QUEUED and ack.tick == -1
            assert params.pending() == 1
            assert good.estop().tick == 7 and control.calls == ["estop"]
        finally:
            for c in (bad, anon, good):
                c.close()


class TickingTarget(StoppedTarget):
    """A run control over a stand-in loop that applies the queued parameter changes at each
    tick boundary and then notes the tick (as the executive does), reporting `state`: READY or
    ESTOP with outputs held or latched while the loop ticks, as `TargetControl` does."""

    def __init__(self, params, state):
        super().__init__()
        self.params, self.state, self.tick = params, state, -1
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)

    def _loop(self):
        while not self._stop.wait(0.0005):
            self.params.apply_pending(self.tick + 1)
            self.tick += 1

    def __enter__(self):
        self._thread.start()
        deadline = time.monotonic() + DEADLINE_S
        while self.tick < 0:
            assert time.monotonic() < deadline, "the stand-in loop does not tick"
            time.sleep(0.001)
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join(DEADLINE_S)

    def status(self):
        return RunReport(self.state, self.tick)


@pytest.mark.parametrize("state", [NodeState.READY, NodeState.ESTOP])
def test_a_write_while_the_loop_ticks_with_held_outputs_is_acked_at_its_tick(state):
    port = free_local_port()
    params = make_params()
    with TickingTarget(params, state) as control, ExternalModeServer(
            f"tcp/127.0.0.1:{port}", params, TapSet(), control, TOKEN,
            apply_timeout_s=DEADLINE_S) as server, ExternalModeClient.connect(
            f"tcp/127.0.0.1:{port}", token=TOKEN, timeout_s=2 * DEADLINE_S) as client:
        ack = client.set("kp", 2.0)
        assert ack.status == ReplyStatus.OK and ack.text == "applied"
        rec = params.change_log[-1]
        assert (rec.name, rec.value, rec.version) == ("kp", 2.0, 1)
        assert ack.tick == rec.tick >= 0 and dict(ack.versions) == {"kp": 1}
        assert params.get("kp") == 2.0 and server.counters()["writes_applied"] == 1


def test_a_write_before_the_loop_has_ticked_is_queued():
    port = free_local_port()
    params = make_params()
    control = TickingTarget(params, NodeState.READY)  # never started: tick -1
    with ExternalModeServer(f"tcp/127.0.0.1:{port}", params, TapSet(), control, TOKEN,
                            apply_timeout_s=DEADLINE_S), ExternalModeClient.connect(
            f"tcp/127.0.0.1:{port}", token=TOKEN, timeout_s=2 * DEADLINE_S) as client:
        ack = client.set("kp", 2.0)
    assert ack.status == ReplyStatus.QUEUED and ack.tick == -1
    assert params.pending() == 1 and params.get("kp") == 1.0


@pytest.fixture(scope="module")
def target():
    with DemoTargetProcess(TOKEN, "--autostart") as t:
        yield t


@pytest.fixture
def raw(target):
    """A bare link to the target: send any bytes on its request topic, read its replies."""
    link = Link.open(4242, connect=[target.endpoint])
    replies = link.subscribe(reply_topic(4242), External)
    assert link.wait_for_peers(1, DEADLINE_S)
    assert link.wait_for_subscribers(REQUEST_TOPIC, DEADLINE_S)
    # the first answer proves the reply path is set up
    deadline = time.monotonic() + DEADLINE_S
    while time.monotonic() < deadline:
        link.publish(REQUEST_TOPIC, encode_body(GetStatus()), tick=-1)
        if replies.wait(0.3) is not None:
            break
    replies.drain()
    yield link, replies
    link.close()


def answer(replies):
    m = replies.wait(DEADLINE_S)
    assert m is not None, "no answer"
    return m, decode_body(m.body)


def status_of(link, replies):
    link.publish(REQUEST_TOPIC, encode_body(GetStatus()), tick=-1)
    _, body = answer(replies)
    assert isinstance(body, RunReport)
    return body


def test_malformed_requests_are_answered_or_counted_and_the_loop_goes_on(raw):
    link, replies = raw
    before = status_of(link, replies)
    assert before.state == NodeState.RUNNING
    token = struct.pack("<B", len(TOKEN)) + TOKEN.encode()
    cases = [  # (payload of an EXTERNAL message or another body, expected status, words)
        (External(99, b""), ReplyStatus.BAD_REQUEST, "op 99 is unknown"),
        (External(ExtOp.LIST_PARAMS, b"\x05"), ReplyStatus.BAD_REQUEST, "too short"),
        (External(ExtOp.ACK, encode_body(Ack(1, 0)).data), ReplyStatus.BAD_REQUEST,
         "not a request"),
        (DacOut((1, 2)), ReplyStatus.BAD_REQUEST, "expected an EXTERNAL message"),
        (External(ExtOp.SET_PARAMS, token + encode_body(SetParams.of({"kp": 1.0})).data[1:-8]
                  + struct.pack("<d", float("nan"))), ReplyStatus.BAD_VALUE, "NaN"),
    ]
    for body, status, words in cases:
        sent = link.publish(REQUEST_TOPIC, body, tick=-1)
        _, ack = answer(replies)
        assert isinstance(ack, Ack) and ack.acked_seq == sent.seq
        assert ack.status == status and words in ack.text
    # bytes that do not decode: no trustworthy sender to answer, but counted
    good = encode(Message(encode_body(GetStatus()), 4242, 10**6, -1, time.monotonic_ns()))
    link.publish_raw(REQUEST_TOPIC, good[:-1] + bytes([good[-1] ^ 1]))
    link.publish_raw(REQUEST_TOPIC, frame(200, b"", node_id=4242))
    link.publish_raw(REQUEST_TOPIC, b"BRHM")
    assert replies.wait(0.5) is None
    after = status_of(link, replies)
    assert after.counter("malformed") - before.counter("malformed") == len(cases) + 3
    assert after.state == NodeState.RUNNING and after.tick > before.tick
    assert after.counter("writes_applied") == before.counter("writes_applied")
    client = ExternalModeClient.connect(link.config.connect[0], token=TOKEN)
    try:
        assert client.get("kp") == 0.85  # the NaN never reached the parameter
        assert client.status().tick > after.tick
    finally:
        client.close()


def test_signal_rates_are_given_or_inferred_from_the_tap_ticks():
    taps = TapSet()
    for name in ("given", "control", "fresh"):
        taps.add(name)
    for k in (0, 4, 8):
        taps["control"].write(k, k * 1e-3, 0.0)
    taps["fresh"].write(0, 0.0, 0.0)  # one sample: no rate yet
    server = ExternalModeServer("tcp/127.0.0.1:7450", make_params(), taps, StoppedTarget(),
                                TOKEN, base_rate_hz=1000.0, signal_rates={"given": 125.0})
    assert [server._rate(n) for n in ("given", "control", "fresh")] == [125.0, 250.0, 0.0]
