"""Bad messages over a real link into running receivers: a `brahma device` node in its own
process (its DAC and command inboxes) and this side's device boards (its sensor inbox).

Expected: every malformed, truncated, oversized, wrong-version or non-finite message is counted
under its Reason by the receiving inbox and goes no further; the loop keeps running (the node
keeps publishing counts every period, answers pings, follows the DAC frames that are valid).
"""

import math
import struct
import time

import pytest
from reliability_rig import DEADLINE_S, DEVICE_NODE, DeviceProcess, wait_for

from brahma.hil.device_board import COMMAND_TOPIC, DAC_TOPIC, sensors_topic
from brahma.wire.link import Link
from brahma.wire.schema import (
    DEFAULT_MAX_BYTES,
    HEADER_BYTES,
    SCHEMA_VERSION,
    Command,
    CommandCode,
    DacOut,
    DType,
    Heartbeat,
    Kind,
    Message,
    NodeState,
    Reason,
    encode,
    frame,
)

SENDER = 77  # the node id in the bad messages' headers (sent as raw bytes by this side's link)


def param_payload(name, value):
    """A PARAM_WRITE payload of one f64 scalar, bypassing the encoder's checks."""
    raw = name.encode()
    return struct.pack("<B", len(raw)) + raw + struct.pack("<BBd", DType.F64, 0, value)


def good_dac(seq=10**6):
    return encode(Message(DacOut((2048,) * 16), SENDER, seq, 0, time.monotonic_ns()))


BAD = {  # name: (bytes, the Reason (or inbox counter) it is counted under)
    "empty": (b"", Reason.TRUNCATED),
    "half header": (good_dac()[:20], Reason.TRUNCATED),
    "truncated payload": (good_dac()[:-3], Reason.TRUNCATED),
    "extra bytes": (good_dac() + b"\0", Reason.LENGTH_MISMATCH),
    "bad magic": (b"XXXX" + good_dac()[4:], Reason.BAD_MAGIC),
    "newer version": (frame(Kind.DAC_OUT, good_dac()[HEADER_BYTES:], node_id=SENDER,
                            version=SCHEMA_VERSION + 1), Reason.BAD_VERSION),
    "version 0": (frame(Kind.DAC_OUT, good_dac()[HEADER_BYTES:], node_id=SENDER, version=0),
                  Reason.BAD_VERSION),
    "bad crc": (good_dac()[:-1] + bytes([good_dac()[-1] ^ 1]), Reason.CRC_MISMATCH),
    "unknown kind": (frame(200, b"", node_id=SENDER), Reason.UNKNOWN_KIND),
    "unknown flag": (frame(Kind.DAC_OUT, good_dac()[HEADER_BYTES:], node_id=SENDER,
                           flags=0x8000), Reason.BAD_HEADER),
    "reserved set": (frame(Kind.DAC_OUT, good_dac()[HEADER_BYTES:], node_id=SENDER,
                           reserved=1), Reason.BAD_HEADER),
    "code 4096": (frame(Kind.DAC_OUT, struct.pack("<HH", 1, 4096), node_id=SENDER),
                  Reason.OUT_OF_RANGE),
    "short payload": (frame(Kind.DAC_OUT, struct.pack("<H", 5), node_id=SENDER),
                      Reason.BAD_PAYLOAD),
    "oversized": (frame(Kind.DAC_OUT, bytes(DEFAULT_MAX_BYTES), node_id=SENDER),
                  Reason.OVERSIZED),
    "NaN value": (frame(Kind.PARAM_WRITE, param_payload("kp", math.nan), node_id=SENDER),
                  Reason.NON_FINITE),
    "Inf value": (frame(Kind.PARAM_WRITE, param_payload("kp", math.inf), node_id=SENDER),
                  Reason.NON_FINITE),
    "wrong kind": (encode(Message(Heartbeat(NodeState.READY), SENDER, 0, 0, 0)), "wrong_kind"),
}


def expected_counts(names, copies):
    out = {}
    for name in names:
        key = BAD[name][1]
        key = key.value if isinstance(key, Reason) else key
        out[key] = out.get(key, 0) + copies
    return out


@pytest.fixture
def device():
    dev = DeviceProcess("badmsg", watchdog_s=0.5).activate()
    yield dev
    dev.stop()


def received(summary, topic):
    return summary["link"]["received"][topic]


