"""The authenticated link (issue 14 item 1): sessions of one process over loopback TCP, and a
rogue Zenoh peer on the same endpoint that knows the schema but not the run's key. What it
sends unsigned, signed with another key, with a forged header, replayed, or under an id that is
not in the plan is refused, counted and reported; nothing of it reaches a reader."""

from __future__ import annotations

import json
import os
import stat
import time

import pytest
import zenoh
from helpers import wait_until

from brahma.errors import ConfigError
from brahma.wire.auth import KEY_BYTES, TAG_BYTES, LinkAuth, read_key, write_key
from brahma.wire.link import Link, free_local_port
from brahma.wire.schema import DacOut, External, Message, encode

DEADLINE_S = 10.0
KEY = bytes(range(KEY_BYTES))
PLAN = frozenset({1, 2})


def until(condition, timeout_s=DEADLINE_S):
    return wait_until(condition, timeout_s)


@pytest.fixture
def rig():
    """Node 1 (listens) and node 2 of one run, and a rogue raw Zenoh session connected to 1."""
    port = free_local_port()
    ep = f"tcp/127.0.0.1:{port}"
    a = Link.open(1, rig="auth", listen=[ep], auth=LinkAuth(KEY, PLAN))
    b = Link.open(2, rig="auth", connect=[ep], auth=LinkAuth(KEY, PLAN))
    cfg = zenoh.Config()
    cfg.insert_json5("mode", json.dumps("peer"))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("connect/endpoints", json.dumps([ep]))
    rogue = zenoh.open(cfg)
    assert a.wait_for_peers(2, DEADLINE_S) and b.wait_for_peers(1, DEADLINE_S)
    yield a, b, rogue
    rogue.close()
    b.close()
    a.close()


def reach(rogue, a, key):
    """Put a probe until `a` refuses one: the rogue's session has then learnt a's subscriber
    (before that its puts go nowhere); returns the number of refusals so far."""
    assert until(lambda: (rogue.put(key, b"probe"), a.refusals.total > 0)[1]), "never reached"
    time.sleep(0.1)  # the probes still in flight arrive
    return a.refusals.total


def frame(body, node_id=2, seq=0, tick=0):
    return encode(Message(body, node_id, seq, tick, time.monotonic_ns()))


def test_signed_messages_of_the_run_are_delivered(rig):
    a, b, _ = rig
    inbox = a.subscribe("ctl/dac", DacOut)
    assert b.wait_for_subscribers("ctl/dac", DEADLINE_S)
    for k in range(5):
        b.publish("ctl/dac", DacOut((k, 2048)), tick=k)
        assert (m := inbox.wait(DEADLINE_S)) is not None and m.body.codes == (k, 2048)
    assert a.refusals.total == 0 and a.snapshot()["authenticated"] is True
    assert a.wait_for_node(2, DEADLINE_S)  # the link's own pings are signed too


def test_what_a_peer_without_the_key_sends_is_refused_and_reported(rig):
    a, b, rogue = rig
    inbox = a.subscribe("ctl/dac", DacOut)
    key = a.config.key("ctl/dac")
    assert until(lambda: b.wait_for_subscribers("ctl/dac", 0.1))
    n0 = reach(rogue, a, key)  # the probes are "unauthenticated" refusals
    forged = frame(DacOut((4095, 4095)), node_id=2, seq=10**6, tick=10**9)
    other_key = LinkAuth(bytes(KEY_BYTES), PLAN)
    rogue.put(key, forged)  # unsigned
    rogue.put(key, other_key.sign(key, forged))  # signed with another key
    rogue.put(key, b"short")
    assert until(lambda: a.refusals.total == n0 + 3)
    assert a.refusals.snapshot()["by_reason"] == {"bad_mac": 2, "unauthenticated": n0 + 1}
    claimed = [(r["reason"], r["claimed_node"], r["topic"]) for r in a.refusals.since(n0)]
    assert claimed == [("bad_mac", 2, "ctl/dac"), ("bad_mac", 2, "ctl/dac"),
                       ("unauthenticated", None, "ctl/dac")]
    assert inbox.poll() is None and inbox.stats(2) is None  # no reader saw it, no stream moved
    b.publish("ctl/dac", DacOut((1, 2)), tick=1)  # the real sender is not locked out
    assert (m := inbox.wait(DEADLINE_S)) is not None and m.body.codes == (1, 2)


