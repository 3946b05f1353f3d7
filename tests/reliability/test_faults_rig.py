"""Node kills in a running rig (`brahma.hil.launcher`: every node its own process).

Controller node killed with `kill -9` at random moments (3 times here, 100 with the bench's
--full), in one run of the classical rig with the degrade policy, a new controller node started
after each kill. Expected: the target's command watchdog trips at most W * D = 2 controller
periods (8 ticks) of on-time ticks after the last command it applied (or once 4 W D = 32 ms of
real time passed, if the target runs late), drives every output to 0 V and holds them there
until the new node's commands come (RESUMED). Ticks the target ran late (catching up after an
overrun: no command could have come for them) do not count towards the 8; they are reported.

Target paused (SIGSTOP, 0.3 s: a stall of the machine): when it runs again it is 300 ms behind
real time, past the 100 ms max lag: its outputs go to 0 V at the first tick after the stall
("lag") and follow the commands again once it is back within 50 ms ("lag_end"); the run goes on.

Device node killed (hybrid rig, degrade policy so that a late command does not end the run
first) while the run is running: the target's counter read of the device channel finds no new
sample for stale_after (500 here) reads and 500 ms, the run faults and ends with every output at
0 V, after the kill. (At the default 50 reads and 50 ms, gaps in the device stream on a loaded
machine fault the run on their own, and the target then exits before the kill: measured here,
load average 8 on 2 cores, the device node's loop woke up to 280 ms late.)"""

import os
import random
import re
import sys
import time

import numpy as np
import pytest
from helpers.rigs import rig_with_wide_safety
from reliability_rig import EXT_TOKEN

from brahma.hil.launcher import Launcher, LaunchOptions, NodeProcess, plan_rig
from brahma.hil.remote_controller import REMOTE_TAPS
from brahma.host.client import ExternalModeClient
from brahma.logs import read_log
from brahma.wire.faults import kill, paused
from brahma.wire.schema import NodeState

PERIODS, DIVISOR = 2, 4  # the bundled rigs' watchdog_periods, controller divisor
STALE_AFTER = 500  # the device kill's stale_after: reads, and as many ms (module docstring)


def held_values(stream, until, timeout_s=20.0):
    """Wait until `until(value)` holds for the streamed safe_hold tap; its last tick. A failure
    says whether frames came at all, and the target's last status pushed with the stream (a
    target that ended sends none)."""
    seen = {"frames": 0, "last": None}
    tick = first_value(stream, until, timeout_s, seen)
    report = stream.latest_report
    assert tick is not None, (
        f"the safe_hold tap did not get there within {timeout_s} s: {seen['frames']} frame(s) "
        f"came, the last value {seen['last']}; the target's last status: "
        f"{None if report is None else (report.state.name, report.tick, report.text)}")
    return tick


def first_value(stream, until, timeout_s, seen=None):
    """The last tick of the first streamed safe_hold block whose value satisfies `until`, or
    None if none came within `timeout_s`. `seen`: frames and last value counted into it."""
    seen = {"frames": 0, "last": None} if seen is None else seen
    deadline = time.monotonic() + timeout_s
    while (left := deadline - time.monotonic()) > 0:
        frame = stream.get(left)
        if frame is None:
            return None
        seen["frames"] += 1
        for b in frame.blocks:
            if b.name == "safe_hold":
                seen["last"] = float(b.values[-1])
                if until(b.values[-1]):
                    return int(b.ticks[-1])
    return None


def status_of(rig, client, timeout_s: float = 60.0):
    """The target's External Mode status. A request unanswered within its timeout (a busy
    moment of a loaded machine) is asked again; a target that has ended (so that nothing can
    answer) fails the test at once with its own summary."""
    target = rig.nodes[rig.plan.target.name]
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            report = client.status()
        except TimeoutError:
            report = None
        if target.wait(0) is not None:  # ended: its summary is its last line
            target.output()  # read to the end of its stdout
            summary = target.last_message or {}
            pytest.fail(f"the target ended before the kill ({summary.get('status')} at tick "
                        f"{summary.get('ticks')}: {summary.get('fault')})")
        if report is not None:
            return report
        assert time.monotonic() < deadline, "the running target answered no status request"


