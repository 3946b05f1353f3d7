"""The target-side device boards (brahma.hil.device_board) against a device node running in a
thread of this process, over a real loopback link: configuration checks, activation, counts,
the safe state, stale-stream detection and recovery. (test_device_process.py runs the node as
a separate process.)"""

import contextlib
import threading
import time

import pytest

from brahma.hil.device_board import (
    COMMAND_TOPIC,
    DeviceCode,
    DeviceDac,
    DeviceLinkError,
    DeviceQuadrature,
    StaleStreamError,
)
from brahma.hil.nodes.device import DeviceNode, NodeConfig
from brahma.io import DacBoard, DriverConfigError, LifecycleState, QuadratureBoard
from brahma.io.sim import bench_motor as dm
from brahma.wire.link import Link, free_local_port
from brahma.wire.schema import Command, CommandCode, NodeState

DEADLINE_S = 10.0
PERIOD_S = 1e-3


class NodeThread:
    """A device node in a thread; `stop` ends its loop, `start` runs it again (same state)."""

    def __init__(self, node):
        self.node = node
        self._stop = threading.Event()
        self._thread = None

    def start(self):
        self._stop.clear()
        self._thread = threading.Thread(target=self.node.run, args=(self._stop,), daemon=True)
        self._thread.start()

    def stop(self):
        self._stop.set()
        self._thread.join(5)
        assert not self._thread.is_alive()


@contextlib.contextmanager
def make_rig(channel=0):
    """A device node on `channel` in a thread, and the target's link and boards."""
    port = free_local_port()
    model, seed = dm.build_named("bench-1", seed=1)
    device_link = Link.open(11, rig="board", listen=[f"tcp/127.0.0.1:{port}"])
    node = NodeThread(DeviceNode(model, dm.initial_state(model, seed),
                                 NodeConfig(11, channel, rig="board", period_s=PERIOD_S,
                                            listen=(f"tcp/127.0.0.1:{port}",)),
                                 link=device_link))
    node.start()
    target = Link.open(1, rig="board", connect=[f"tcp/127.0.0.1:{port}"])
    dac, quad = DeviceDac(target), DeviceQuadrature(target)
    try:
        yield node, target, dac, quad
    finally:
        for board in (quad, dac):
            board.release()
        node.stop()
        target.close()
        device_link.close()


@pytest.fixture
def rig():
    with make_rig() as r:
        yield r


def paced_reads(quad, n, period_s=2 * PERIOD_S):
    out = []
    for _ in range(n):
        out.append(int(quad.read_counts(0)[0]))
        time.sleep(period_s)
    return out


def test_the_device_boards_are_ordinary_boards():
    assert issubclass(DeviceDac, DacBoard) and issubclass(DeviceQuadrature, QuadratureBoard)
    assert DeviceDac.n_channels == 16 and DeviceQuadrature.n_channels == 4


@pytest.mark.parametrize("params, words", [
    ({"index_mode": "latch"}, "no index pulses"),
    ({"channels": (0, 0)}, "channels"),
    ({"channels": (4,)}, "channels"),
    ({"channels": {0: 16}}, "channels"),
    ({"channels": {0: 3, 1: 3}}, "channels"),
    ({"channels": "0"}, "channels"),
    ({"channels": ()}, "channels"),
    ({"mode": "async"}, "mode"),
    ({"mode": "lockstep"}, "paired DeviceDac"),
    ({"stale_after": 0}, "stale_after"),
    ({"sync_timeout_s": -1}, "sync_timeout_s"),
])
def test_bad_configuration_is_refused(params, words):
    with Link.open(1, listen=[f"tcp/127.0.0.1:{free_local_port()}"]) as link:
        with pytest.raises(DriverConfigError, match=words):
            DeviceQuadrature(link).configure(params)


def test_activation_without_a_device_fails_clearly_and_stays_configured():
    with Link.open(1, rig="lonely", listen=[f"tcp/127.0.0.1:{free_local_port()}"]) as link:
        quad = DeviceQuadrature(link)
        quad.configure({"activate_timeout_s": 0.2, "channels": (2,)})
        with pytest.raises(DeviceLinkError, match=r"channel\(s\) 2 .*brahma device"):
            quad.activate()
        assert quad.state is LifecycleState.CONFIGURED


def test_counts_start_at_zero_follow_the_voltage_and_unserved_channels_read_zero(rig):
    _, _, dac, quad = rig
    dac.configure()
    quad.configure()
    dac.activate()
    quad.activate()
    assert paced_reads(quad, 5) == [0] * 5  # amplifier disabled before the first frame
    for _ in range(100):
        dac.write(2.0, 0)
        time.sleep(2 * PERIOD_S)
    up = int(quad.read_counts(0)[0])
    assert up > 100
    assert quad.read_counts([1, 2, 3]).tolist() == [0, 0, 0]
    for _ in range(100):
        dac.write(-2.0, 0)
        time.sleep(2 * PERIOD_S)
    assert int(quad.read_counts(0)[0]) < up
    sample = quad.latest_sensors(0)
    assert sample.node_id == 11 and len(sample.body.adc_codes) == 1
    assert quad.heartbeat(0) is not None


def test_deactivating_the_dac_publishes_the_safe_state(rig):
    node, _, dac, _ = rig
    dac.configure()
    dac.activate()
    until = time.monotonic() + DEADLINE_S
    while node.node.state.dac_volts < 1.0 and time.monotonic() < until:
        dac.write(3.0, 0)
        time.sleep(2 * PERIOD_S)
    assert node.node.state.dac_volts > 1.0
    dac.deactivate()
    until = time.monotonic() + DEADLINE_S
    while node.node.state.dac_volts != 0.0 and time.monotonic() < until:
        time.sleep(2 * PERIOD_S)
    assert node.node.state.dac_volts == 0.0 and dac.output_codes().tolist() == [2048] * 16


