"""`brahma device` as a real separate process on a loopback port, driven from this process through
a Link and the device boards, as a target would: speed and direction at constant voltage, the
stop at 0 V, the device's own watchdog, a killed node seen as a stale stream, and lockstep mode
(one reply per frame, tick for tick, identical to the same model stepped here)."""

import json
import math
import signal
import sys
import time

import pytest
from helpers.device_process import DeviceNodeProcess
from helpers.device_replay import replies_for

from brahma.hil.device_board import DeviceCode, StaleStreamError, sensors_topic
from brahma.host import cli
from brahma.io.codes import volts_to_code
from brahma.io.sim import bench_motor as dm
from brahma.wire.link import Link, free_local_port
from brahma.wire.schema import FLAG_SIMULATED, NodeState, SensorsIn

DEADLINE_S = 20.0
PERIOD_S = 1e-3
COUNTS_PER_RAD = 2000 / (2 * math.pi)


class Device(DeviceNodeProcess):
    """A `brahma device` process and this side's link and boards."""

    def __init__(self, rig, *args, mode="free", node_id=11):
        port = free_local_port()
        super().__init__(
            Link.open(1, rig=rig, listen=[f"tcp/127.0.0.1:{port}"]),
            [sys.executable, "-m", "brahma.host.cli", "device", "--node-id", str(node_id),
             "--connect", f"tcp/127.0.0.1:{port}", "--rig", rig, "--channel", "0",
             "--mode", mode, "--idle-timeout-s", "60", *args],
            {"mode": mode, "activate_timeout_s": DEADLINE_S})

    def stop(self):
        """STOP command; the node's JSON summary (None if it was killed)."""
        out = self.stop_process(DEADLINE_S)
        return json.loads(out) if out else None


def drive(dev, volts, seconds, period_s=2e-3):
    """Write `volts` every period for `seconds`, as a target loop would."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        dev.dac.write(volts, 0)
        time.sleep(period_s)


def device_speed(dev, volts, seconds=0.15):
    """Counts per second of the device's own clock (its ticks are its periods)."""
    drive(dev, volts, 0.3)  # accelerate
    a = dev.quad.latest_sensors(0)
    drive(dev, volts, seconds)
    b = dev.quad.latest_sensors(0)
    return (b.body.counts[0] - a.body.counts[0]) / ((b.tick - a.tick) * PERIOD_S)


def unchanged(dev, ticks, code=None):
    """Whether the device's count stays the same over `ticks` of its own periods, reading (and
    writing `code` if given) every 2 ms meanwhile."""
    first = dev.quad.latest_sensors(0)
    while (last := dev.quad.latest_sensors(0)).tick - first.tick < ticks:
        if code is not None:
            dev.dac.write_codes(code, 0)
        dev.quad.read_counts(0)
        time.sleep(2e-3)
    return last.body.counts == first.body.counts


def comes_to_rest(dev, ticks=100, code=None):
    """Whether the count stays unchanged over `ticks` device periods within the deadline."""
    end = time.monotonic() + DEADLINE_S
    while time.monotonic() < end:
        if unchanged(dev, ticks, code):
            return True
    return False


@pytest.fixture(scope="module")
def free_device():
    dev = Device("proc-free", "--watchdog-s", "0.5", "--seed", "3")
    dev.activate()
    yield dev
    summary = dev.stop()
    assert summary["mode"] == "free" and summary["ticks"] > 0


def test_constant_voltage_turns_the_motor_in_its_direction_at_about_the_no_load_speed(
        free_device):
    nominal = dm.build_named("nominal")[0].nominal
    for volts in (3.0, -3.0):
        expected = dm.steady_speed(nominal, volts) * COUNTS_PER_RAD
        speed = device_speed(free_device, volts)
        assert math.copysign(1, speed) == math.copysign(1, volts)
        assert 0.6 < speed / expected < 1.4


