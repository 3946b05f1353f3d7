"""The target killed with `kill -9` at a random moment of its run (`brahma target --ext --log`
in its own process; ~3 times here, 20 with the bench's --full): the run log must be readable
by the project's reader (the MCAP prefix up to the last complete record), with every tap's
samples contiguous from tick 0, and hold everything up to shortly before the kill.

Measure of the loss: just before the kill the target reports its tick k_s (External Mode
status, one round trip); the ticks it ran between that report and the kill are at most
(t_kill - t_status) * 1 kHz plus any catch-up. Loss = k_s + that - the last logged tick, in
ms at 1 kHz. The writer flushes every 50 ms and the log pump drains every 20 ms: the bound is
100 ms; the assertion allows 400 ms of scheduling slack on this noisy 2-core machine (the bench
reports how many kills stayed within 100 ms)."""

import random
import time

import numpy as np
import pytest
from helpers.target_process import TargetProcess
from reliability_rig import EXT_TOKEN

from brahma.hil.target import CONTROLLER_TAPS, PLANT_TAPS
from brahma.host.client import ExternalModeClient
from brahma.logs import read_log
from brahma.wire.faults import kill

BOUND_S, SLACK_S = 0.1, 0.4


def kill_once(log_path, run_s):
    """Start a target, let it run `run_s`, kill it; (log, status tick, ticks after it)."""
    with TargetProcess(EXT_TOKEN, "--no-rt", "--duration", "60", "--fingers", "III",
                       "--status-every", "0.5", "--log", str(log_path)) as proc:
        with ExternalModeClient.connect(proc.endpoint, token=EXT_TOKEN) as c:
            deadline = time.monotonic() + run_s
            while time.monotonic() < deadline:
                time.sleep(0.01)
            t_status = time.monotonic()
            tick = c.status().tick
            kill(proc.proc)
            t_kill = time.monotonic()
        assert proc.proc.returncode == -9
    return read_log(log_path), tick, (t_kill - t_status) * 1e3


def test_a_killed_target_leaves_a_readable_log_up_to_shortly_before_the_kill(tmp_path,
                                                                             repeats, record):
    n = repeats(3, 20)
    rng = random.Random(11)
    losses = []
    for i in range(n):
        log, k_status, after_ms = kill_once(tmp_path / f"run{i}.mcap", rng.uniform(0.5, 1.5))
        assert not log.complete and log.end is None  # cut short, and read all the same
        assert log.metadata["program"].startswith("brahma target")
        for name in (*PLANT_TAPS, *CONTROLLER_TAPS):
            ticks = log.signals[name].ticks
            step = 1 if name in PLANT_TAPS else 4
            assert ticks.size and np.array_equal(ticks, np.arange(ticks.size) * step), name
        last = int(log.signals["voltage"].ticks[-1])
        losses.append(k_status + after_ms - last)
    losses = np.array(losses)
    record("fault", "target killed with kill -9 at a random moment",
           expected="log readable (prefix), contiguous taps, <= 100 ms lost",
           detection="read_log: complete=False, every tap contiguous from tick 0",
           data_lost=f"max {losses.max():.0f} ms, median {np.median(losses):.0f} ms; "
                     f"{int(np.sum(losses <= BOUND_S * 1e3))}/{n} within 100 ms",
           state="log prefix readable", n=n)
    assert np.all(losses <= (BOUND_S + SLACK_S) * 1e3), losses.round()


@pytest.mark.parametrize("sig", ["SIGTERM"])
def test_a_terminated_target_closes_its_log_and_ends_at_0_volts(tmp_path, sig):
    path = tmp_path / "run.mcap"
    with TargetProcess(EXT_TOKEN, "--no-rt", "--duration", "60", "--fingers", "III",
                       "--status-every", "0", "--log", str(path)) as proc:
        with ExternalModeClient.connect(proc.endpoint, token=EXT_TOKEN) as c:
            while c.status().tick < 600:
                time.sleep(0.02)
        proc.proc.terminate()
        assert proc.proc.wait(20) == 0
    log = read_log(path)
    assert log.complete and log.end is not None
    v = log.signals["voltage"]
    assert np.any(v.values != 0.0) and np.all(v.values[-1] == 0.0)  # the safe state, logged
