"""The link between two sessions of one process over loopback TCP: API behaviour and counting.
(test_link_process.py does the same across real processes.)"""

import json
import time

import pytest
from helpers import wait_until

from brahma.errors import ConfigError
from brahma.wire.link import Link, LinkConfig, LinkError, free_local_port
from brahma.wire.schema import (
    FLAG_SIMULATED,
    DacOut,
    Heartbeat,
    Message,
    NodeState,
    Ping,
    encode,
)

DEADLINE_S = 10.0


@pytest.fixture
def pair():
    port = free_local_port()
    a = Link.open(1, rig="local", listen=[f"tcp/127.0.0.1:{port}"])
    b = Link.open(2, rig="local", connect=[f"tcp/127.0.0.1:{port}"], simulated=True)
    assert a.wait_for_peers(1, DEADLINE_S) and b.wait_for_peers(1, DEADLINE_S)
    yield a, b
    b.close()
    a.close()


def collect(inbox, n, timeout_s=DEADLINE_S):
    out = []
    while len(out) < n and (m := inbox.wait(timeout_s)) is not None:
        out.append(m)
    return out


def until(condition, timeout_s=DEADLINE_S):
    return wait_until(condition, timeout_s)


def raw(body, seq, node_id=2, tick=None):
    return encode(Message(body, node_id, seq, seq if tick is None else tick, 1000 * (seq + 1)))


@pytest.mark.parametrize("kwargs, words", [
    ({"node_id": -1}, "node_id"),
    ({"node_id": 65535}, "node_id"),
    ({"rig": "a/b"}, "rig"),
    ({"listen": ("tcp/127.0.0.1",)}, "listen endpoint"),
    ({"listen": ("http://127.0.0.1:80",)}, "listen endpoint"),
    ({"connect": ("tcp/127.0.0.1:99999",)}, "connect endpoint"),
    ({"listen": (), "connect": ()}, "at least one"),
    ({"max_message_bytes": 10}, "max_message_bytes"),
    ({"queue_size": 0}, "queue_size"),
])
def test_bad_configuration_is_refused(kwargs, words):
    fields = {"node_id": 1, "listen": ("tcp/127.0.0.1:7447",)} | kwargs
    with pytest.raises(ConfigError, match=words):
        LinkConfig(**fields)


