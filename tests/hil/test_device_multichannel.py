"""A device node serving several channels (a multi-axis drive: one loop, one clock, one link,
one node id), in a thread of this process over a real loopback link, driven through the
target's device boards: each channel's own motor, tick for tick, in lockstep; per-channel
topics with the node's id; the shared watchdog, E-stop, reset and model fault; frames without
a channel's code. (test_device_process.py runs `brahma device` with several --channel as a
separate process.)"""

from __future__ import annotations

import contextlib
import math
import threading
import time

import pytest
from helpers.device_replay import replies_for

from brahma.blocks.bench_motor import BenchMotorBlock
from brahma.errors import ConfigError
from brahma.hil.device_board import (
    COMMAND_TOPIC,
    DAC_TOPIC,
    DeviceCode,
    DeviceDac,
    DeviceQuadrature,
    sensors_topic,
)
from brahma.hil.nodes.device import DeviceNode, NodeConfig
from brahma.io.codes import volts_to_code
from brahma.io.sim import bench_motor as dm
from brahma.wire.link import Link, free_local_port
from brahma.wire.schema import Command, CommandCode, DacOut, NodeState, SensorsIn

DEADLINE_S = 10.0
PERIOD_S = 1e-3
NODE_ID = 16
# channel -> (joint of finger IV, seed, substep): four different motors, as the prototyping
# rig's drive (the distal joint's light link needs the finer substep)
AXES = {0: ("theta3", 10, 1e-4), 1: ("theta4", 11, 1e-4), 2: ("theta5", 12, 1e-4),
        3: ("theta6", 13, 5e-5)}


def motors(channels):
    """A model and an initial state per channel, as `brahma device` builds them."""
    out = []
    for k in channels:
        joint, seed, h = AXES[k]
        model, noise = dm.build_named("bench-1", seed=seed, joint=joint, substep_s=h)
        out.append((model, dm.initial_state(model, noise)))
    return out


@contextlib.contextmanager
def drive_node(channels, mode="free", **config):
    """A node serving `channels` in a thread (on the link it opens, as `brahma device` does),
    and the target's link and device boards (the counter's channel k served by device channel
    k), activated."""
    port = free_local_port()
    rig = f"multi-{mode}"
    built = motors(channels)
    node = DeviceNode([m for m, _ in built], [s for _, s in built],
                      NodeConfig(NODE_ID, tuple(channels), rig=rig, mode=mode,
                                 period_s=PERIOD_S, idle_timeout_s=60,
                                 listen=(f"tcp/127.0.0.1:{port}",), **config))
    stop = threading.Event()
    thread = threading.Thread(target=node.run, args=(stop,), daemon=True)
    thread.start()
    target = Link.open(1, rig=rig, connect=[f"tcp/127.0.0.1:{port}"])
    dac = DeviceDac(target)
    quad = DeviceQuadrature(target, dac)
    try:
        dac.configure()
        quad.configure({"channels": tuple(channels), "mode": mode, "sync_timeout_s": 2.0,
                        "activate_timeout_s": DEADLINE_S})
        dac.activate()
        quad.activate()
        yield node, target, dac, quad
    finally:
        for board in (quad, dac):
            board.release()
        stop.set()
        thread.join(5)
        assert not thread.is_alive()
        target.close()
        node.close()


def until(condition, step=None):
    """Call `step` every 2 ms until `condition()` holds or the deadline passes."""
    end = time.monotonic() + DEADLINE_S
    while not condition() and time.monotonic() < end:
        if step is not None:
            step()
        time.sleep(2e-3)
    return condition()


def beat(quad, k):
    """The state in channel k's newest heartbeat (None before the first)."""
    m = quad.heartbeat(k)
    return None if m is None else m.body.state


def codes_at(k, n, channels):
    """A different voltage course per channel: sines of different amplitude and phase."""
    return [int(volts_to_code((2.0 + i) * math.sin(2 * math.pi * k / n + i)))
            for i, _ in enumerate(channels)]


