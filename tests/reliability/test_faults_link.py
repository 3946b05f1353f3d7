"""The fault-injection layer (brahma.wire.faults): the spec string, the seeded decisions, the
publisher behind a spec (against a recording stand-in publisher), and a FaultyLink over a
real loopback link, where the receiver's LinkStats must count exactly what was injected.

Expected detection: every injected drop is a gap the receiver counts lost, every duplicate a
duplicate, every held message a reordered one, every delay shows in the one-way latency."""

import math
import random
import time

import pytest

from brahma.errors import ConfigError
from brahma.wire.faults import (
    FaultError,
    FaultSpec,
    FaultSpecError,
    FaultyLink,
    FaultyPublisher,
    _Scheduler,
    decide,
    kill,
    open_link,
    parse_duration,
    pause,
    paused,
    resume,
    topic_rng,
)
from brahma.wire.link import Link, free_local_port
from brahma.wire.schema import NodeState, Severity, Status

DEADLINE_S = 10.0


# --------------------------------------------------------------------------- the spec string

@pytest.mark.parametrize("text, expected", [
    ("", FaultSpec()),
    ("none", FaultSpec()),
    ("drop=0.1,delay=5ms,jitter=2ms,dup=0.01,reorder=0.05,seed=1",
     FaultSpec(drop=0.1, delay_s=5e-3, jitter_s=2e-3, dup=0.01, reorder=0.05, seed=1)),
    ("drop=10%", FaultSpec(drop=0.1)),
    (" drop = 0.5 , delay = 500us ", FaultSpec(drop=0.5, delay_s=500e-6)),
    ("delay=0.2s,hold=10ms", FaultSpec(delay_s=0.2, hold_s=0.01)),
    ("drop=1,topics=dac+device/*/sensors,nodes=controller",
     FaultSpec(drop=1.0, topics=("dac", "device/*/sensors"), nodes=("controller",))),
])
def test_specs_parse(text, expected):
    spec = FaultSpec.parse(text)
    assert spec == expected
    assert FaultSpec.parse(str(spec)) == spec


@pytest.mark.parametrize("text, words", [
    ("drop", "expected KEY=VALUE"),
    ("drop=", "expected KEY=VALUE"),
    ("=0.1", "expected KEY=VALUE"),
    ("dorp=0.1", "unknown key 'dorp'; known: drop, dup"),
    ("drop=1.5", "probability is in 0..1"),
    ("drop=-0.1", "probability is in 0..1"),
    ("drop=lots", "expected a probability like 0.1 or 10%, got 'lots'"),
    ("drop=150%", "probability is in 0..1"),
    ("delay=5", "expected a duration with a unit"),
    ("delay=5 min", "expected a duration with a unit"),
    ("delay=-5ms", "expected a duration with a unit"),
    ("delay=61s", "duration in 0..60 s"),
    ("jitter=2ms", "jitter 2ms exceeds delay 0ns"),
    ("delay=1ms,jitter=2ms", "jitter 2ms exceeds delay 1ms"),
    ("seed=-1", "expected an integer >= 0"),
    ("seed=1.5", "expected an integer >= 0"),
    ("drop=0.1,drop=0.2", "drop is given twice"),
    ("drop=0.1;delay=1ms", "expected a probability"),
    ("topics=a b", "joined by '+'"),
    ("reorder=0.1,hold=0ms", "reorder needs hold > 0"),
])
def test_bad_specs_name_the_item_and_what_it_expects(text, words):
    with pytest.raises(FaultSpecError) as e:
        FaultSpec.parse(text)
    assert words in str(e.value), str(e.value)
    assert isinstance(e.value, ConfigError)  # the CLI prints it without a traceback


def test_durations_and_the_topic_and_node_filters():
    assert parse_duration("100ns") == pytest.approx(1e-7)
    assert parse_duration("2.5ms") == pytest.approx(2.5e-3)
    spec = FaultSpec.parse("drop=0.1,topics=dac+device/*/sensors,nodes=ctrl*")
    assert spec.applies_to_topic("dac") and spec.applies_to_topic("device/3/sensors")
    assert not spec.applies_to_topic("command") and not spec.applies_to_topic("dac2")
    assert spec.applies_to_node("ctrl_a") and not spec.applies_to_node("target")
    assert FaultSpec().applies_to_topic("anything") and not FaultSpec().active
    assert FaultSpec(delay_s=1e-3).active


# --------------------------------------------------------------------------- decisions

def fates(spec, n, topic="dac"):
    rng = topic_rng(spec, topic)
    return [decide(spec, rng) for _ in range(n)]


