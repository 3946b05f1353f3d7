"""A run log that can no longer be written: the disk fills up during a real-time run (a real
tmpfs of 96 KiB, mounted by the test; root only). Expected: the run faults at once into the
safe state (every output at 0 V), with the log's error named, instead of going on unlogged."""

import contextlib
import os
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

from brahma.hil.scenario import Scenario
from brahma.hil.target import Target, TargetOptions
from brahma.rt import RtSettings, RunStatus


@contextlib.contextmanager
def small_disk(size: str = "96k"):
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    where = Path(tempfile.mkdtemp(prefix="brahma-full-"))
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)],
                          capture_output=True, text=True)
    if done.returncode != 0:
        where.rmdir()
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.strip()}")
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], check=False)
        where.rmdir()


def test_a_full_disk_faults_the_run_to_0_volts_at_once(record):
    with small_disk() as disk:
        log = disk / "target.mcap"
        target = Target(Scenario(fingers="III"),
                        TargetOptions(realtime=True, rt=RtSettings.none(), status_every_s=0,
                                      log_path=log))
        start = time.monotonic()
        result = target.run(duration_s=60.0)  # the disk is full long before
        wall = time.monotonic() - start
        size = log.stat().st_size
    run = result.run
    assert run.status is RunStatus.FAULT
    text = run.fault.message
    assert "can no longer be written" in text and "No space left" in text, text
    assert run.ticks < 55_000  # it stopped when the log failed, not at the end
    volts = target.taps["voltage"].read_since(0)
    assert np.all(volts.values[-1] == 0.0)  # the safe state's sample
    assert all(b.state.value == "released" for b in target.boards.boards)
    record("fault", "disk full during a real-time run (96 KiB tmpfs, log at 1 kHz)",
           expected="the run faults into the safe state at once, naming the log's error",
           detection=f"after {run.ticks} ticks ({wall:.1f} s), {size} bytes written",
           data_lost="the samples after the disk filled",
           state="FAULT, every output at 0 V")


def test_brahma_run_refuses_to_start_without_room_for_its_logs(capsys):
    from brahma.host.cli import main

    with small_disk() as disk:
        code = main(["run", "--rig", "classical", "--headless", "--duration", "5",
                     "--out", str(disk / "run")])
        assert not (disk / "run").exists()  # nothing started
    err = capsys.readouterr().err
    assert code == 2
    assert "MB free; a 5 s run of 12 joints logs about 2.8 MB" in err, err


def test_a_log_falling_behind_warns_on_the_console_in_the_log_and_in_the_status(tmp_path):
    # the log pump starved: it drains every 0.3 s, the taps' rings hold 16 samples, so most of
    # the 1 kHz samples are overwritten before it takes them
    import io

    from brahma.hil.external.target_control import TargetControl
    from brahma.logs import read_log

    out = io.StringIO()
    control = TargetControl()
    target = Target(Scenario(fingers="III"),
                    TargetOptions(realtime=True, rt=RtSettings.none(), status_every_s=0,
                                  log_path=tmp_path / "target.mcap", tap_capacity=16,
                                  log_drain_s=0.3),
                    out=out, task_wrapper=control.wrap)
    control.run(duration_s=2.5)
    assert "[target] WARNING run log behind at tick" in out.getvalue()
    dropped, lost = target.log_loss
    assert lost > 1000
    events = [e for e in read_log(tmp_path / "target.mcap").timing
              if e.get("event") == "log_behind"]
    assert events and events[-1]["lost"] > 0
    assert f"run log behind: {dropped} samples dropped, {lost} lost" in control.status().text