def test_zenoh_configuration_is_peer_mode_with_explicit_endpoints_and_no_multicast():
    cfg = LinkConfig(3, "rig1", listen="tcp/127.0.0.1:7447",
                     connect=("tcp/127.0.0.1:7448",)).zenoh_config()
    assert json.loads(cfg.get_json("mode")) == "peer"
    assert json.loads(cfg.get_json("scouting/multicast/enabled")) is False
    assert json.loads(cfg.get_json("scouting/gossip/enabled")) is False
    assert json.loads(cfg.get_json("listen/endpoints")) == ["tcp/127.0.0.1:7447"]
    assert json.loads(cfg.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7448"]
    assert LinkConfig(3, "rig1", listen=("tcp/127.0.0.1:1",)).key("io/dac") == "brahma/rig1/io/dac"


@pytest.mark.parametrize("topic", ["", "a/*", "a//b", "a/$b", "/a", 5])
def test_bad_topics_are_refused(pair, topic):
    a, _ = pair
    with pytest.raises(ConfigError, match="topic"):
        a.subscribe(topic)


def test_link_topics_are_reserved(pair):
    a, _ = pair
    with pytest.raises(ConfigError, match="reserved"):
        a.publish("_link/ping/2", Ping(2), tick=0)


def test_listening_on_a_busy_port_is_a_link_error():
    port = free_local_port()
    with Link.open(1, listen=[f"tcp/127.0.0.1:{port}"]), pytest.raises(LinkError, match=str(port)):
        Link.open(2, listen=[f"tcp/127.0.0.1:{port}"])


def test_messages_arrive_in_order_with_content_seq_tick_and_sender(pair):
    a, b = pair
    inbox = a.subscribe("dac", DacOut)
    assert b.wait_for_subscribers("dac", DEADLINE_S)
    sent, got = [], []
    for k in range(20):  # one in flight at a time: a real-time stream may drop bursts
        sent.append(b.publish("dac", DacOut((k, 4095 - k, 2048)), tick=100 + k))
        got += collect(inbox, 1)
    assert [m.body for m in got] == [m.body for m in sent]
    assert [m.seq for m in got] == list(range(20))
    assert [m.tick for m in got] == list(range(100, 120))
    assert all(m.node_id == 2 and m.flags == FLAG_SIMULATED for m in got)
    assert got == sent  # stamps and all
    latest = inbox.latest()
    assert latest.tick == 119 and latest.value.seq == 19
    st = inbox.stats(2).snapshot()
    assert (st["delivered"], st["lost"], st["duplicates"], st["reordered"]) == (20, 0, 0, 0)
    assert st["latency"]["count"] == 20 and st["latency"]["min_s"] > 0
    assert inbox.poll() is None and inbox.stats(7) is None


def test_skipped_sequence_numbers_are_counted_lost(pair):
    a, b = pair
    inbox = a.subscribe("dac", DacOut)
    assert b.wait_for_subscribers("dac", DEADLINE_S)
    for seq in (0, 1, 4, 5, 9):
        b.publish_raw("dac", raw(DacOut((seq,)), seq))
    got = collect(inbox, 5)
    assert [m.seq for m in got] == [0, 1, 4, 5, 9]
    st = inbox.stats(2)
    assert (st.lost, st.delivered, st.last_seq) == (5, 5, 9)


def test_late_messages_are_queued_but_do_not_replace_the_latest(pair):
    a, b = pair
    inbox = a.subscribe("dac", DacOut)
    assert b.wait_for_subscribers("dac", DEADLINE_S)
    for seq in (0, 2, 1, 2):
        b.publish_raw("dac", raw(DacOut((seq,)), seq))
    b.publish_raw("dac", raw(DacOut((3,)), 3))
    got = collect(inbox, 4)
    assert [m.seq for m in got] == [0, 2, 1, 3]  # the duplicate 2 is dropped
    st = inbox.stats(2)
    assert (st.reordered, st.duplicates, st.lost) == (1, 1, 0)
    # after seq 1 arrived late, the latest value was still seq 2; then 3
    assert inbox.latest().value.seq == 3


def test_an_inbox_without_dedupe_delivers_what_a_forged_high_seq_would_silence(pair):
    """A forger claims node 2's id with a far higher seq: on a deduplicating inbox node 2's
    own next messages then look old and are dropped; without dedupe they still arrive."""
    a, b = pair
    plain, open_ = a.subscribe("ext/x", DacOut), a.subscribe("ext/x", DacOut, dedupe=False)
    assert b.wait_for_subscribers("ext/x", DEADLINE_S)
    forged = encode(Message(DacOut((9,)), 2, 10**9, 0, time.monotonic_ns() + 10**12))
    b.publish_raw("ext/x", forged)
    for seq in (0, 1):  # node 2's real ones, older in seq and in stamp than the forgery
        b.publish_raw("ext/x", raw(DacOut((seq,)), seq))
    got = collect(open_, 3)
    assert [m.seq for m in got] == [10**9, 0, 1]
    assert open_.stats(2).snapshot()["stale"] + open_.stats(2).snapshot()["duplicates"] == 2
    assert [m.seq for m in collect(plain, 3, timeout_s=1.0)] == [10**9]  # silenced


def test_malformed_and_wrong_kind_messages_are_counted_not_raised(pair):
    a, b = pair
    inbox = a.subscribe("dac", DacOut)
    assert b.wait_for_subscribers("dac", DEADLINE_S)
    good = raw(DacOut((1,)), 0)
    for bad in (b"garbage", good[:-1], good + b"!", b"XXXX" + good[4:]):
        b.publish_raw("dac", bad)
    b.publish_raw("dac", raw(Heartbeat(NodeState.READY), 0))
    b.publish("dac", DacOut((7,)), tick=5)
    (m,) = collect(inbox, 1)
    assert m.body == DacOut((7,))
    assert inbox.errors == {"truncated": 1, "length_mismatch": 1, "bad_magic": 2}
    snap = inbox.snapshot()
    assert snap["wrong_kind"] == 1 and "bad_magic" in snap["last_error"]


def test_callbacks_get_every_message_and_their_errors_are_counted(pair):
    a, b = pair
    seen = []

    def callback(msg):
        seen.append(msg.seq)
        if msg.seq == 1:
            raise RuntimeError("boom")

    inbox = a.subscribe("dac", DacOut, callback=callback)
    assert b.wait_for_subscribers("dac", DEADLINE_S)
    got = []
    for k in range(3):
        b.publish("dac", DacOut((k,)), tick=k)
        got += collect(inbox, 1)
    assert [m.seq for m in got] == [0, 1, 2]
    assert seen == [0, 1, 2]
    assert inbox.errors == {"callback": 1}
    assert "boom" in inbox.snapshot()["last_error"]


def test_a_full_queue_drops_the_oldest_and_counts_it(pair):
    a, b = pair
    inbox = a.subscribe("dac", DacOut, queue_size=3)
    assert b.wait_for_subscribers("dac", DEADLINE_S)
    for k in range(10):
        b.publish_raw("dac", raw(DacOut((k,)), k))
    assert until(lambda: (s := inbox.latest()) is not None and s.value.seq == 9)
    assert [m.seq for m in inbox.drain()] == [7, 8, 9]
    assert inbox.snapshot()["overflow"] == 7


def test_ping_measures_a_round_trip_and_snapshot_is_json(pair):
    a, b = pair
    assert a.wait_for_node(2, DEADLINE_S)
    rtts = [a.ping(2, DEADLINE_S) for _ in range(5)]
    assert all(r is not None and r > 0 for r in rtts)
    assert a.rtt_ns(2).count >= 5
    snap = json.loads(json.dumps(a.snapshot()))
    assert snap["rtt"]["2"]["count"] >= 5 and snap["node_id"] == 1
    assert snap["clock"].startswith("CLOCK_MONOTONIC")
    assert b.snapshot()["sent"]["_link/pong/1"]["messages"] >= 5
    assert a.ping(99, timeout_s=0.05) is None  # nobody is node 99


def test_other_rigs_do_not_match(pair):
    a, b = pair
    a.subscribe("dac")
    port = a.config.listen[0].rsplit(":", 1)[1]
    with Link.open(3, rig="other", connect=[f"tcp/127.0.0.1:{port}"]) as c:
        assert c.wait_for_peers(1, DEADLINE_S)
        assert b.wait_for_subscribers("dac", DEADLINE_S)
        assert not c.wait_for_subscribers("dac", timeout_s=0.5)


def test_close_is_clean_and_idempotent(pair):
    a, b = pair
    inbox = a.subscribe("dac")
    a.close()
    a.close()
    assert a.closed
    with pytest.raises(LinkError, match="closed"):
        a.publish("dac", DacOut((1,)), tick=0)
    with pytest.raises(LinkError, match="closed"):
        a.subscribe("dac")
    assert inbox.poll() is None
    assert until(lambda: b.peers() == [])  # b saw a leave


def test_a_polled_inbox_takes_messages_in_on_the_readers_side_without_a_thread(pair):
    import threading
    a, b = pair
    before = threading.active_count()
    inbox = a.subscribe("dac", DacOut, polled=True, queue_size=8)
    assert inbox.polled and threading.active_count() == before  # no callback thread
    assert b.wait_for_subscribers("dac", DEADLINE_S)
    sent = [b.publish("dac", DacOut((k,)), tick=k) for k in range(3)]
    got = collect(inbox, 3)
    assert got == sent
    assert inbox.latest().value.seq == 2 and inbox.poll() is None
    # nobody reads for a while: Zenoh's ring keeps the newest 8, the older ones are lost
    for k in range(3, 23):
        b.publish("dac", DacOut((k,)), tick=k)
    time.sleep(0.5)
    assert inbox.stats(2).delivered == 3  # nothing taken in until the reader reads
    got = [m.seq for m in inbox.drain()]  # (a loaded machine may drop a frame in transit)
    assert 0 < len(got) <= 8 and got == sorted(got) and got[-1] == 22 and got[0] >= 15
    st = inbox.stats(2)
    assert st.delivered == 3 + len(got) and st.lost == 23 - st.delivered
    assert inbox.wait(0.05) is None  # waits, then nothing


def test_a_polled_inbox_has_no_callback(pair):
    a, _ = pair
    with pytest.raises(ConfigError, match="polled inbox has no callback"):
        a.subscribe("dac", DacOut, polled=True, callback=lambda m: None)
