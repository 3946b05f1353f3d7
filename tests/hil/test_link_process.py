"""The link between two real processes over loopback TCP: this process and a scripted peer
(`python -m helpers.link_peer`) exchange messages both ways; content, sequence numbers, loss
counting, malformed messages and a clean close are checked. Waits have deadlines; nothing is
asserted about time."""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers import helpers_env
from helpers.link_peer import echo_sensors

from brahma.wire.link import Link, free_local_port
from brahma.wire.schema import (
    Command,
    CommandCode,
    DacOut,
    Heartbeat,
    Message,
    NodeState,
    SensorsIn,
    encode,
)

ROOT = Path(__file__).resolve().parents[2]
DEADLINE_S = 20.0
ME, PEER = 1, 2
# what the peer sends on "burst" when told RESET: seqs with gaps, a late one, a duplicate,
# and damaged messages in between
BURST = "0,1,2,crc,5,6,7,4,6,truncated,bad_magic,10,11,unknown_kind,out_of_range,12"


def start_peer(rig, my_port, peer_port, *extra):
    env = helpers_env()
    return subprocess.Popen(
        [sys.executable, "-m", "helpers.link_peer", "--node", str(PEER), "--rig", rig,
         "--listen", f"tcp/127.0.0.1:{peer_port}", "--connect", f"tcp/127.0.0.1:{my_port}",
         "--idle-timeout-s", "60", *extra],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT, env=env)


def wait_ready(link, heartbeats):
    """Handshake: the peer says READY (it sees our subscribers), and we see its."""
    deadline = time.monotonic() + DEADLINE_S
    while (m := heartbeats.wait(DEADLINE_S)) is not None and m.body.state != NodeState.READY:
        assert time.monotonic() < deadline, f"the peer stays {m.body.state.name}"
    assert m is not None, "no heartbeat from the peer"
    for topic in ("dac", "command", "burst_in"):
        assert link.wait_for_subscribers(topic, DEADLINE_S), topic
    assert link.wait_for_node(PEER, DEADLINE_S)


@pytest.fixture
def session():
    rig = f"proc{os.getpid()}"
    my_port, peer_port = free_local_port(), free_local_port()
    link = Link.open(ME, rig=rig, listen=[f"tcp/127.0.0.1:{my_port}"])
    inboxes = {t: link.subscribe(t, k) for t, k in
               (("sensors", SensorsIn), ("burst", None), ("heartbeat", Heartbeat))}
    peer = start_peer(rig, my_port, peer_port, "--burst", BURST)
    try:
        wait_ready(link, inboxes["heartbeat"])
        yield link, inboxes, peer
    finally:
        link.close()
        if peer.poll() is None:
            peer.kill()
        peer.communicate(timeout=DEADLINE_S)


def stop_peer(link, peer):
    link.publish("command", Command(CommandCode.STOP, PEER), tick=0)
    out, err = peer.communicate(timeout=DEADLINE_S)
    assert peer.returncode == 0, err
    return json.loads(out.strip().splitlines()[-1])


def test_exchange_both_ways_with_loss_counting_and_a_clean_close(session):
    link, inboxes, peer = session
    sensors, burst = inboxes["sensors"], inboxes["burst"]

    # this process -> peer -> this process: one DAC frame out, its echo back, 30 times
    sent = []
    for k in range(30):
        sent.append(link.publish("dac", DacOut((k, 4095 - k, 100 * (k % 40))), tick=1000 + k))
        echo = sensors.wait(DEADLINE_S)
        assert echo is not None, f"no echo for DAC frame {k}"
        assert echo.body == echo_sensors(sent[-1].body)
        assert (echo.tick, echo.seq, echo.node_id) == (1000 + k, k, PEER)
    assert sensors.stats(PEER).lost == 0 and sensors.errors == {}

    # a gappy, damaged stream from the peer
    link.publish("command", Command(CommandCode.RESET, PEER), tick=0)
    got = []
    while not got or got[-1].seq != 12:
        m = burst.wait(DEADLINE_S)
        assert m is not None, f"burst incomplete: {[g.seq for g in got]}"
        got.append(m)
    assert [m.seq for m in got] == [0, 1, 2, 5, 6, 7, 4, 10, 11, 12]
    assert all(m.body == SensorsIn((m.seq,), (m.seq,)) and m.tick == m.seq for m in got)
    st = burst.stats(PEER).snapshot()
    assert (st["lost"], st["reordered"], st["duplicates"], st["delivered"]) == (3, 1, 1, 10)
    assert burst.errors == {"crc_mismatch": 1, "truncated": 1, "bad_magic": 1,
                            "unknown_kind": 1, "out_of_range": 1}

    # a gappy, damaged stream to the peer, counted on its side
    for seq in (0, 1, 3, 4, 8):
        link.publish_raw("burst_in", encode(Message(DacOut((seq,)), ME, seq, seq, 1000 * seq)))
    link.publish_raw("burst_in", b"not a message")
    assert link.ping(PEER, DEADLINE_S) is not None  # the link still works both ways
    rtt = link.rtt_ns(PEER)
    assert rtt is not None and rtt.count >= 1

    snap = stop_peer(link, peer)
    dac_in = snap["received"]["dac"]["streams"][str(ME)]
    assert (dac_in["delivered"], dac_in["lost"], dac_in["last_seq"]) == (30, 0, 29)
    assert snap["dac_latest_tick"] == 1029
    burst_in = snap["received"]["burst_in"]
    assert burst_in["streams"][str(ME)]["lost"] == 4  # 2, 5, 6, 7
    assert burst_in["errors"] == {"bad_magic": 1}
    assert snap["sent"]["sensors"]["messages"] == 30

    # the peer closed its session and exited: this side sees it gone
    deadline = time.monotonic() + DEADLINE_S
    while link.peers() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert link.peers() == []


def test_an_unclosed_link_does_not_hang_the_interpreter_exit():
    port = free_local_port()
    code = ("from brahma.wire.link import Link\n"
            "from brahma.wire.schema import DacOut\n"
            f"link = Link.open(5, listen=['tcp/127.0.0.1:{port}'])\n"
            "link.subscribe('x', callback=lambda m: None)\n"
            "link.publish('x', DacOut((1,)), tick=0)\n"
            "print('leaving without close')\n")
    env = helpers_env()
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=DEADLINE_S, env=env, cwd=ROOT, check=False)
    assert proc.returncode == 0, proc.stderr
    assert "leaving without close" in proc.stdout