def test_lockstep_each_channel_is_its_own_motor_tick_for_tick():
    channels, n = (0, 1, 2, 3), 150
    with drive_node(channels, mode="lockstep") as (node, target, dac, quad):
        replies = {k: target.subscribe(sensors_topic(k), SensorsIn, queue_size=4 * n)
                   for k in channels}
        frames = [codes_at(k, n, channels) for k in range(n)]
        read = []
        for codes in frames:
            dac.write_codes(codes, list(channels))
            read.append([int(c) for c in quad.read_counts(list(channels))])
        assert until(lambda: all(replies[k].latest() is not None
                                 and replies[k].latest().tick == n - 1 for k in channels))
        got = {k: [m for m in replies[k].drain() if m.tick >= 0] for k in channels}
        summary = node.summary()
    # one reply set per frame: every channel answers every frame with its tick, from node 16
    for k in channels:
        assert [m.tick for m in got[k]] == list(range(n))
        assert {m.node_id for m in got[k]} == {NODE_ID}
    assert summary["frames"] == summary["ticks"] == n and summary["node_id"] == NODE_ID
    assert [c["channel"] for c in summary["channels"]] == list(channels)
    assert [c["load"] for c in summary["channels"]] == [f"IV_{AXES[k][0]}" for k in channels]
    assert "state" not in summary  # per channel only, in "channels"
    # each channel is its own model (unit draw, noise, load, substep) driven by its own code
    for i, (k, (model, state)) in enumerate(zip(channels, motors(channels), strict=True)):
        expected = replies_for(model, state, [codes[i] for codes in frames], PERIOD_S)
        assert [(m.body.counts[0], m.body.adc_codes[0]) for m in got[k]] == expected, k
        assert [r[i] for r in read] == [c for c, _ in expected]
    finals = [r[-1] for r in zip(*read, strict=True)]
    assert len(set(finals)) == len(channels)  # four different motions


def test_the_node_steps_its_motors_as_one_block_once_per_frame():
    channels, n = (0, 2), 20
    with drive_node(channels, mode="lockstep") as (node, _, dac, quad):
        motor = node.motor
        assert isinstance(motor, BenchMotorBlock)
        assert motor.models == tuple(a.model for a in node.axes)
        calls = []
        latch, advance = motor.latch_codes, motor.advance
        motor.latch_codes = lambda states, codes: (calls.append(list(codes)),
                                                   latch(states, codes))
        motor.advance = lambda ctx, states: (calls.append(ctx.dt), advance(ctx, states))
        for k in range(n):
            dac.write_codes(codes_at(k, n, channels), list(channels))
            quad.read_counts(list(channels))
        assert node.counts["ticks"] == n
    # per frame: its codes latched, then one period (the boards' release adds a 0 V frame)
    expected = [x for k in range(n) for x in (codes_at(k, n, channels), PERIOD_S)]
    assert calls[:2 * n] == expected
    assert calls[2 * n:] in ([], [[2048, 2048], PERIOD_S])


def test_a_channel_among_four_is_the_same_motor_as_a_node_of_that_channel_alone():
    """Channel 2 served alone or with three other channels driven differently: the same counts,
    frame by frame (the channels do not leak into each other)."""
    n = 60
    alone = [codes_at(k, n, (2,))[0] for k in range(n)]
    runs = []
    for channels in ((2,), (0, 1, 2, 3)):
        with drive_node(channels, mode="lockstep") as (_, _, dac, quad):
            counts = []
            for k in range(n):
                codes = codes_at(k, n, channels)
                codes[channels.index(2)] = alone[k]
                dac.write_codes(codes, list(channels))
                counts.append(int(quad.read_counts(list(channels))[channels.index(2)]))
            runs.append(counts)
    assert max(map(abs, runs[0])) > 50  # it moved
    assert runs[1] == runs[0]


class Reports:
    """Every status each channel reported from now on (drained from the counter board by
    `collect`)."""

    def __init__(self, quad, channels):
        self.quad, self.channels = quad, list(channels)
        for k in channels:
            quad.statuses(k)
        self.got = {k: [] for k in channels}

    def collect(self):
        for k in self.channels:
            self.got[k] += self.quad.statuses(k)

    def codes(self, k):
        return [m.body.code for m in self.got[k]]

    def wait_on_every_channel(self, code, step=None):
        """Until every channel reported `code`; `step` (if given) before each collect."""

        def once():
            if step is not None:
                step()
            self.collect()

        return until(lambda: all(code in self.codes(k) for k in self.channels), once)


def test_the_watchdog_disables_every_channel_once_and_frames_resume_them():
    channels = (0, 1)
    with drive_node(channels, watchdog_s=0.5) as (node, _, dac, quad):

        def write():
            dac.write([3.0, -3.0], list(channels))
            quad.read_counts(list(channels))

        assert until(lambda: all(a.state.enabled for a in node.axes), write)
        for _ in range(100):
            write()
            time.sleep(2e-3)
        moved = quad.read_counts(list(channels)).tolist()
        assert moved[0] > 50 and moved[1] < -50  # each channel its own code
        before = node.counts["watchdog_trips"]  # (a loaded machine may have tripped it)
        reports = Reports(quad, channels)
        # no more frames from here
        assert reports.wait_on_every_channel(DeviceCode.WATCHDOG)
        assert not any(a.state.enabled for a in node.axes)
        trips = node.counts["watchdog_trips"] - before  # no frames: no trip after the first
        assert trips >= 1
        for k in channels:  # one watchdog for the node, reported on every channel
            assert reports.codes(k).count(DeviceCode.WATCHDOG) == trips
        assert until(lambda: all(beat(quad, k) == NodeState.READY
                                 for k in channels), reports.collect)
        # frames again: every channel resumes
        assert reports.wait_on_every_channel(DeviceCode.RESUMED, write)
        assert all(a.state.enabled for a in node.axes)