def test_zero_volts_stops_the_motor_while_the_amplifier_stays_enabled(free_device):
    drive(free_device, 3.0, 0.2)
    assert not unchanged(free_device, 20, code=int(volts_to_code(3.0)))
    assert comes_to_rest(free_device, 100, code=2048)  # exactly 0 V, written every period
    assert free_device.quad.heartbeat(0).body.state == NodeState.RUNNING  # enabled


def test_the_device_watchdog_zeroes_the_voltage_when_frames_stop(free_device):
    free_device.quad.statuses(0)
    drive(free_device, 3.0, 0.3)
    moving = free_device.quad.latest_sensors(0)
    time.sleep(0.05)
    assert free_device.quad.latest_sensors(0).body.counts[0] > moving.body.counts[0]
    end = time.monotonic() + DEADLINE_S  # no more writes from here
    codes = []
    while DeviceCode.WATCHDOG not in codes and time.monotonic() < end:
        codes += [m.body.code for m in free_device.quad.statuses(0)]
        free_device.quad.read_counts(0)
        time.sleep(0.01)
    assert DeviceCode.WATCHDOG in codes
    assert comes_to_rest(free_device, 100)
    assert free_device.quad.heartbeat(0).body.state == NodeState.READY
    drive(free_device, 3.0, 0.1)  # frames again: it resumes
    assert DeviceCode.RESUMED in [m.body.code for m in free_device.quad.statuses(0)]


def test_a_killed_device_node_is_reported_as_a_stale_stream():
    dev = Device("proc-kill")
    try:
        dev.quad.configure({"stale_after": 10, "activate_timeout_s": DEADLINE_S})
        dev.activate()
        drive(dev, 2.0, 0.1)
        for _ in range(20):
            dev.quad.read_counts(0)
            time.sleep(2e-3)
        dev.proc.send_signal(signal.SIGKILL)
        dev.proc.wait(DEADLINE_S)
        with pytest.raises(StaleStreamError, match="stale counts on channel"):
            for _ in range(100):
                dev.dac.write(2.0, 0)
                dev.quad.read_counts(0)
                time.sleep(2e-3)
        assert dev.quad.stale_channels == (0,)
    finally:
        assert dev.stop() is None


def test_lockstep_answers_each_frame_once_with_its_tick_and_matches_the_model_stepped_here():
    seed, n = 5, 200
    dev = Device("proc-lock", "--seed", str(seed), mode="lockstep")
    try:
        replies = dev.link.subscribe(sensors_topic(0), SensorsIn, queue_size=4 * n)
        dev.quad.configure({"mode": "lockstep", "sync_timeout_s": 2.0,
                            "activate_timeout_s": DEADLINE_S})
        dev.activate()
        codes = [int(volts_to_code(4.0 * math.sin(2 * math.pi * k / n))) for k in range(n)]
        read = []
        for c in codes:
            dev.dac.write_codes(c, 0)
            read.append(int(dev.quad.read_counts(0)[0]))
        time.sleep(0.2)
        got = [m for m in replies.drain() if m.tick >= 0]
    finally:
        summary = dev.stop()
    assert [m.tick for m in got] == list(range(n))
    assert all(m.flags & FLAG_SIMULATED and m.node_id == 11 for m in got)
    assert summary["frames"] == n and summary["ticks"] == n
    model, noise = dm.build_named("bench-1", seed=seed)
    expected = replies_for(model, dm.initial_state(model, noise), codes, PERIOD_S)
    assert [(m.body.counts[0], m.body.adc_codes[0]) for m in got] == expected
    assert read == [c for c, _ in expected]  # activation zeroed the counter at count 0
    assert max(read) > 1000 and min(read) < max(read)  # it moved, both ways


