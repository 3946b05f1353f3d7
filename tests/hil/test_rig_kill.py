"""Killing any node of a running rig (kill -9 of the real process) never leaves the plant
driven: the controller node -> the target's watchdog holds 0 V from the tick the rule gives;
a device node -> the target sees its stream go stale and goes to the safe state; the target ->
the controller node and the device notice by themselves (0 V, target lost; the device's
amplifier watchdog). Assertions on the logged and tapped outputs, in ticks."""

from __future__ import annotations

import io
import signal
import time

import numpy as np
from helpers.rigs import rig_with_wide_safety

from brahma.hil.launcher import Launcher, LaunchOptions, kill_process, plan_rig
from brahma.hil.rig import load_rig
from brahma.host.client import ExternalModeClient
from brahma.logs import read_log

ZERO = 2048


def launch(rig: str, run_dir, duration_s: float, **options) -> Launcher:
    opts = LaunchOptions(token="kill-test", duration_s=duration_s, headless=True, rt=False,
                         grace_s=1.5, ready_timeout_s=60.0, **options)
    # the monitor's limits wide open: this file tests the watchdog and the stale stream
    launcher = Launcher(plan_rig(rig_with_wide_safety(rig, run_dir), run_dir, opts),
                        out=io.StringIO(),
                        connect=ExternalModeClient.connect)
    launcher.start()
    launcher.connect_client(timeout_s=30.0)  # before the run: the target waits at its gate
    launcher.start_run()
    return launcher


def running_tick(launcher: Launcher, at_least: int, timeout_s: float = 30.0) -> int:
    """Wait until the target's run is past `at_least` ticks; its tick then."""
    client = launcher.connect_client()
    target = launcher.nodes["target"]
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and target.returncode is None:
        try:
            tick = client.status().tick
        except TimeoutError:  # a busy moment of the machine: ask again
            continue
        if tick >= at_least:
            return tick
        time.sleep(0.05)
    raise AssertionError(f"the run did not reach tick {at_least}: target "
                         f"{target.returncode}, {target.stderr_tail()}")


def test_kill_controller_node_target_watchdog_holds_0v(tmp_path):
    rig = load_rig("classical")
    launcher = launch("classical", tmp_path, 1.8, degrade=True)
    try:
        k0 = running_tick(launcher, 600)
        kill_process(launcher.nodes["controller"], signal.SIGKILL)
        outcome = launcher.supervise(deadline_s=60)
    finally:
        launcher.stop()
    assert outcome.exit_codes["controller"] == -signal.SIGKILL
    assert outcome.exit_codes["target"] == 0  # --degrade: the run goes on at 0 V
    log = read_log(tmp_path / "target.mcap")
    events = [e for e in log.timing if e.get("kind") == "event" and e.get("source") == "watchdog"]
    trips = [e for e in events if e["event"] != "heartbeat_lost"]
    last = trips[-1]
    assert last["event"] == "trip", trips[-3:]  # and no resume after it
    # the dead node's heartbeat was found lost too: reported (degrade), after the trip
    lost = [e for e in events if e["event"] == "heartbeat_lost"]
    assert len(lost) <= 1 and all(e["tick"] > last["tick"] for e in lost)
    assert all("reported; the commands still drive" in e["text"] for e in lost)
    W, D = rig.watchdog_periods, rig.controller_divisor
    gap = last["tick"] - last["applied_tick"]
    assert W * D <= gap <= W * D + last["late_ticks"]
    # the command stream was alive shortly before the kill, so the trip is the kill's: within
    # 100 ms of the tick the status reported (a loaded CI machine delayed the last commands by
    # 22 ticks once, so the 8-tick watchdog window itself is too tight a bound here)
    assert last["command_tick"] >= k0 - 100
    s = log.signals
    cmd = s["command_tick"]
    after = cmd.ticks >= last["applied_tick"]
    assert np.all(cmd.values[after, 0] == last["command_tick"])  # no command after it
    volts, codes, hold = s["voltage"], s["dac_code"], s["safe_hold"]
    assert np.abs(volts.values[volts.ticks < last["applied_tick"]]).max() > 0  # it was driven
    assert np.all(volts.values[volts.ticks >= last["tick"]] == 0.0)  # exactly 0 V from there
    assert np.all(codes.values[codes.ticks >= last["tick"]] == ZERO)
    assert np.all(hold.values[hold.ticks >= last["tick"]] == 1.0)
    assert volts.ticks[-1] >= last["tick"] + 100  # ... for the rest of the run
    assert log.complete


