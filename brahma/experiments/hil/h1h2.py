"""H1 (Fig. 5.7-5.10) and H2 (Fig. 5.13-5.19) of the HIL chapter: runs, metrics, CSVs, figures.

H1: the Appendix C servo on the discretized motor model, in real time on the executive, the
half-wave sine (15 rad, 5 rad/s) then the pulse (15 rad, period 2 s), one window each.
H2: the same controller drives the simulated motor and the device node (lockstep) together:
RMS difference and lag between them, and which of the device's differences make them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from brahma.experiments.control import appendix_c as appc
from brahma.experiments.hil import plots
from brahma.experiments.hil.common import progress, timing
from brahma.experiments.hil.device import DeviceSpec
from brahma.experiments.hil.device_replica import one_difference_models, replica
from brahma.experiments.hil.motor import H, MotorRun, run_motor_rig
from brahma.experiments.output import ExperimentOutput
from brahma.hil.phase_lag import cross_correlation_lag, rms
from brahma.io.sim import bench_motor as dm
from brahma.model.params import HandModel
from brahma.rates import CONTROLLER_PERIOD_S

TS = CONTROLLER_PERIOD_S
MAX_LAG_S = 0.3
REFERENCE_TITLES = {"sine": "half-wave sine, 15 rad, 5 rad/s",
                    "pulse": "pulse, 15 rad, period 2 s"}


@dataclass(frozen=True)
class MotorConfig:
    window_s: float = 4.0
    realtime: bool = True
    device_seed: int = 0


def reference_function(name: str) -> Callable[[float], float]:
    ref = appc.REFERENCES[name]
    return lambda t: float(ref(np.array(t)))


def tracking_metrics(run: MotorRun, motor: int = 0) -> dict[str, Any]:
    """RMS/max error (controller's samples), lag of the position behind the reference
    (cross-correlation), peak and saturated voltage, peak motor torque (H1)."""
    c = run.controller
    e = c.reference - c.theta[:, motor]
    lag = (cross_correlation_lag(c.reference, c.theta[:, motor], TS, max_lag_s=MAX_LAG_S)
           if np.ptp(c.reference) > 0 else None)  # a window inside one pulse: no lag
    out = {"rms_error_rad": rms(e), "max_abs_error_rad": float(np.max(np.abs(e))),
           "lag_ms": None if lag is None else lag.lag_ms,
           "lag_coefficient": None if lag is None else lag.coefficient,
           "peak_voltage_V": float(np.max(np.abs(c.u[:, motor]))),
           "saturation_fraction": float(np.mean(np.abs(c.u[:, motor]) >= plots.U_MAX - 1e-9))}
    if motor == 0:
        out["peak_torque_mNm"] = float(np.max(np.abs(run.motor.torque)) * 1e3)
    return out


def h1(out: ExperimentOutput, hand: HandModel, cfg: MotorConfig) -> dict[str, Any]:
    metrics: dict[str, Any] = {}
    for name, title in REFERENCE_TITLES.items():
        progress(f"H1 {name}: Appendix C servo on the motor model, "
                 f"{'real time' if cfg.realtime else 'as fast as possible'}")
        run = run_motor_rig(hand, reference_function(name), cfg.window_s, name,
                            realtime=cfg.realtime)
        c, m = run.controller, run.motor
        grid = np.arange(c.t.size) * TS
        offline = appc.run_motor(hand, appc.REFERENCES[name](grid), name)
        metrics[name] = {
            **tracking_metrics(run),
            "max_abs_difference_to_offline_rad": float(np.max(np.abs(offline.theta
                                                                     - c.theta[:, 0]))),
            "counts_read_lag_ticks": run.counts_lag.histogram if run.counts_lag else {},
            "timing": timing(run.run)}
        out.csv(f"h1_{name}_controller", {"t_s": c.t, "reference_rad": c.reference,
                                          "theta_encoder_rad": c.theta[:, 0],
                                          "error_rad": c.reference - c.theta[:, 0],
                                          "u_V": c.u[:, 0]})
        out.csv(f"h1_{name}_motor", {"t_s": m.t, "theta_rad": m.theta, "omega_rad_s": m.omega,
                                     "volts_V": m.volts, "torque_Nm": m.torque})
        out.figure(plots.h1_figure(run, f"H1, {title}: Appendix C servo on the motor model "
                                        "in real time"),
                   f"fig_5_10_h1_{name}",
                   f"H1 (Fig. 5.9-5.10), {title}: position and reference, error, motor voltage, "
                   "motor torque")
    return metrics


def h2(out: ExperimentOutput, hand: HandModel, cfg: MotorConfig) -> dict[str, Any]:
    spec = DeviceSpec(mode="lockstep", period_s=H, load="inertia", seed=cfg.device_seed)
    actual, _ = spec.model(hand)
    nominal, _ = dm.build_named("nominal", tolerance=False, load=spec.load,
                                load_inertia=spec.load_inertia, hand=hand)
    metrics: dict[str, Any] = {
        "device": {"unit": actual.unit, "load": actual.load.name, "mode": spec.mode,
                   "period_s": spec.period_s,
                   "differences": {k: {"nominal": a, "device": b}
                                   for k, (a, b) in actual.differences().items()},
                   "friction_Nm": {"coulomb": actual.friction.coulomb,
                                   "static": actual.friction.static},
                   "backlash_rad": actual.backlash, "amp_offset_V": actual.amp_offset_v,
                   "amp_gain": actual.amp_gain}}
    attribution: dict[str, Any] = {}
    for name, title in REFERENCE_TITLES.items():
        progress(f"H2 {name}: one controller, simulated motor + device node in lockstep")
        ref = reference_function(name)
        run = run_motor_rig(hand, ref, cfg.window_s, name, device=spec, realtime=cfg.realtime)
        c = run.controller
        sim, phys = c.theta[:, 0], c.theta[:, 1]
        rep_theta, _ = replica(actual, ref, c.t.size, TS, spec.period_s)
        lag = cross_correlation_lag(sim, phys, TS, max_lag_s=MAX_LAG_S)
        s = run.device_summary or {}
        metrics[name] = {
            "simulated": tracking_metrics(run, 0), "physical": tracking_metrics(run, 1),
            "rms_difference_rad": rms(phys - sim),
            "max_abs_difference_rad": float(np.max(np.abs(phys - sim))),
            "lag_physical_behind_simulated_ms": lag.lag_ms, "lag_coefficient": lag.coefficient,
            "rms_voltage_difference_V": rms(c.u[:, 1] - c.u[:, 0]),
            "lockstep_mismatches": run.lockstep_mismatches,
            "replica_max_abs_difference_rad": float(np.max(np.abs(rep_theta - phys))),
            "device_node": {k: s.get(k) for k in ("frames", "replies", "ticks", "sync_frames",
                                                  "bad_frames", "watchdog_trips")}
            | {"reply_latency": (s.get("loop") or {}).get("latency")},
            "timing": timing(run.run)}
        attribution[name] = {}
        for label, model in one_difference_models(actual, nominal).items():
            th, _ = replica(model, ref, c.t.size, TS, spec.period_s)
            attribution[name][label] = {
                "rms_difference_rad": rms(th - sim),
                "lag_ms": cross_correlation_lag(sim, th, TS, max_lag_s=MAX_LAG_S).lag_ms}
        out.csv(f"h2_{name}", {"t_s": c.t, "reference_rad": c.reference,
                               "theta_simulated_rad": sim, "theta_physical_rad": phys,
                               "u_simulated_V": c.u[:, 0], "u_physical_V": c.u[:, 1]})
        fig = "fig_5_14_15_h2_sine" if name == "sine" else "fig_5_18_19_h2_pulse"
        nums = "5.13-5.15" if name == "sine" else "5.17-5.19"
        out.figure(plots.h2_figure(run, f"H2, {title}: one controller, simulated and physical "
                                        "motor"), fig,
                   f"H2 (Fig. {nums}), {title}: reference, simulated and physical response; "
                   "both control voltages; their difference")
    metrics["attribution"] = attribution
    out.figure(plots.attribution_figure(attribution), "h2_attribution",
               "H2: RMS difference to the simulated motor of device models that differ from "
               "the nominal one in one respect (offline replicas of the lockstep loop)")
    return metrics