def test_a_captured_frame_replayed_or_altered_is_refused(rig):
    a, b, rogue = rig
    inbox = a.subscribe("ctl/dac", DacOut)
    key = a.config.key("ctl/dac")
    captured: list[bytes] = []  # what went on the wire from b (as a sniffer would see it)
    put = b._put
    b._put = lambda out, data: (captured.append(data), put(out, data))
    assert until(lambda: b.wait_for_subscribers("ctl/dac", 0.1))
    for k in range(3):
        b.publish("ctl/dac", DacOut((k,)), tick=k)
        assert inbox.wait(DEADLINE_S) is not None
    assert until(lambda: len(captured) == 3)
    n0 = reach(rogue, a, key)
    rogue.put(key, captured[0])  # replayed as it was
    altered = bytearray(captured[2])
    altered[20] ^= 0x01  # the sequence number, tag kept
    rogue.put(key, bytes(altered))
    rogue.put(a.config.key("ctl/other"), captured[2])  # on another topic
    a.subscribe("ctl/other", DacOut)
    assert until(lambda: a.refusals.total >= n0 + 2)
    time.sleep(0.2)
    reasons = a.refusals.snapshot()["by_reason"]
    assert reasons.get("replay") == 1 and reasons.get("bad_mac", 0) >= 1, reasons
    assert inbox.poll() is None
    assert inbox.stats(2).snapshot()["delivered"] == 3


def test_a_signed_sender_outside_the_plan_is_refused(rig):
    a, _, _ = rig
    port = free_local_port()
    intruder = Link.open(9, rig="auth", listen=[f"tcp/127.0.0.1:{port}"],
                         connect=[f"tcp/127.0.0.1:{a.config.listen[0].rsplit(':', 1)[1]}"],
                         auth=LinkAuth(KEY, None))  # the key, but not in the plan
    try:
        inbox = a.subscribe("command")
        assert until(lambda: intruder.wait_for_subscribers("command", 0.1))
        intruder.publish("command", DacOut((0,)), tick=0)
        assert until(lambda: a.refusals.total == 1)
        assert a.refusals.since(0)[0]["reason"] == "unknown_sender"
        assert a.refusals.since(0)[0]["claimed_node"] == 9 and inbox.poll() is None
    finally:
        intruder.close()


def test_external_mode_topics_are_left_to_external_mode(rig):
    a, _, rogue = rig
    inbox = a.subscribe("ext/request", External)
    key = a.config.key("ext/request")
    # put until one arrives (the rogue learns the subscriber first): none is refused
    assert until(lambda: (rogue.put(key, frame(External(1, b"x"), node_id=77)),
                          inbox.poll())[1] is not None)
    assert a.refusals.total == 0


def test_the_tag_is_128_bits_of_hmac_sha256_over_the_key_and_the_frame():
    auth = LinkAuth(KEY)
    data = frame(DacOut((7,)))
    signed = auth.sign("brahma/r/ctl/dac", data)
    assert len(signed) == len(data) + TAG_BYTES == len(data) + 16
    assert auth.check("brahma/r/ctl/dac", signed) == data
    with pytest.raises(Exception, match="bad_mac"):
        auth.check("brahma/r/ctl/sensors", signed)  # bound to its topic
    with pytest.raises(ConfigError, match="32 bytes"):
        LinkAuth(b"short")


def test_the_key_file_is_0600_and_checked(tmp_path):
    path = tmp_path / "link.key"
    key = write_key(path)
    assert len(key) == KEY_BYTES and read_key(path) == key
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o600
    assert write_key(tmp_path / "other.key") != key  # random per run
    os.chmod(path, 0o644)
    with pytest.raises(ConfigError, match="mode 0644 lets others read it"):
        read_key(path)
    bad = tmp_path / "bad.key"
    bad.write_text("zz")
    os.chmod(bad, 0o600)
    with pytest.raises(ConfigError, match="64 hex digits"):
        read_key(bad)
    with pytest.raises(ConfigError, match="No such file"):
        read_key(tmp_path / "missing.key")