def binomial_ok(k, n, p, sigmas=5.0):
    return abs(k - n * p) <= sigmas * math.sqrt(n * p * (1 - p)) + 1


def test_decisions_are_seeded_per_topic_and_follow_the_probabilities():
    spec = FaultSpec(drop=0.1, dup=0.02, reorder=0.05, delay_s=5e-3, jitter_s=2e-3, seed=7)
    a, b = fates(spec, 20000), fates(spec, 20000)
    assert a == b  # reproducible
    assert fates(spec, 200, "sensors") != a[:200]  # each topic its own stream
    assert fates(FaultSpec(drop=0.1, seed=8), 200) != fates(FaultSpec(drop=0.1, seed=7), 200)
    n = len(a)
    drops = sum(f.drop for f in a)
    kept = [f for f in a if not f.drop]
    dups = sum(len(f.delays_s) == 2 for f in kept)
    holds = sum(f.hold for f in kept)
    assert binomial_ok(drops, n, 0.1)
    assert binomial_ok(dups, len(kept), 0.02)
    assert binomial_ok(holds, len(kept) - dups, 0.05)
    assert not any(f.hold and len(f.delays_s) == 2 for f in kept)
    delays = [d for f in kept for d in f.delays_s]
    assert 3e-3 <= min(delays) < 3.1e-3 and 6.9e-3 < max(delays) <= 7e-3


# --------------------------------------------------------------------------- the publisher

class Recorder:
    """Stands in for a Zenoh publisher: records what is put, in order."""

    def __init__(self):
        self.puts = []
        self.key_expr = "brahma/t/dac"

    def put(self, data):
        self.puts.append(data)


def publisher(spec):
    sched = _Scheduler()
    return FaultyPublisher(Recorder(), "dac", spec, sched), sched


def test_drops_duplicates_and_holds_reach_the_wire_as_decided():
    spec = FaultSpec(drop=0.2, dup=0.1, reorder=0.1, hold_s=10.0, seed=3)
    pub, sched = publisher(spec)
    expected = fates(spec, 500)
    msgs = [i.to_bytes(4, "little") for i in range(500)]
    for m in msgs:
        pub.put(m)
    sched.close()
    got = [int.from_bytes(b, "little") for b in pub._pub.puts]
    # replay the decisions: a held message goes out right after the next one sent
    want, held = [], None
    for i, f in enumerate(expected):
        if f.drop:
            continue
        if f.hold and held is None:
            held = i
            continue
        want.append(i)
        if held is not None:
            want.append(held)
            held = None
        want += [i] * (len(f.delays_s) - 1)
    assert got == want
    c = pub.counts
    assert c["messages"] == 500 and c["dropped"] == sum(f.drop for f in expected)
    assert c["sent"] == len(got) and pub.key_expr == "brahma/t/dac"  # the rest is delegated


def test_a_held_message_without_a_successor_goes_out_after_hold():
    pub, sched = publisher(FaultSpec(reorder=1.0, hold_s=0.02))
    pub.put(b"only")
    assert pub._pub.puts == []
    deadline = time.monotonic() + DEADLINE_S
    while not pub._pub.puts and time.monotonic() < deadline:
        time.sleep(0.005)
    sched.close()
    assert pub._pub.puts == [b"only"]
    assert pub.counts["released_by_timeout"] == 1 and pub.counts["held"] == 0


def test_delayed_messages_wait_and_those_pending_at_close_are_counted():
    pub, sched = publisher(FaultSpec(delay_s=0.05))
    t0 = time.monotonic()
    pub.put(b"a")
    assert pub._pub.puts == []
    while not pub._pub.puts:
        assert time.monotonic() - t0 < DEADLINE_S
        time.sleep(0.002)
    assert time.monotonic() - t0 >= 0.05
    pub.put(b"b")
    sched.close()
    assert pub._pub.puts == [b"a"] and sched.unsent_at_close == 1


# --------------------------------------------------------------------------- over a real link

@pytest.fixture
def link_pair():
    made = []

    def make(spec):
        port = free_local_port()
        rx = Link.open(2, rig="faults", listen=[f"tcp/127.0.0.1:{port}"])
        tx = FaultyLink.open(1, faults=spec, rig="faults", connect=[f"tcp/127.0.0.1:{port}"])
        made.extend((tx, rx))
        return tx, rx

    yield make
    for link in made:
        link.close()


