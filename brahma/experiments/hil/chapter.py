"""Chapter 5's HIL experiments (thesis §5.4-5.5, Fig. 5.7-5.27; spec §6, §7): H1-H4.

H1  the Appendix C servo on the discretized motor model, in real time on the executive (the
    target), half-wave sine then pulse (Fig. 5.7-5.10);
H2  one controller drives the simulated motor and a device node (`brahma device`, a separate
    process standing in for the physical Maxon motor) in lockstep (Fig. 5.13-5.19);
H3  classical HIL of finger IV with the flexible coupling (Fig. 5.21-5.23);
H4  hybrid HIL: theta5's actuator on the device node (Fig. 5.24-5.27), in the thesis's
    scheduling (separate tasks, free-running device) and in the synchronous one (one thread,
    lockstep device); phase lags by cross-correlation and the measurements of their source.

`run(out)` is what `brahma reproduce hil` calls; `run(out, HilConfig.fast())` is the reduced
variant the tests run (short windows).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from brahma.experiments.hil import report as rep
from brahma.experiments.hil.common import progress
from brahma.experiments.hil.finger import DIVISOR, H
from brahma.experiments.hil.h1h2 import MotorConfig, h1, h2
from brahma.experiments.hil.h3h4 import SEPARATE, SYNCHRONOUS, FingerConfig, h3_h4
from brahma.experiments.hil.rig import rig_section
from brahma.experiments.output import ExperimentOutput
from brahma.model.params import load_hand

CONTROLLER_PERIOD_MS = DIVISOR * H * 1e3


@dataclass(frozen=True)
class HilConfig:
    motor: MotorConfig = field(default_factory=MotorConfig)
    finger: FingerConfig = field(default_factory=FingerConfig)

    @classmethod
    def fast(cls) -> HilConfig:
        """Short windows and no decomposition runs (the tests' variant)."""
        return cls(MotorConfig(window_s=2.0, realtime=False),
                   FingerConfig(window_s=2.0, signal_scale=0.5, extra_runs=False,
                                rig_window_s=None, repeats=1))


def run(out: ExperimentOutput, config: HilConfig | None = None) -> None:
    cfg = config or HilConfig()
    hand = load_hand()
    rep.intro(out)
    rep.heading(out, "H1")
    out.metrics["H1"] = h1(out, hand, cfg.motor)
    rep.h1(out, out.metrics["H1"])
    rep.heading(out, "H2")
    out.metrics["H2"] = h2(out, hand, cfg.motor)
    rep.h2(out, out.metrics["H2"])
    rep.heading(out, "H3_H4")
    h34 = h3_h4(out, hand, cfg.finger)
    out.metrics["H3_H4"] = h34
    runs = h34["runs"]
    for joint in ("theta5", "theta4", "theta3", "theta6"):
        out.metrics[f"phase_lag_{joint}_ms"] = {
            "separate_tasks": runs[SEPARATE]["lag_ms"][joint],
            "synchronous": runs[SYNCHRONOUS]["lag_ms"][joint]}
    out.metrics["controller_period_ms"] = CONTROLLER_PERIOD_MS
    out.metrics["thesis"] = rep.THESIS
    rep.h3_h4(out, h34)
    if cfg.finger.rig_window_s is not None:
        rep.heading(out, "rig")
        out.metrics["H3_rig"] = rig_section(out, hand, cfg.finger.rig_window_s)
        rep.rig(out, out.metrics["H3_rig"])
    rep.thesis(out, out.metrics)
    rep.limits(out)
    progress("done")