@pytest.fixture
def classical(tmp_path, request):
    # max_lag_s: the lag guard's limit; a test of something else turns it off (0), so that a
    # target behind real time on a loaded machine (CI's was) does not hold 0 V throughout
    max_lag_s = getattr(request, "param", 0.1)
    plan = plan_rig(rig_with_wide_safety("classical", tmp_path), tmp_path,
                    LaunchOptions(token=EXT_TOKEN, duration_s=600, degrade=True, rt=False,
                                  status_every_s=0, max_lag_s=max_lag_s))
    spawned = []
    try:
        with Launcher(plan, connect=ExternalModeClient.connect) as rig:
            rig.start_run()
            yield plan, rig, spawned
    finally:  # the launcher stopped its own nodes; the controllers started here too
        for node in spawned:
            node.stop(5.0)


@pytest.mark.parametrize("classical", [0.0], indirect=True)  # no lag guard: the watchdog's test
def test_a_killed_controller_node_trips_the_watchdog_within_2_periods_to_0_volts(
        classical, repeats, record):
    plan, rig, spawned = classical
    n = repeats(3, 100)  # ~5 s each: a new controller node starts after every kill
    rng = random.Random(7)
    controller = rig.nodes["controller"]
    client = rig.connect_client()
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    assert "safe_hold" in REMOTE_TAPS
    held_at = []  # per kill: a tick by which the outputs were held (the trip is before it)
    seen_ms = []  # per kill: wall time until the hold showed in the stream (25 frames/s)
    with client.stream(["safe_hold"], sample_hz=250) as s:
        held_values(s, lambda v: v == 0.0)
        for _ in range(n):
            time.sleep(rng.uniform(0.1, 0.6))  # a random moment of the run
            t_kill = time.monotonic()
            kill(controller.proc)
            held_at.append(held_values(s, lambda v: v == 1.0))  # outputs held at 0 V
            seen_ms.append((time.monotonic() - t_kill) * 1e3)
            controller = NodeProcess(plan.process("controller"), plan.run_dir, env)
            spawned.append(controller)
            controller.wait_ready(time.monotonic() + 60.0)
            held_values(s, lambda v: v == 0.0)  # its commands again: the outputs follow
    client.stop()
    rig.supervise(deadline_s=30)
    log = read_log(plan.run_dir / "target.mcap")
    events = [e for e in log.timing if e.get("source") == "watchdog"]
    trips = [e for e in events if e["event"] == "trip"]
    resumes = [e for e in events if e["event"] == "resume"]
    assert len(trips) >= n and len(resumes) >= len(trips) - 1
    v, hold = log.signals["voltage"], log.signals["safe_hold"]
    on_time, late = [], []
    for trip in trips:  # every trip, a kill's or not (the last may come as the run stops)
        # at the latest at 8 on-time ticks (earlier: the 4 W D ms real-time limit)
        assert 0 <= trip["tick"] - trip["applied_tick"] - trip["late_ticks"] <= PERIODS * DIVISOR
        end = min([r["tick"] for r in resumes if r["tick"] > trip["tick"]],
                  default=int(v.ticks[-1]) + 1)
        held = (v.ticks >= trip["tick"]) & (v.ticks < end)
        assert held.sum() >= end - trip["tick"] - 1
        assert np.all(v.values[held] == 0.0), trip  # safe state: every output at 0 V
        assert np.all(hold.values[(hold.ticks > trip["tick"]) & (hold.ticks < end)] == 1.0)
    for tick in held_at:  # the trip each kill caused: the last one before the hold was seen
        trip = max((t for t in trips if t["tick"] <= tick), key=lambda t: t["tick"])
        on_time.append(trip["tick"] - trip["applied_tick"] - trip["late_ticks"])
        late.append(trip["late_ticks"])
    extra = len(trips) - n  # commands late by > 2 periods (e.g. while a new node started)
    record("fault", "controller node killed with kill -9 at a random moment (classical rig, "
           "degrade, a new node after each kill)",
           expected="watchdog trips within 2 controller periods (8 on-time ticks) of the "
                    "last command; every output 0 V until the new node's commands",
           detection=f"{min(on_time)}..{max(on_time)} on-time ticks; late ticks (target behind "
                     f"real time) in {sum(x > 0 for x in late)} of {n} kills, max {max(late)}; "
                     f"hold seen on the stream {np.median(seen_ms):.0f} ms (median), "
                     f"{max(seen_ms):.0f} ms (max) after the kill",
           data_lost="commands of the dead node",
           state=f"0 V, then RESUMED ({n} of {n}); {extra} more trips from late commands "
                 "(load while a new node starts), each also 0 V then RESUMED", n=n)


