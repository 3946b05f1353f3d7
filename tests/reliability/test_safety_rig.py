"""The safety monitor is on in every real rig (issue 14 item 3): a real `brahma run` of the
classical rig whose gain is sign-flipped at 1 s (a timed change of K in the --params file, the
design's K negated) is stopped by the monitor: the run ends as a fault naming the check and
the joint, every output at 0 V, and no joint got further than the monitor's bound (its joint
limits plus margin, plus one controller period at the speed limit)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from brahma.control.design import design_gain
from brahma.hil.rig import load_rig
from brahma.hil.safety import SPEED_MAX, SafetyLimits
from brahma.logs import read_log
from brahma.model.params import load_hand

FLIP_S = 1.0


@pytest.mark.timeout(600)
def test_a_sign_flipped_gain_is_stopped_by_the_monitor_within_its_bound(tmp_path, record):
    rig, hand = load_rig("classical"), load_hand()
    K = design_gain(hand, ",".join(rig.fingers)).K
    np.savez(tmp_path / "flipped.npz", K=-K)
    params = tmp_path / "flip.toml"
    params.write_text(f'[[schedule]]\nt = {FLIP_S}\nK = "flipped.npz"\n')
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "brahma.host.cli", "run", "--rig", "classical", "--headless",
         "--duration", "4", "--no-rt", "--afap", "--params", str(params), "--out", str(out),
         "--token", "t"], capture_output=True, text=True, timeout=300)
    assert proc.returncode != 0, proc.stderr[-3000:]
    assert "brahma run: fault (SafetyStopError: " in proc.stderr, proc.stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "fault" and "SafetyStopError" in summary["fault"]
    log = read_log(out / "target.mcap")
    assert [t["status"] for t in log.timing if t.get("kind") == "summary"] == ["fault"]
    volts, angle = log.signals["voltage"], log.signals["measured_angle"]
    assert np.all(volts.values[-1] == 0.0)  # it ended at 0 V
    assert np.any(volts.values[volts.ticks < 1000 * FLIP_S] != 0.0)  # and was driving
    fault_tick = volts.ticks[-1]
    assert 1000 * FLIP_S < fault_tick < 1000 * (FLIP_S + 1.0), fault_tick  # within 1 s
    K_log = [p for p in log.params if p.name == "K"]
    assert K_log[-1].tick == 1000 * FLIP_S and np.array_equal(K_log[-1].value, -K)
    limits = SafetyLimits.from_hand(hand, tuple(rig.joint_names), period_s=0.004)
    slack = limits.margin + SPEED_MAX * limits.period_s
    assert np.all(angle.values >= limits.lower - slack) and \
        np.all(angle.values <= limits.upper + slack)
    excursion = float(np.max(np.abs(angle.values[-1] - angle.values[angle.ticks <= 1000][-1])))
    record("fault", "sign-flipped gain K at 1 s in a real brahma run (classical rig)",
           expected="safety monitor: fault, 0 V",
           detection=f"{(fault_tick - 1000 * FLIP_S) / 1000:.3f} s after the flip; "
                     f"{summary['fault'].split(':', 1)[1].strip()[:80]}",
           data_lost="none", state=f"FAULT, every DAC at 0 V; joints moved at most "
                                   f"{excursion:.3f} rad after the flip")