def send_statuses(tx, rx, topic, n, period_s=5e-4):
    """n Status messages (a kind that waits for room rather than drop: no loss of its own)."""
    inbox = rx.subscribe(topic, Status, queue_size=4 * n)
    assert tx.wait_for_subscribers(topic, DEADLINE_S)
    for k in range(n):
        tx.publish(topic, Status(Severity.INFO, NodeState.RUNNING, k % 1000), tick=k)
        time.sleep(period_s)
    return inbox


def settled(inbox, node, expected, timeout_s=DEADLINE_S):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        s = inbox.stats(node)
        if s is not None and s.received >= expected:
            time.sleep(0.05)  # nothing else is coming; let stragglers land
            return s
        time.sleep(0.01)
    return inbox.stats(node)


def test_the_receiver_counts_exactly_what_was_injected(link_pair):
    tx, rx = link_pair("drop=0.1,dup=0.05,reorder=0.05,seed=4")
    inbox = send_statuses(tx, rx, "s", 1500)
    c = tx.faults_snapshot()["topics"]["s"]
    s = settled(inbox, 1, c["sent"])
    assert c["messages"] == 1500 and c["dropped"] > 0 and c["held"] > 0
    assert s.received == c["sent"]
    assert s.lost == c["dropped"]
    assert s.duplicates == c["duplicated"]
    assert s.reordered == c["held"]
    assert s.delivered == 1500 - c["dropped"]


def test_a_delay_shows_in_the_latency_and_other_topics_are_untouched(link_pair):
    tx, rx = link_pair("delay=20ms,jitter=5ms,topics=slow")
    slow = send_statuses(tx, rx, "slow", 100, period_s=2e-3)
    fast = send_statuses(tx, rx, "fast", 100, period_s=2e-3)
    s_slow, s_fast = settled(slow, 1, 100), settled(fast, 1, 100)
    assert s_slow.delivered == s_fast.delivered == 100 and s_slow.lost == 0
    lat = s_slow.latency.summary()
    assert lat["min_s"] >= 0.015  # never earlier than delay - jitter
    assert s_fast.latency.summary()["p50_s"] < lat["min_s"]
    assert "fast" not in tx.faults_snapshot()["topics"]


def test_open_link_injects_only_on_the_named_nodes():
    port = free_local_port()
    ep = [f"tcp/127.0.0.1:{port}"]
    plain = open_link(1, inject="drop=0.5,nodes=controller", node_name="target", listen=ep)
    try:
        assert type(plain) is Link
    finally:
        plain.close()
    faulty = open_link(1, inject="drop=0.5,nodes=controller", node_name="controller", listen=ep)
    try:
        assert isinstance(faulty, FaultyLink) and faulty.faults.drop == 0.5
    finally:
        faulty.close()
    with pytest.raises(FaultSpecError):
        open_link(1, inject="drop=2", listen=ep)


# --------------------------------------------------------------------------- processes

def test_pause_resume_and_kill_a_process():
    import subprocess
    import sys

    child = subprocess.Popen([sys.executable, "-c", "import time\nwhile True: time.sleep(.01)"])
    try:
        def state():
            with open(f"/proc/{child.pid}/stat") as f:
                return f.read().split(") ")[1][0]

        with paused(child):
            deadline = time.monotonic() + DEADLINE_S  # the signal is delivered asynchronously
            while state() != "T" and time.monotonic() < deadline:
                time.sleep(0.001)
            assert state() == "T"  # stopped
        deadline = time.monotonic() + DEADLINE_S
        while state() == "T" and time.monotonic() < deadline:
            time.sleep(0.001)
        assert state() != "T"  # running again
        pause(child.pid)
        resume(child.pid)
        kill(child)
        assert child.returncode == -9
        with pytest.raises(FaultError, match="no such process"):
            pause(child.pid)
        with pytest.raises(FaultError, match="expected a process id"):
            kill("nope")
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()


def test_the_random_module_is_not_touched():
    state = random.getstate()
    fates(FaultSpec(drop=0.5), 100)
    assert random.getstate() == state


def test_faults_can_start_mid_run(link_pair):
    tx, rx = link_pair("none")
    inbox = send_statuses(tx, rx, "s", 200)
    tx.set_faults("drop=1")
    for k in range(200, 300):
        tx.publish("s", Status(Severity.INFO, NodeState.RUNNING, k), tick=k)
    tx.set_faults("none")
    tx.publish("s", Status(Severity.INFO, NodeState.RUNNING, 0), tick=300)
    s = settled(inbox, 1, 201)
    assert s.delivered == 201 and s.lost == 100 and s.last_seq == 300
    assert tx.faults_snapshot()["topics"]["s"]["dropped"] == 100
