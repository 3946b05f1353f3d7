"""H3 and H4 on the rig as processes (`brahma run`, `brahma.hil.launcher`): the controller on
its own controller node ("control hardware", classical rig, Fig. 5.1), and with θ5's actuator
on a device node as well (hybrid rig, Fig. 5.24), for finger IV, in lockstep and in real time.
Each run is a `brahma run` subprocess with a rig file derived from the bundled one (fingers =
["IV"]); its target log gives the joint angles, compared with this chapter's in-process
classical run in the synchronous scheduling for the same reference. The real-time runs use the
degrade policy: a watchdog trip or the lag guard holds 0 V until the commands act again, and
the events are counted. A run that still faulted (a stale device stream) is made again, up to
twice, and every attempt's outcome is reported.

The rig's target plays the target's own references (`brahma.hil.scenario`), not the chapter's
test signals, so these runs use its half-wave sine (`RIG_REFERENCE`) on every joint.
"""

from __future__ import annotations

import re
import subprocess
import sys
import tempfile
import tomllib
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from brahma.errors import ConfigError
from brahma.experiments.hil import plots
from brahma.experiments.hil.common import progress, slug
from brahma.experiments.hil.finger import (
    BASE_HZ,
    FINGER,
    MAX_LAG_S,
    SCENARIO,
    H,
    RunSpec,
    finger_setup,
    run_finger,
)
from brahma.experiments.hil.signals import JOINTS
from brahma.experiments.output import ExperimentOutput
from brahma.hil.phase_lag import cross_correlation_lag
from brahma.hil.rig import RIGS_DIR, parse_rig
from brahma.hil.scenario import Scenario, reference_value
from brahma.logs import read_log
from brahma.model.params import HandModel

AMPLITUDE = (0.1, 0.4, 0.5, 0.3)  # rad, theta3..theta6
RIG_REFERENCE = {"kind": "sine", "amplitude": AMPLITUDE, "t0": 0.1, "omega": 5.0}
RUN_TIMEOUT_S = 180.0


def rig_scenario() -> Scenario:
    """The finger rig's target scenario with `RIG_REFERENCE` (what the rig's target plays)."""
    r = RIG_REFERENCE
    return replace(SCENARIO, reference=r["kind"], amplitude=r["amplitude"], t0=r["t0"],
                   omega=r["omega"])


@dataclass(frozen=True)
class RigRun:
    label: str
    rig: str  # bundled rig the run's file derives from: classical | hybrid
    args: tuple[str, ...]  # extra `brahma run` options


RIG_RUNS = (
    RigRun("controller node, lockstep (as fast as possible)", "classical", ("--afap",)),
    RigRun("controller node, real time", "classical", ("--degrade",)),
    RigRun("controller node + θ5 device node, lockstep (as fast as possible)", "hybrid",
           ("--afap", "--device-mode", "lockstep")),
    RigRun("controller node + θ5 device node, real time", "hybrid", ("--degrade",)),
)


def rig_file(kind: str, directory: Path) -> Path:
    """The bundled rig `kind` with finger IV only, written to `directory`."""
    text = (RIGS_DIR / f"{kind}.toml").read_text()
    text, n1 = re.subn(r"(?m)^fingers\s*=.*$", f'fingers = ["{FINGER}"]', text)
    text, n2 = re.subn(r'(?m)^name\s*=.*$', f'name = "{kind}_{FINGER.lower()}"', text)
    rig = parse_rig(tomllib.loads(text))
    if (n1, n2) != (1, 1) or rig.fingers != (FINGER,):
        raise ConfigError(f"rig {kind}: cannot derive a finger-{FINGER} rig from "
                          f"{RIGS_DIR / kind}.toml (its fingers/name lines changed?)")
    path = directory / f"{kind}_{FINGER.lower()}.toml"
    path.write_text(text)
    return path


def params_file(directory: Path) -> Path:
    r = RIG_REFERENCE
    path = directory / "reference.toml"
    path.write_text(f'[reference]\nkind = "{r["kind"]}"\namplitude = '
                    f'[{", ".join(map(str, r["amplitude"]))}]\nt0 = {r["t0"]}\n'
                    f'omega = {r["omega"]}\n')
    return path