def test_a_stopped_device_makes_the_stream_stale_and_a_restarted_one_clears_it(rig):
    node, _, _, quad = rig
    quad.configure({"stale_after": 5})
    quad.activate()
    paced_reads(quad, 5)  # samples flowing: no error
    assert quad.stale_channels == ()
    node.stop()
    time.sleep(0.05)
    paced_reads(quad, 1)  # drains what was still in flight
    with pytest.raises(StaleStreamError, match=r"channel\(s\) 0"):
        paced_reads(quad, 10)
    assert quad.stale_channels == (0,) and "stale" in quad.last_fault
    assert quad.state is LifecycleState.ACTIVE  # the target decides what to do
    node.start()
    until = time.monotonic() + DEADLINE_S
    while time.monotonic() < until:
        try:
            paced_reads(quad, 1)
            break
        except StaleStreamError:
            pass
    assert quad.stale_channels == ()


def test_with_stale_after_s_a_burst_of_reads_is_not_stale_but_a_dead_device_is(rig):
    # a late target catches up with reads faster than the device sends: those reads find no
    # new sample but are not a dead stream; a target late on every tick, reading slowly, still
    # finds a dead device (the wall time counts as well as the reads)
    node, _, _, quad = rig
    quad.configure({"stale_after": 5, "stale_after_s": 0.05})
    quad.activate()
    paced_reads(quad, 3)
    for _ in range(200):  # back to back: far more than 5 reads within one device period
        quad.read_counts(0)
    assert quad.stale_channels == ()
    node.stop()
    time.sleep(0.01)
    paced_reads(quad, 1)  # what was still in flight
    start = time.monotonic()
    with pytest.raises(StaleStreamError, match=r"5 reads and 50 ms"):
        while time.monotonic() - start < DEADLINE_S:
            quad.read_counts(0)
            time.sleep(0.01)  # a read every 10 ms: the 5 reads come before the 50 ms
    assert time.monotonic() - start >= 0.05 - 0.011  # not before the wall-time limit


def move_and_stop(node, dac, volts=2.0, writes=50):
    """Drive the motor, then deactivate the DAC (0 V) and wait until friction holds it."""
    dac.activate()
    for _ in range(writes):
        dac.write(volts, 0)
        time.sleep(2 * PERIOD_S)
    dac.deactivate()
    until = time.monotonic() + DEADLINE_S
    while not (node.node.state.stuck and node.node.state.dac_volts == 0.0) \
            and time.monotonic() < until:
        time.sleep(0.01)
    time.sleep(0.01)


def test_activation_and_reset_counts_zero_a_served_channel(rig):
    node, _, dac, quad = rig
    dac.configure()
    quad.configure()
    quad.activate()
    move_and_stop(node, dac)
    assert int(quad.read_counts(0)[0]) > 50
    quad.deactivate()
    quad.activate()
    assert paced_reads(quad, 3) == [0, 0, 0]
    move_and_stop(node, dac, volts=-2.0)
    assert int(quad.read_counts(0)[0]) < -50
    quad.reset_counts(0)
    assert paced_reads(quad, 3) == [0, 0, 0]


def test_a_device_on_another_dac_channel_is_counted_on_the_mapped_counter_channel():
    with make_rig(channel=6) as (_, _, dac, quad):
        dac.configure()
        quad.configure({"channels": {2: 6}})
        dac.activate()
        quad.activate()
        for _ in range(60):
            dac.write([0.0, 2.0], [0, 6])
            time.sleep(2 * PERIOD_S)
        counts = quad.read_counts().tolist()
        assert counts[2] > 50 and counts[0] == counts[1] == counts[3] == 0
        assert quad.latest_sensors(2).node_id == 11


def test_estop_holds_the_motor_against_frames_until_reset_puts_it_back_at_count_zero(rig):
    node, target, dac, quad = rig
    dac.configure()
    quad.configure()
    dac.activate()
    quad.activate()
    for _ in range(50):
        dac.write(2.0, 0)
        time.sleep(2 * PERIOD_S)
    target.publish(COMMAND_TOPIC, Command(CommandCode.ESTOP, target_node=11), tick=0)
    until = time.monotonic() + DEADLINE_S
    while quad.heartbeat(0).body.state != NodeState.ESTOP and time.monotonic() < until:
        dac.write(2.0, 0)
        time.sleep(2 * PERIOD_S)
    assert quad.heartbeat(0).body.state == NodeState.ESTOP
    assert DeviceCode.ESTOP in [m.body.code for m in quad.statuses(0)]
    for _ in range(100):  # frames keep coming: the amplifier stays off
        dac.write(2.0, 0)
        time.sleep(2 * PERIOD_S)
    assert not node.node.state.enabled and node.node.state.omega_m == 0.0
    assert int(quad.read_counts(0)[0]) > 50
    target.publish(COMMAND_TOPIC, Command(CommandCode.RESET), tick=0)  # broadcast
    until = time.monotonic() + DEADLINE_S
    reset = []
    while not reset and time.monotonic() < until:
        reset = [m for m in quad.statuses(0) if m.body.code == DeviceCode.RESET]
        time.sleep(2 * PERIOD_S)
    while quad.latest_sensors(0).tick <= reset[0].tick and time.monotonic() < until:
        time.sleep(2 * PERIOD_S)  # samples after the reset have later ticks
    assert paced_reads(quad, 3) == [0, 0, 0]
    dac.write(2.0, 0)  # and it runs again
    for _ in range(50):
        dac.write(2.0, 0)
        time.sleep(2 * PERIOD_S)
    assert int(quad.read_counts(0)[0]) > 50