def test_a_stalled_target_holds_0_volts_until_it_is_back_in_real_time(classical, record):
    plan, rig, _ = classical
    client = rig.connect_client()
    with client.stream(["safe_hold"], sample_hz=250) as s:
        held_values(s, lambda v: v == 0.0)
        time.sleep(0.5)
        with paused(rig.nodes["target"].proc):
            time.sleep(0.3)
        held_values(s, lambda v: v == 1.0)
        # caught up: the outputs follow the commands. A machine too slow to run the rig faster
        # than real time never catches up; then the outputs must stay at 0 V to the end
        caught_up = first_value(s, lambda v: v == 0.0, 20.0) is not None
        time.sleep(0.5)
    client.stop()
    rig.supervise(deadline_s=30)
    log = read_log(plan.run_dir / "target.mcap")
    events = [e for e in log.timing if e.get("source") == "watchdog"]
    lags = [e for e in events if e["event"] == "lag"]
    ends = [e for e in events if e["event"] == "lag_end"]
    assert len(lags) >= 1 and len(lags) - 1 <= len(ends) <= len(lags), events
    # the stall's event: 0.3 s stopped, less what the pause took to land. A target already
    # held by the guard when the stall came (behind real time from the start on a slow
    # machine) shows no event of its own for it: then the hold in effect is checked instead
    lag = next((e for e in reversed(lags) if e["lag_ms"] >= 200), lags[-1])
    v, hold = log.signals["voltage"], log.signals["safe_hold"]
    end = min((e["tick"] for e in ends if e["tick"] > lag["tick"]), default=None)
    assert end is not None or not caught_up, events  # what the stream showed, the log has
    last = int(v.ticks[-1]) + 1 if end is None else end  # held to the end if never caught up
    held = (v.ticks >= lag["tick"]) & (v.ticks < last)
    assert held.sum() == last - lag["tick"] and np.all(v.values[held] == 0.0)
    assert np.all(hold.values[(hold.ticks >= lag["tick"]) & (hold.ticks < last)] == 1.0)
    if end is not None:
        after = v.ticks >= end + 2 * DIVISOR  # the commands act again
        assert np.any(v.values[after] != 0.0)
    else:
        print(f"note: the target never got back within 50 ms of real time after the stall "
              f"(lag {lag['lag_ms']:.0f} ms at tick {lag['tick']}); outputs held at 0 V to the "
              f"end of the run", file=sys.stderr)
    record("fault", "target stalled 0.3 s (SIGSTOP) in a running classical rig (degrade)",
           expected="past the 100 ms max lag behind real time: every output 0 V from the first "
                    "tick after the stall until the target is back within 50 ms",
           detection=f"at the first tick after the stall, {lag['lag_ms']:.0f} ms behind",
           data_lost="none (the ticks are caught up, at 0 V)",
           state=f"0 V for {last - lag['tick']} ticks, then the commands again" if end
           else f"0 V for {last - lag['tick']} ticks to the end: never back in real time",
           n=1)


def test_a_killed_device_node_faults_the_run_to_0_volts(tmp_path, record):
    plan = plan_rig(rig_with_wide_safety("hybrid", tmp_path), tmp_path,
                    LaunchOptions(token=EXT_TOKEN, duration_s=600, degrade=True, rt=False,
                                  status_every_s=0, grace_s=1.0, max_lag_s=0.0,
                                  stale_after=STALE_AFTER))
    with Launcher(plan, connect=ExternalModeClient.connect) as rig:
        rig.start_run()
        client = rig.connect_client()
        while (report := status_of(rig, client)).tick < 1000:
            time.sleep(0.02)
        assert report.state == NodeState.RUNNING, report  # with every node, up to here
        kill_tick = report.tick
        device = next(p for p in plan.processes if p.role == "device")
        kill(rig.nodes[device.name].proc)
        outcome = rig.supervise(deadline_s=30)
    summary = outcome.target_summary
    assert outcome.exit_codes["target"] == 1 and summary["status"] == "fault"
    assert summary["ticks"] > kill_tick, summary  # the fault came after the kill
    stale = re.search(r"stale counts on channel\(s\) \d+: no new sample for (\d+) reads",
                      summary["fault"])
    assert stale is not None, summary["fault"]
    log = read_log(plan.run_dir / "target.mcap")
    v = log.signals["voltage"]
    assert np.any(v.values != 0.0) and np.all(v.values[-1] == 0.0)  # ends at 0 V
    record("fault", "device node killed with kill -9 (hybrid rig)",
           expected="stale device stream after stale_after reads: run faults, 0 V",
           detection=f"StaleStreamError after {stale.group(1)} reads without a sample "
                     f"({stale.group(1)} ticks)",
           data_lost="the device's counts after the kill",
           state="FAULT; every output 0 V; target exit 1")