def test_bad_messages_into_a_running_device_node_are_counted_and_the_loop_goes_on(device,
                                                                                 record):
    # a third node, connected to the device: its raw topics wait for room (the target's DAC
    # topic drops under congestion, by design), so every message sent arrives
    sender = Link.open(SENDER, rig=device.rig, connect=[device.endpoint])
    for topic in (DAC_TOPIC, COMMAND_TOPIC):
        assert sender.wait_for_subscribers(topic, DEADLINE_S)
    device.drive(2.0, 0.3)
    before = device.quad.latest_sensors(0)
    copies = 3
    for _ in range(copies):
        for data, _ in BAD.values():
            for topic in (DAC_TOPIC, COMMAND_TOPIC):
                sender.publish_raw(topic, data)
            device.drive(2.0, 0.004)  # the target keeps driving meanwhile
    device.drive(2.0, 0.3)
    after = device.quad.latest_sensors(0)
    assert device.link.wait_for_node(DEVICE_NODE, DEADLINE_S)  # it still answers pings
    # STOP from the sender, at its raw messages' priority: it arrives after all of them
    stop = Message(Command(CommandCode.STOP), SENDER, 0, 0, time.monotonic_ns())
    sender.publish_raw(COMMAND_TOPIC, encode(stop))
    device.proc.wait(DEADLINE_S)
    sender.close()
    # the loop went on: new samples every period, and the motor kept turning at 2 V
    assert after.tick - before.tick > 400
    assert after.body.counts[0] > before.body.counts[0] + 100
    summary = device.stop()
    assert summary is not None and device.proc.returncode == 0
    want = expected_counts(BAD, copies)
    for topic in (DAC_TOPIC, COMMAND_TOPIC):
        got = received(summary, topic)
        counted = {**got["errors"], "wrong_kind": got["wrong_kind"]}
        assert {k: counted.get(k, 0) for k in want} == want, topic
    assert list(received(summary, DAC_TOPIC)["streams"]) == ["1"]  # only the target's frames
    assert summary["bad_frames"] == 0 and summary["watchdog_trips"] == 0
    record("bad input", "malformed messages into a running device node",
           expected="each counted under its reason; loop unharmed",
           detection=f"{sum(want.values())} of {sum(want.values())} counted per topic",
           data_lost="none (the node's count stream went on)",
           state="running, motor follows the valid frames", n=copies * len(BAD))


def test_bad_messages_into_the_target_side_sensor_inbox_are_counted(device, record):
    sender = device.link  # its own subscribers get what it publishes
    topic = sensors_topic(0)
    inbox = device.quad._served[0].sensors
    for data, _ in BAD.values():
        sender.publish_raw(topic, data)
    want = expected_counts(BAD, 1)

    def counted():  # a polled inbox (a free device's stream) counts what a read takes in
        inbox.latest()
        return {k: {**inbox.errors, "wrong_kind": inbox.snapshot()["wrong_kind"]}.get(k, 0)
                for k in want}

    assert inbox.polled
    assert wait_for(lambda: counted() == want)
    for _ in range(50):  # reads go on, fresh every time: the device's samples still flow
        device.dac.write(1.0, 0)
        device.quad.read_counts(0)
        time.sleep(2e-3)
    assert device.quad.stale_channels == ()
    assert inbox.stats(SENDER) is None
    record("bad input", "malformed messages into the target's sensor inbox",
           expected="counted; reads go on", detection=f"{sum(want.values())} counted",
           data_lost="none", state="running", n=len(BAD))


def test_a_flood_of_garbage_does_not_stall_the_device_loop(device, record):
    # the flood goes to the command inbox: its topic waits for room (the DAC topic drops under
    # congestion, by design, so what arrives there cannot be counted against what was sent)
    sender = device.link
    n = 5000
    device.drive(2.0, 0.2)
    before = device.quad.latest_sensors(0)
    t0 = time.monotonic()
    bad = BAD["bad crc"][0]
    for i in range(n):
        sender.publish_raw(COMMAND_TOPIC, bad)
        if i % 50 == 0:
            device.drive(2.0, 0.002, read=False)  # the node's own ticks are the measure
    device.drive(2.0, 0.2)  # and then reads are fresh again (a stale stream would raise)
    wall = time.monotonic() - t0
    after = device.quad.latest_sensors(0)
    summary = device.stop()  # STOP on the same topic: it arrives after the flood
    assert received(summary, COMMAND_TOPIC)["errors"]["crc_mismatch"] == n
    ticks = after.tick - before.tick  # the node's own 1 kHz periods over the flood
    assert ticks > 0.25 * (wall + 0.2) * 1e3  # alive and mostly on time (a shared machine)
    assert summary["watchdog_trips"] == 0
    record("load", f"flood of {n} corrupt messages into a running device node",
           expected="all counted; the node's 1 kHz loop keeps up",
           detection=f"{n} of {n} counted in {wall:.2f} s",
           data_lost=f"node periods skipped: {summary['loop']['skipped']}",
           state=f"running; {ticks} periods in {wall + 0.2:.2f} s", n=n)