def test_estop_holds_every_channel_until_reset_puts_each_back_at_count_zero():
    channels = (0, 1, 2)
    with drive_node(channels) as (node, target, dac, quad):

        def write():
            dac.write([2.0, 2.0, -2.0], list(channels))
            quad.read_counts(list(channels))

        for _ in range(60):
            write()
            time.sleep(2e-3)
        reports = Reports(quad, channels)
        target.publish(COMMAND_TOPIC, Command(CommandCode.ESTOP, target_node=NODE_ID), tick=0)
        assert reports.wait_on_every_channel(DeviceCode.ESTOP, write)
        assert until(lambda: all(beat(quad, k) == NodeState.ESTOP
                                 for k in channels), write)
        for _ in range(50):  # frames keep coming: every amplifier stays off
            write()
            time.sleep(2e-3)
        assert not any(a.state.enabled for a in node.axes)
        assert all(abs(c) > 20 for c in quad.read_counts(list(channels)).tolist())
        target.publish(COMMAND_TOPIC, Command(CommandCode.RESET), tick=0)  # broadcast
        assert reports.wait_on_every_channel(DeviceCode.RESET)
        assert until(lambda: quad.read_counts(list(channels)).tolist() == [0, 0, 0])
        assert until(lambda: all(a.state.enabled for a in node.axes), write)  # runs again


def test_a_model_fault_on_one_channel_disables_every_channel_and_is_reported_on_each():
    channels = (0, 1, 2)
    with drive_node(channels, mode="lockstep") as (node, target, dac, quad):

        def write():
            dac.write([2.0, 2.0, 2.0], list(channels))
            quad.read_counts(list(channels))

        for _ in range(20):
            write()
        assert all(a.state.enabled for a in node.axes)
        reports = Reports(quad, channels)
        node.axes[1].state.omega_m = float("nan")  # between two frames: the node is waiting
        assert reports.wait_on_every_channel(DeviceCode.MODEL_FAULT, write)
        for _ in range(20):
            write()
        assert not any(a.state.enabled for a in node.axes)  # frames do not re-enable them
        reports.collect()
        texts = {k: [m.body.text for m in reports.got[k]
                     if m.body.code == DeviceCode.MODEL_FAULT] for k in channels}
        assert all(len(t) == 1 for t in texts.values()), texts  # reported once on each
        assert texts[1][0].startswith("this channel's")  # naming the channel that faulted
        assert texts[0][0].startswith("channel 1's") and texts[2][0].startswith("channel 1's")
        assert until(lambda: all(beat(quad, k) == NodeState.FAULT
                                 for k in channels))
        s = node.summary()
        assert s["fault_channel"] == 1
        assert [c["model_fault"] for c in s["channels"]] == [False, True, False]
        target.publish(COMMAND_TOPIC, Command(CommandCode.RESET), tick=0)
        assert reports.wait_on_every_channel(DeviceCode.RESET)
        write()
        assert all(a.state.enabled and a.state.finite for a in node.axes)
        assert node.summary()["fault_channel"] is None


def test_a_frame_without_a_channels_code_disables_that_channel_only():
    channels = (0, 3)
    with drive_node(channels, mode="lockstep") as (node, target, dac, quad):
        dac.write([2.0, 2.0], [0, 3])
        quad.read_counts([0, 3])
        assert all(a.state.enabled for a in node.axes)
        reports = Reports(quad, channels)
        target.publish(DAC_TOPIC, DacOut((3000,) * 3), tick=dac.last_tick + 1)  # codes 0..2
        assert until(lambda: DeviceCode.BAD_FRAME in reports.codes(3), reports.collect)
        assert not node.axes[1].state.enabled
        assert node.axes[0].state.enabled and node.axes[0].state.dac_volts > 2.0  # code 3000
        assert node.counts["bad_frames"] == 1
        reports.collect()
        assert reports.codes(3) == [DeviceCode.BAD_FRAME] and reports.codes(0) == []


@pytest.mark.parametrize("channels, n_models, words", [
    ((0, 0), 2, r"channel\(s\) \[0\] given twice"),
    ((0, 16), 2, "channel 16"),
    ((), 0, "channels"),
    ((0, 1), 1, r"one DeviceModel per channel \(2\), got 1"),
])
def test_bad_channel_sets_are_refused(channels, n_models, words):
    model, noise = dm.build_named("bench-1")
    with pytest.raises(ConfigError, match=words):
        config = NodeConfig(1, channels)
        DeviceNode([model] * n_models, [dm.initial_state(model, noise)] * n_models, config,
                   link=None)


def test_a_multi_channel_node_has_no_single_model():
    with drive_node((0, 1), mode="lockstep") as (node, _, _, _):
        assert node.axes[1].channel == 1
        with pytest.raises(AttributeError, match="serves 2 channels"):
            _ = node.state