def run_rig(run: RigRun, duration_s: float) -> dict[str, Any]:
    """One `brahma run`; returns its outcome and the target's joint angles per tick (NaN where
    the log has none)."""
    n = round(duration_s * BASE_HZ)
    with tempfile.TemporaryDirectory(prefix="brahma-hil-rig-") as tmp:
        d = Path(tmp)
        argv = [sys.executable, "-m", "brahma.host.cli", "run", "--rig",
                str(rig_file(run.rig, d)), "--duration", repr(duration_s), "--out",
                str(d / "run"), "--headless", "--no-report", "--params", str(params_file(d)),
                "--token", "hil", *run.args]
        try:
            proc = subprocess.run(argv, capture_output=True, text=True, timeout=RUN_TIMEOUT_S)
            code, text = proc.returncode, proc.stdout + proc.stderr
        except subprocess.TimeoutExpired:
            code, text = None, f"brahma run did not end within {RUN_TIMEOUT_S} s"
        q = np.full((n, len(AMPLITUDE)), np.nan)
        events: list[dict[str, Any]] = []
        log_path = d / "run" / "target.mcap"
        if log_path.exists():
            log = read_log(log_path)
            sig = log.signals.get("joint_angle")
            if sig is not None:
                keep = sig.ticks < n
                q[sig.ticks[keep]] = sig.values[keep]
            events = [t for t in log.timing if t.get("kind") == "event"]
    tail = text.strip().splitlines()
    outcome = re.sub(r"; log \S+$", "", tail[-1]) if tail else ""  # the log was temporary
    return {"exit_code": code, "outcome": outcome, "q": q,
            "events": events, "ticks_logged": int(np.sum(np.all(np.isfinite(q), axis=1)))}


def baseline(hand: HandModel, duration_s: float) -> np.ndarray:
    """The in-process classical run (the target, synchronous scheduling), for the rig's
    reference."""
    setup = finger_setup(hand, None, rig_scenario())
    return run_finger(setup, RunSpec("in process", "synchronous", False), duration_s).trace.q


def reference_grid(duration_s: float) -> np.ndarray:
    """`RIG_REFERENCE` at the plant's ticks."""
    r, sc = RIG_REFERENCE, rig_scenario()
    amp = np.array(r["amplitude"])
    return np.stack([reference_value(r["kind"], amp, float(x), t0=sc.t0, period=sc.period,
                                     duty=sc.duty, omega=sc.omega)
                     for x in np.arange(round(duration_s * BASE_HZ)) * H])


def compare(q: np.ndarray, base: np.ndarray) -> dict[str, Any]:
    """Lag (ms) and RMS / max difference per joint of `q` behind `base`, over the ticks up to the
    first one the log lacks (a run that faulted early is compared until then)."""
    finite = np.all(np.isfinite(q), axis=1)
    n = int(np.argmin(finite)) if not finite.all() else q.shape[0]
    out: dict[str, Any] = {"compared_ticks": n}
    if n < 500:
        return out | {"lag_ms": None, "rms_difference_rad": None, "max_abs_difference_rad": None}
    lags, rms_d = {}, {}
    for j, name in enumerate(JOINTS):
        if np.ptp(q[:n, j]) > 0 and np.ptp(base[:n, j]) > 0:
            lags[name] = cross_correlation_lag(base[:n, j], q[:n, j], H, max_lag_s=MAX_LAG_S).lag_ms
        d = q[:n, j] - base[:n, j]
        rms_d[name] = float(np.sqrt(np.mean(d * d)))
    return out | {"lag_ms": lags, "rms_difference_rad": rms_d,
                  "max_abs_difference_rad": float(np.max(np.abs(q[:n] - base[:n])))}


def rig_section(out: ExperimentOutput, hand: HandModel, window_s: float) -> dict[str, Any]:
    """Every `RIG_RUNS` run against the in-process baseline: metrics, CSVs and a figure."""
    base = baseline(hand, window_s)
    t = np.arange(base.shape[0]) * H
    out.csv("h34_rig_in_process_baseline",
            {"t_s": t, **{f"q_{n}_rad": base[:, j] for j, n in enumerate(JOINTS)}})
    results: dict[str, Any] = {}
    traces: dict[str, np.ndarray] = {}
    for run in RIG_RUNS:
        progress(f"H3/H4 on the rig: {run.label} (brahma run, {run.rig} rig, finger IV)")
        failed: list[str] = []
        res = run_rig(run, window_s)
        while res["exit_code"] != 0 and "--afap" not in run.args and len(failed) < 2:
            failed.append(res["outcome"])  # a real-time run the loaded machine upset: again
            progress(f"H3/H4 on the rig: {run.label}: {res['outcome']}; made again")
            res = run_rig(run, window_s)
        traces[run.label] = res["q"]
        results[run.label] = {"rig": run.rig, "options": list(run.args),
                              "exit_code": res["exit_code"], "outcome": res["outcome"],
                              "failed_attempts": failed,
                              "watchdog_events": len(res["events"]),
                              "first_events": res["events"][:3],
                              "ticks_logged": res["ticks_logged"]} | compare(res["q"], base)
        out.csv(f"h34_rig_{slug(run.label)}",
                {"t_s": t, **{f"q_{n}_rad": res["q"][:, j] for j, n in enumerate(JOINTS)}})
    out.figure(plots.rig_figure(t, base, traces, reference_grid(window_s)), "h34_rig",
               "H3 and H4 on the rig (brahma run, finger IV, half-wave sine reference): θ4 and "
               "θ5 of each rig run against the in-process classical run; right, a zoom on θ5's "
               "first rise")
    return {"reference": {k: (list(v) if isinstance(v, tuple) else v)
                          for k, v in RIG_REFERENCE.items()},
            "window_s": window_s, "runs": results}
