"""`brahma target` as a real subprocess: the log, the trace, the summary, closed-loop tracking,
as-fast-as-possible runs, SIGINT/SIGTERM, a fault, and bad options."""

from __future__ import annotations

import json
import queue
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from brahma.hil.scenario import EQ_4_17_STEPS
from brahma.hil.target import CONTROLLER_TAPS, PLANT_TAPS
from brahma.host.cli import main
from brahma.logs import read_log

TAPS = (*PLANT_TAPS, *CONTROLLER_TAPS)
PARAMS = ("K", "reference.kind", "reference.amplitude", "reference.t0", "reference.period",
          "reference.duty", "reference.omega", "output.enable")
JOINTS = [f"{f}_theta{k}" for f in ("III", "IV", "V") for k in range(3, 7)]
CMD = [sys.executable, "-m", "brahma.host.cli", "target"]


def run_target(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([*CMD, *args], capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def realtime_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("rt")
    proc = run_target("--duration", "2.5", "--no-rt", "--log", str(d / "run.mcap"),
                      "--trace", str(d / "trace.json"), "--status-every", "1")
    return proc, d / "run.mcap", d / "trace.json"


def check_log_structure(path: Path) -> None:
    log = read_log(path)
    assert log.complete and log.end is not None and log.end["samples_dropped"] == 0
    assert set(log.signals) == set(TAPS)
    for name in TAPS:
        assert log.fields[name] == tuple(JOINTS), name
        assert len(log.signals[name].ticks) > 0
    initial = {p.name: p for p in log.params if p.version == 0}
    assert set(initial) == set(PARAMS)
    assert np.shape(initial["K"].value) == (12, 36)
    assert initial["reference.amplitude"].value == list(EQ_4_17_STEPS)
    summary = [t for t in log.timing if t.get("kind") == "summary"]
    assert len(summary) == 1 and {"plant", "controller"} <= set(summary[0]["tasks"])
    assert log.timing[-1] is summary[0]  # the summary is the last timing record
    # ... and the mcap library reads the same file through its summary and footer
    with open(path, "rb") as f:
        reader = make_reader(f)
        topics = {ch.topic for ch in reader.get_summary().channels.values()}
        counts: dict[str, int] = {}
        for _, channel, _ in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    assert topics == {f"/signal/{n}" for n in TAPS} | {"/params", "/timing"}
    for name in TAPS:
        assert counts[f"/signal/{name}"] == len(log.signals[name].ticks)
    assert counts["/params"] == len(log.params)


def check_tracking(path: Path) -> None:
    """The closed loop tracks the Eq. 4.17 steps (at t0 = 0.5 s): the error the controller
    sees shrinks to a few encoder counts, and the true joint angles (behind the flexible
    coupling, which the motor encoders do not see) shrink their error by a large factor."""
    sig = read_log(path).signals
    ref, err, joint = sig["reference"], sig["error"], sig["joint_angle"]
    amp = np.array(EQ_4_17_STEPS)
    assert np.all(ref.values[-1] == amp)
    after = np.flatnonzero(ref.t >= 0.5)[0]
    start = np.abs(err.values[after])  # right at the step: the whole amplitude
    end = np.abs(err.values[-1])
    np.testing.assert_allclose(start, amp, rtol=0.02)
    assert np.max(end) < 0.01 * np.max(start), end
    joint_end = np.abs(amp - joint.values[-1])
    assert np.max(joint_end) < 0.1 * np.max(amp), joint_end


def check_safe_end(path: Path, status: str) -> None:
    log = read_log(path)
    assert log.complete and log.end is not None
    assert [t["status"] for t in log.timing if t.get("kind") == "summary"] == [status]
    volts, codes = log.signals["voltage"], log.signals["dac_code"]
    assert np.any(volts.values[:-1] != 0)  # it was driving ...
    assert np.all(volts.values[-1] == 0.0)  # ... and ended at 0 V
    assert np.all(codes.values[-1] == 2048)
    assert volts.ticks[-1] >= volts.ticks[-2] + 1


def test_realtime_run_prints_the_summary(realtime_run):
    proc, _, _ = realtime_run
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert re.search(r"brahma target: completed after \d+ ticks", out)
    assert "exec min/mean/p99/max (us)" in out and "latency p50/p99/p99.9/max (us)" in out
    rows = {line.split()[0] for line in out.splitlines() if line.split()}
    assert {"controller", "plant", "<tick>"} <= rows
    assert "SCHED_FIFO: off (not requested)" in out and "mlockall: off" in out
    assert "[target] t" in proc.stderr  # the status lines


def test_realtime_run_carries_its_timing_certificate(realtime_run):
    """The log's summary record holds the certificate (issue 12): the tick's wake-up latency
    histogram over every tick, overruns per task, the machine's load, steal and memory; the
    printed summary says it in one line."""
    proc, path, _ = realtime_run
    summary = [t for t in read_log(path).timing if t.get("kind") == "summary"][-1]
    cert = summary["certificate"]
    wake = cert["wake_latency"]
    tick = summary["tasks"]["<tick>"]
    assert wake["count"] == tick["activations"] == 2500 and sum(wake["histogram"]) == 2500
    assert len(wake["histogram"]) == len(cert["latency_edges_s"])
    assert wake["max_s"] >= cert["latency_edges_s"][max(
        i for i, c in enumerate(wake["histogram"]) if c)]  # the max lies in the last bin used
    assert cert["overruns"] == {t: summary["tasks"][t]["overruns"] for t in summary["tasks"]}
    m = cert["machine"]
    assert len(m["load_avg_start"]) == len(m["load_avg_end"]) == 3 and m["cpus"] >= 1
    assert m["memory_bytes"]["resident"] > 10 * 2**20 and m["window_s"] > 2.0
    assert "sensor_to_command" not in cert  # no controller node in this run
    assert re.search(r"timing certificate: wake-up p50/p99/max [\d.]+/[\d.]+/[\d.]+ ms; "
                     r"load [\d./]+ -> [\d./]+", proc.stdout)


def test_realtime_run_log_holds_every_tap_and_parameter(realtime_run):
    check_log_structure(realtime_run[1])


def test_realtime_run_tracks_the_steps(realtime_run):
    check_tracking(realtime_run[1])


def test_realtime_run_logs_progress_records(realtime_run):
    progress = [t for t in read_log(realtime_run[1]).timing if t.get("kind") == "progress"]
    assert len(progress) >= 1  # a status line every 1 s of a 2.5 s run
    assert all(p["log_lost"] == 0 for p in progress)
    assert [p["tick"] for p in progress] == sorted(p["tick"] for p in progress)


def test_realtime_run_ends_at_zero_volts(realtime_run):
    check_safe_end(realtime_run[1], "completed")


def test_realtime_run_loses_no_tick(realtime_run):
    """Late ticks run back to back (the default overrun policy): every tick is in the log."""
    log = read_log(realtime_run[1])
    last = log.timing[-1]["ticks"] - 1
    assert last == 2499
    for name in PLANT_TAPS:
        extra = [last + 1] if name == "voltage" else []
        assert log.signals[name].ticks.tolist() == list(range(last + 1)) + extra, name
    assert log.signals["reference"].ticks.tolist() == list(range(0, last + 1, 4))


def test_trace_is_chrome_trace_json(realtime_run):
    doc = json.loads(realtime_run[2].read_text())
    events = doc["traceEvents"]
    names = {e["args"]["name"] for e in events if e["ph"] == "M" and e["name"] == "thread_name"}
    assert names == {"controller", "plant"}
    tid = {e["args"]["name"]: e["tid"] for e in events
           if e["ph"] == "M" and e["name"] == "thread_name"}
    steps = [e for e in events if e["ph"] == "X"]
    for e in steps:
        assert e["dur"] >= 0 and isinstance(e["ts"], float | int) and "tick" in e["args"]
    ctrl_ticks = [e["args"]["tick"] for e in steps if e["tid"] == tid["controller"]]
    assert ctrl_ticks and all(k % 4 == 0 for k in ctrl_ticks)
    plant_ticks = [e["args"]["tick"] for e in steps if e["tid"] == tid["plant"]]
    assert len(plant_ticks) > 3 * len(ctrl_ticks) and plant_ticks == sorted(plant_ticks)


def test_as_fast_as_possible_run_is_complete_and_equals_the_realtime_run(realtime_run,
                                                                         tmp_path: Path):
    """Nothing skipped or lost, and timing changes when things happen, never what is computed:
    the real-time run (late ticks caught up) and this one give bit-identical signals."""
    path = tmp_path / "afap.mcap"
    proc = run_target("--afap", "--duration", "2", "--log", str(path), "--status-every", "0")
    assert proc.returncode == 0, proc.stderr
    assert "as fast as possible" in proc.stdout
    check_log_structure(path)
    check_tracking(path)
    fast, real = read_log(path).signals, read_log(realtime_run[1]).signals
    for name in PLANT_TAPS:
        extra = [2000] if name == "voltage" else []  # + the safe-state sample
        assert fast[name].ticks.tolist() == list(range(2000)) + extra, name
    for name in CONTROLLER_TAPS:
        extra = [2000] if name == "dac_code" else []
        assert fast[name].ticks.tolist() == list(range(0, 2000, 4)) + extra, name
    for name in TAPS:
        keep = fast[name].ticks < 2000
        n = int(np.sum(keep))
        np.testing.assert_array_equal(real[name].ticks[:n], fast[name].ticks[keep])
        np.testing.assert_array_equal(real[name].values[:n], fast[name].values[keep], name)


def _lines(stream, q: queue.Queue) -> None:
    for line in stream:
        q.put(line)


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_stops_cleanly(tmp_path: Path, signum: int):
    path = tmp_path / "run.mcap"
    proc = subprocess.Popen([*CMD, "--no-rt", "--log", str(path), "--status-every", "0.25"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=_lines, args=(proc.stderr, lines), daemon=True).start()
    deadline = time.monotonic() + 90
    try:
        while True:  # wait until the loop has run about 1 s of ticks
            line = lines.get(timeout=max(0.1, deadline - time.monotonic()))
            if line.startswith("[target]") and float(line.split()[2]) >= 1.0:
                break
        proc.send_signal(signum)
        out, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0
    assert "brahma target: stopped after" in out
    check_safe_end(path, "stopped")
    with open(path, "rb") as f:  # footer and summary present: the seeking reader needs them
        assert make_reader(f).get_summary() is not None


def test_a_diverging_plant_faults_to_the_safe_state(tmp_path: Path):
    """RK4 with one 1 ms step is unstable on the flexible plant (poles near -1.2e4 rad/s): the
    plant task raises, the run faults, the outputs go to 0 V and the log is closed."""
    path = tmp_path / "fault.mcap"
    proc = run_target("--afap", "--duration", "1", "--integrator", "rk4", "--substeps", "1",
                      "--log", str(path), "--status-every", "0")
    assert proc.returncode == 1
    assert "status fault" in proc.stdout and "PlantDivergedError" in proc.stdout
    log = read_log(path)
    assert log.complete
    assert [t["status"] for t in log.timing if t["kind"] == "summary"] == ["fault"]
    assert np.all(log.signals["voltage"].values[-1] == 0.0)
    assert np.all(log.signals["dac_code"].values[-1] == 2048)


def test_multitask_mode_runs_the_tasks_in_threads(tmp_path: Path):
    path = tmp_path / "mt.mcap"
    proc = run_target("--mode", "multitask", "--no-rt", "--duration", "2", "--log", str(path),
                      "--status-every", "0")
    assert proc.returncode == 0, proc.stderr
    assert "multitask" in proc.stdout and "state behind the counts" in proc.stdout
    summary = read_log(path).timing[-1]
    assert summary["mode"] == "multitask"
    assert all(summary["tasks"][t]["cpu_s"] > 0 for t in ("plant", "controller"))
    check_tracking(path)


@pytest.mark.parametrize(("argv", "message"), [
    (["--afap"], "--afap needs --duration"),
    (["--afap", "--duration", "1", "--mode", "multitask"], "synchronous mode only"),
    (["--fingers", "VI", "--duration", "1"], "--fingers"),
    (["--params", "/nonexistent/p.toml", "--duration", "1"], "parameter file"),
    (["--log", "/nonexistent/dir/run.mcap", "--duration", "1"], "does not exist"),
])
def test_bad_options_get_clear_errors(capsys, argv, message):
    assert main(["target", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


@pytest.mark.parametrize("argv", [["--duration", "-1"], ["--reference", "ramp"],
                                  ["--substeps", "0"], ["--coupling", "stiff"]])
def test_bad_values_are_usage_errors(capsys, argv):
    with pytest.raises(SystemExit) as exc:
        main(["target", *argv])
    assert exc.value.code == 2
    assert "usage: brahma target" in capsys.readouterr().err
