"""`brahma run` for every bundled rig, each node a separate process on loopback: the processes
and how they ended, the run log, the HTML report, and that the loop tracked the steps of
Eq. 4.17. Short runs without real-time settings (a shared CI machine) and with --degrade, so
that a late command on a loaded machine holds 0 V for a moment instead of ending the run; the
watchdog's own behaviour is tested in test_rig_watchdog.py and test_rig_kill.py."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import threading
import urllib.request

import numpy as np
import pytest

from brahma.host.cli import main
from brahma.host.report_html import analyze_run
from brahma.logs import read_log

ROLES = {"sil": ["target"], "classical": ["target", "controller", "host"],
         "hybrid": ["target", "controller", "device"],
         "prototyping": ["target", "controller", "device"]}


def args(rig: str, out, *extra: str) -> list[str]:
    duration = [] if "--duration" in extra else ["--duration", "2"]
    return ["run", "--rig", rig, *duration, "--no-rt", "--degrade", "--out", str(out),
            "--token", "run-test", *extra]


def brahma_run_here(rig: str, out, capsys, *extra: str) -> tuple[int, str]:
    """`brahma run` from this process (the launcher here; every node its own process)."""
    code = main(args(rig, out, *extra))
    return code, capsys.readouterr().err


def brahma_run(rig: str, out, *extra: str, on_line=None) -> tuple[int, str]:
    """`brahma run` as its own process, its output read line by line while it runs."""
    cmd = [sys.executable, "-m", "brahma.host.cli", *args(rig, out, *extra)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines = []

    def read() -> None:
        for line in proc.stderr:
            lines.append(line)
            if on_line is not None:
                on_line(line)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        proc.wait(timeout=150)
    finally:
        if proc.poll() is None:
            proc.kill()
    reader.join(10)
    return proc.returncode, "".join(lines)


def check_run(rig: str, out, code: int, text: str, *, min_reached: float = 0.8,
              max_error: float = 0.1, duration_s: float = 2.0) -> tuple:
    assert code == 0, text[-3000:]
    assert "brahma run: completed" in text
    summary = json.loads((out / "summary.json").read_text())
    procs = summary["processes"]
    assert [p[1] for p in procs] == ROLES[rig]
    for name, role, _pid, end in procs:
        assert end == "exit code 0" or (role == "host" and end == "killed by SIGTERM"), \
            (name, end)
        assert (out / f"{name}.err").is_file() and (out / f"{name}.out").is_file()
    log = read_log(out / "target.mcap")
    assert log.complete and log.end is not None
    assert log.signals["joint_angle"].ticks[-1] >= 1000 * duration_s - 10  # all of it, 1 kHz
    a = analyze_run(out)
    assert a.tracking_rad is not None and a.tracking_rad < max_error, a.tracking_rad
    assert a.reached > min_reached, a.reached
    report = (out / "report.html").read_text()
    assert len(re.findall(r"src='data:image/png;base64,[A-Za-z0-9+/=]{1000,}'", report)) == 3
    assert "Task timing (target)" in report and "<td>plant</td>" in report
    return a, report


def test_sil(tmp_path, capsys):
    code, text = brahma_run_here("sil", tmp_path / "run", capsys, "--headless")
    check_run("sil", tmp_path / "run", code, text)
    assert not (tmp_path / "run" / "controller.mcap").exists()


def test_classical_with_the_dashboard(tmp_path):
    got: dict[str, str] = {}

    def on_line(line: str) -> None:
        m = re.search(r"dashboard: (http://127\.0\.0\.1:\d+/)\?token=run-test", line)
        if m and "page" not in got:
            with urllib.request.urlopen(m.group(1), timeout=10) as r:  # while it runs
                got["page"] = r.read().decode()

    out = tmp_path / "run"
    # as fast as possible, each controller tick waiting for its command: the tracking below
    # is then the loop's, not the machine load's (in real time on a loaded 2-core machine,
    # late commands and the watchdog's 0 V holds can make the loop diverge: see docs/rig.md)
    code, text = brahma_run("classical", out, "--afap", on_line=on_line)
    a, report = check_run("classical", out, code, text)
    assert "<html" in got["page"].lower()
    # the link, both directions, and the round trip are in the report
    for row in ("target -&gt; controller (sensor frames)",
                "controller -&gt; target (DAC commands)", "round trip"):
        assert row in report
    remote = a.link["remote"]
    frames = remote["counts"]["frames_sent"]
    assert frames == 500  # 2 s at 250 Hz
    # the node answered (nearly) every frame; a command that came with a newer one in the
    # same tick is superseded, not applied
    assert remote["controller_to_target"]["received"] >= 0.9 * frames
    assert remote["counts"]["commands"] > 0.5 * frames
    assert a.controller is not None and a.controller["exit_reason"] == "STOP command"
    # the timing certificate: the round trips and the watchdog's trips, in the log and report
    cert = a.timing["certificate"]
    s2c = cert["sensor_to_command"]
    assert s2c["count"] == remote["rtt"]["count"] > 0 and sum(s2c["histogram"]) == s2c["count"]
    assert cert["watchdog_trips"] == sum(e.get("event") == "trip" for e in a.events)
    assert cert["watchdog_deadline_s"] == pytest.approx(0.008)  # W 2 x 4 ms
    assert cert["wake_latency"] is None  # as fast as possible: no release times
    assert "Timing certificate" in report and "sensor-to-command" in report
    assert text.count("[run] t ") >= 1  # progress lines while it ran


def test_hybrid_in_lockstep(tmp_path, capsys):
    """The device node advances one period per plant step, so the loop through the physical
    joint is the same on any machine (free-running, on a loaded machine, the device's counts
    come late and the loop through it can go unstable; the free-running device is in
    test_rig_kill.py)."""
    out = tmp_path / "run"
    code, text = brahma_run_here("hybrid", out, capsys, "--headless", "--afap",
                                 "--device-mode", "lockstep")
    a, report = check_run("hybrid", out, code, text, max_error=0.05, min_reached=0.9)
    assert "device 6 (node 22) -&gt; target (counts)" in report
    j = a.joints.index("IV_theta5")
    meta = read_log(out / "target.mcap").metadata
    assert meta["channels"]["dac"][j][0] == "device-IP220"
    # the physical joint moved with the device: the device's counts are the controller's
    counts = a.signals["counts"].values[:, j]
    assert np.abs(counts).max() > 0.5 * 0.6 * 38000 / (2 * np.pi)  # half of its 0.6 rad step


@pytest.mark.timeout(300)
def test_prototyping_in_lockstep(tmp_path, capsys):
    """One device process serving the four joints of finger IV (a 4-axis drive: one node, four
    channels), the controller node and the target in one synchronous loop: each base tick the
    device advances its four motors one period with the DAC frame, each controller tick waits
    for its command. Deterministic, whatever the load of the machine."""
    out = tmp_path / "run"
    code, text = brahma_run_here("prototyping", out, capsys, "--headless", "--afap",
                                 "--device-mode", "lockstep", "--duration", "1.5")
    a, _ = check_run("prototyping", out, code, text, duration_s=1.5, max_error=0.05,
                     min_reached=0.9)
    assert a.joints == ["IV_theta3", "IV_theta4", "IV_theta5", "IV_theta6"]
    remote = a.link["remote"]["counts"]
    assert remote["sync_timeouts"] == 0 and remote["commands"] == remote["frames_sent"]