def test_kill_device_node_stale_stream_safe_state(tmp_path):
    # degrade, and a stale limit of 200 ms: a loaded machine may starve the device (or the
    # controller) for tens of ms, which must not end the run before the kill; no lag guard:
    # on a machine where the target runs behind real time (CI's did, throughout) the guard
    # would hold 0 V from the first 100 ms of lag on and the device would never move. What is
    # tested here is the device's stale stream; the lag guard has its own tests
    launcher = launch("hybrid", tmp_path, 20.0, degrade=True, stale_after=200, max_lag_s=0.0)
    try:
        k0 = running_tick(launcher, 1500)  # 1 s after the step at 0.5 s: the device has moved
        kill_process(launcher.nodes["device_IV_theta5"], signal.SIGKILL)
        outcome = launcher.supervise(deadline_s=60)
    finally:
        launcher.stop()
    assert outcome.exit_codes["device_IV_theta5"] == -signal.SIGKILL
    assert outcome.exit_codes["target"] == 1  # a fault: the stale stream
    summary = outcome.target_summary
    assert "stale counts on channel(s) 2" in summary["fault"]  # IV_theta5: board 1, channel 2
    assert k0 < summary["ticks"] < 15000  # it stopped soon after the kill, not at the end
    log = read_log(tmp_path / "target.mcap")
    volts, codes = log.signals["voltage"], log.signals["dac_code"]
    end = volts.ticks[-1]  # the safe state's sample
    assert end == summary["ticks"] and np.all(volts.values[-1] == 0.0)
    assert codes.ticks[-1] == end and np.all(codes.values[-1] == ZERO)
    assert np.abs(volts.values[:-1]).max() > 0
    assert outcome.clean["controller"]  # STOPped by the target at the end
    # until the kill the free-running device was in the loop: its counts moved the joint
    j = log.metadata["joints"].index("IV_theta5")
    assert np.abs(log.signals["counts"].values[:, j]).max() > 100
    assert np.abs(log.signals["motor_angle"].values[:, j]).max() > 0.05


def test_kill_target_nodes_notice_and_hold_0v(tmp_path):
    launcher = launch("hybrid", tmp_path, 20.0, degrade=True, stale_after=200)
    try:
        running_tick(launcher, 600)
        launcher.client.close()
        launcher.client = None
        t_kill = time.monotonic()
        kill_process(launcher.nodes["target"], signal.SIGKILL)
        ctl = launcher.nodes["controller"]
        assert ctl.wait(10.0) == 4, ctl.stderr_tail()  # target lost, by itself
        noticed_s = time.monotonic() - t_kill
        outcome = launcher.supervise(deadline_s=60)
    finally:
        launcher.stop()
    assert outcome.exit_codes["target"] == -signal.SIGKILL
    assert noticed_s < 5.0
    ctl_summary = outcome.messages["controller"]
    assert ctl_summary["exit_reason"].startswith("target lost")
    clog = read_log(tmp_path / "controller.mcap")
    codes = clog.signals["dac_code"]
    assert np.all(codes.values[-1] == ZERO)  # its last command: 0 V
    assert np.abs(clog.signals["command"].values[:-1]).max() > 0
    dev = outcome.messages["device_IV_theta5"]
    assert dev["watchdog_trips"] >= 1 and dev["state"]["enabled"] is False  # amplifier off
    tlog = read_log(tmp_path / "target.mcap")  # cut short by the kill, still readable
    assert not tlog.complete and len(tlog.signals["joint_angle"].ticks) > 0