@pytest.mark.parametrize("args, words", [
    (["--channel", "16"], "channel"),
    (["--mode", "sometimes"], "mode"),
    (["--unit", "bench-9"], "unknown device unit"),
    (["--load", "spring"], "unknown load"),
    (["--period-s", "0"], "period_s"),
    # several channels: per-channel options once (for all) or once per --channel
    (["--channel", "0", "--channel", "1", "--joint", "theta3", "--joint", "theta4", "--joint",
      "theta5"], "--joint given 3 times (['theta3', 'theta4', 'theta5']) for 2 --channel"),
    (["--channel", "2", "--channel", "3", "--channel", "4", "--seed", "1", "--seed", "2"],
     "--seed given 2 times ([1, 2]) for 3 --channel values [2, 3, 4]"),
    (["--substep-s", "1e-4", "--substep-s", "5e-5"], "--substep-s given 2 times"),
    (["--channel", "1", "--channel", "1"], "channel(s) [1] given twice"),
    (["--channel", "0", "--channel", "16"], "channel 16"),
    (["--channel", "0", "--channel", "1", "--joint", "theta3", "--joint", "theta9"],
     "channel 1: finger load"),
])
def test_bad_device_options_are_refused_without_a_traceback(args, words, capsys):
    port = free_local_port()
    code = cli.main(["device", "--node-id", "3", "--listen", f"tcp/127.0.0.1:{port}", *args])
    err = capsys.readouterr().err
    assert code == 2 and words in err and "Traceback" not in err


def test_a_device_needs_an_endpoint(capsys):
    assert cli.main(["device", "--node-id", "3"]) == 2
    assert "at least one endpoint in listen or connect" in capsys.readouterr().err


def test_one_process_serves_several_channels_each_with_its_own_options_in_order():
    """`--channel` repeated with --joint/--seed/--substep-s in the same order (--finger once,
    for every channel): in lockstep, each channel's counts are those of the model built here
    from its own options, and all come from the one node id."""
    port = free_local_port()
    rig, n = "proc-multi", 100
    link = Link.open(1, rig=rig, listen=[f"tcp/127.0.0.1:{port}"])
    axes = {1: ("theta3", 7, 1e-4), 3: ("theta6", 8, 5e-5)}
    args = [a for k, (joint, seed, h) in axes.items()
            for a in ("--channel", str(k), "--joint", joint, "--seed", str(seed),
                      "--substep-s", str(h))]
    dev = DeviceNodeProcess(
        link, [sys.executable, "-m", "brahma.host.cli", "device", "--node-id", "16",
               "--connect", f"tcp/127.0.0.1:{port}", "--rig", rig, "--mode", "lockstep",
               "--finger", "IV", "--idle-timeout-s", "60", *args],
        {"mode": "lockstep", "channels": tuple(axes), "sync_timeout_s": 2.0,
         "activate_timeout_s": DEADLINE_S})
    try:
        replies = {k: link.subscribe(sensors_topic(k), SensorsIn, queue_size=4 * n)
                   for k in axes}
        dev.activate()
        codes = [(int(volts_to_code(3.0 * math.sin(2 * math.pi * i / n))),
                  int(volts_to_code(-2.0 * math.sin(2 * math.pi * i / n)))) for i in range(n)]
        for c in codes:
            dev.dac.write_codes(list(c), list(axes))
            dev.quad.read_counts(list(axes))
        time.sleep(0.2)
        got = {k: [m for m in replies[k].drain() if m.tick >= 0] for k in axes}
    finally:
        out = dev.stop_process(DEADLINE_S)
    summary = json.loads(out)
    assert [c["channel"] for c in summary["channels"]] == [1, 3]
    assert [c["load"] for c in summary["channels"]] == ["IV_theta3", "IV_theta6"]
    assert summary["frames"] == n and "channel" not in summary
    for i, (k, (joint, seed, h)) in enumerate(axes.items()):
        assert [m.tick for m in got[k]] == list(range(n))
        assert {m.node_id for m in got[k]} == {16}
        model, noise = dm.build_named("bench-1", seed=seed, joint=joint, substep_s=h)
        expected = replies_for(model, dm.initial_state(model, noise), [c[i] for c in codes],
                               PERIOD_S)
        assert [(m.body.counts[0], m.body.adc_codes[0]) for m in got[k]] == expected, k
