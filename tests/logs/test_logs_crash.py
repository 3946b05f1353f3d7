"""Crash safety: a separate process writes a log at ~1 kHz and is killed with SIGKILL; the
file must be readable by the project's reader and by the mcap library, with every sample up
to shortly before the kill and nothing dropped in between.

Bound: the writer promises at most the last ~100 ms lost (it flushes every 50 ms). The test
allows LOSS_BOUND_S = 0.1 s + 0.25 s of scheduling slack for a noisy 2-core VM, measured
against the child's own record of what it had generated (so a stalled child cannot make the
test pass or fail by itself).
"""

import os
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from mcap.reader import NonSeekingReader

from brahma.logs import read_log

LOSS_BOUND_S = 0.1 + 0.25
CHILD = Path(__file__).with_name("crash_writer.py")
PROGRESS = struct.Struct("<qd")


def read_progress(path):
    data = path.read_bytes() if path.exists() else b""
    return PROGRESS.unpack(data[: PROGRESS.size]) if len(data) >= PROGRESS.size else (-1, 0.0)


def test_sigkill_loses_at_most_the_last_flush(tmp_path):
    log_path, progress = tmp_path / "run.mcap", tmp_path / "progress"
    child = subprocess.Popen([sys.executable, str(CHILD), str(log_path), str(progress)])
    try:
        deadline = time.monotonic() + 60
        while read_progress(progress)[0] < 1500:  # at least ~1.5 s of samples
            assert child.poll() is None, "the writer process died on its own"
            assert time.monotonic() < deadline, "the writer process made no progress"
            time.sleep(0.05)
        gen_tick, gen_t = read_progress(progress)
        os.kill(child.pid, signal.SIGKILL)
        killed_at = time.monotonic()
    finally:
        child.kill()
        child.wait()
    assert child.returncode == -signal.SIGKILL

    log = read_log(log_path)
    assert not log.complete and log.end is None
    assert log.metadata == {"writer": "crash_writer"}
    clock = log.signals["clock"]
    n = clock.ticks.size
    assert np.array_equal(clock.ticks, np.arange(n))  # nothing dropped, in order
    assert np.all(np.diff(clock.t) > 0)
    assert clock.t[-1] <= killed_at
    assert gen_t - clock.t[-1] <= LOSS_BOUND_S, (
        f"lost {gen_t - clock.t[-1]:.3f} s of samples (ticks {n}..{gen_tick})")

    lib_ticks = []
    with open(log_path, "rb") as f:
        try:
            for _, channel, message in NonSeekingReader(f).iter_messages(log_time_order=False):
                if channel.topic == "/signal/clock":
                    lib_ticks.append(struct.unpack_from("<q", message.data)[0])
        except Exception as exc:  # no footer: the library raises at the end of the data
            assert type(exc).__name__ in ("EndOfFile", "error", "ZstdError")
    assert lib_ticks == clock.ticks.tolist()
