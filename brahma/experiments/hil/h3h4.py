"""H3 (classical HIL of one finger, Fig. 5.21-5.23) and H4 (hybrid: theta5's actuator on a device
node, Fig. 5.24-5.27): the runs, the phase lags by cross-correlation, and the measurements of
where the lag comes from (`finger` describes the rig and the two schedulings).

Every lag is of a run's response behind the classical HIL's in the synchronous scheduling (the
deterministic baseline), per joint, on the plant's 1 kHz grid.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from brahma.experiments.hil import plots
from brahma.experiments.hil.common import progress, slug, timing
from brahma.experiments.hil.device import DeviceSpec
from brahma.experiments.hil.finger import (
    BASE_HZ,
    MAX_LAG_S,
    FingerRun,
    FingerSetup,
    H,
    RunFaultError,
    RunSpec,
    finger_setup,
    run_finger,
)
from brahma.experiments.hil.signals import JOINTS, test_signals
from brahma.experiments.output import ExperimentOutput
from brahma.hil.phase_lag import cross_correlation_lag, rms
from brahma.model.params import HandModel

BASELINE = "classical, synchronous"
SEPARATE = "hybrid, separate tasks"
SYNCHRONOUS = "hybrid, synchronous"
NOMINAL_SYNC = "hybrid (nominal unit), synchronous"
SYNC_REALTIME = "hybrid, synchronous, real time"
ONE_THREAD = "hybrid, free device, one thread"
ESSENTIAL = (BASELINE, SYNCHRONOUS, SEPARATE)  # the chapter's comparison needs these runs


@dataclass(frozen=True)
class FingerConfig:
    window_s: float = 4.0
    signal_scale: float = 1.0
    device_seed: int = 0
    extra_runs: bool = True  # the decomposition runs (nominal unit, one thread, real time)
    rig_window_s: float | None = 3.0  # H3/H4 on the rig's processes (None: not run)
    repeats: int = 3  # runs of each clock-dependent scheduling (the median theta5 one is kept)


def run_specs(cfg: FingerConfig) -> list[RunSpec]:
    """The runs: the two H3 baselines, the two H4 schedulings, then the decomposition."""
    def dev(mode: str, unit: str = "bench-1") -> DeviceSpec:
        return DeviceSpec(mode=mode, period_s=H, unit=unit, seed=cfg.device_seed)

    specs = [RunSpec(BASELINE, "synchronous", False),
             RunSpec("classical, separate tasks", "multitask", True),
             RunSpec(SYNCHRONOUS, "synchronous", False, dev("lockstep")),
             RunSpec(SEPARATE, "multitask", True, dev("free"))]
    if cfg.extra_runs:
        specs += [RunSpec(SYNC_REALTIME, "synchronous", True,
                          dev("lockstep")),
                  RunSpec(ONE_THREAD, "synchronous", True, dev("free")),
                  RunSpec(NOMINAL_SYNC, "synchronous", False,
                          dev("lockstep", "nominal")),
                  RunSpec("hybrid (nominal unit), separate tasks", "multitask", True,
                          dev("free", "nominal"))]
    return specs


def device_clock(run: FingerRun) -> tuple[int, int] | None:
    """(origin, period) in ns of the free device's own clock: its sample of tick k is its state
    at origin + k*period; the origin is the least delayed (send stamp - k*period)."""
    if run.device_samples is None or run.device_samples[0].size < 2:
        return None
    stamps, ticks, _ = run.device_samples
    assert run.spec.device is not None
    period = round(run.spec.device.period_s * 1e9)
    return int(np.min(stamps - ticks * period)), period


def device_motion(run: FingerRun, n: int) -> np.ndarray | None:
    """The free device's motor angle (rad) at the plant's nominal tick times, interpolated in
    every sample it sent, placed at its own tick times (`device_clock`)."""
    clock = device_clock(run)
    if clock is None:
        return None
    origin, period = clock
    _, ticks, counts = run.device_samples
    order = np.argsort(ticks)
    rad = 2 * np.pi / 2000.0 * (counts[order] - counts[order][0])  # at rest before the run
    return np.interp(run.origin_ns + np.arange(n) * round(H * 1e9),
                     origin + ticks[order] * period, rad)


def lag_ms(a: np.ndarray, b: np.ndarray, dt: float = H) -> float:
    return cross_correlation_lag(a, b, dt, max_lag_s=MAX_LAG_S).lag_ms


def analyse(run: FingerRun, base: FingerRun, j5: int, ref: np.ndarray) -> dict[str, Any]:
    """Lags and RMS differences per joint behind the baseline, the tracking error against the
    references `ref` (per plant tick), and the lag sources."""
    tb, tr = base.trace, run.trace
    m = tb.q.shape[1]
    out: dict[str, Any] = {
        "executive": run.spec.executive, "realtime": run.spec.realtime,
        "device": None if run.spec.device is None else
        {"mode": run.spec.device.mode, "unit": run.spec.device.unit},
        "lag_ms": {JOINTS[j]: lag_ms(tb.q[:, j], tr.q[:, j]) for j in range(m)},
        "rms_difference_rad": {JOINTS[j]: rms(tr.q[:, j] - tb.q[:, j]) for j in range(m)},
        "rms_tracking_error_rad": {JOINTS[j]: rms(ref[:, j] - tr.q[:, j]) for j in range(m)},
        "max_abs_voltage_V": float(np.nanmax(np.abs(tr.u))),
        "counts_read_lag_ticks": run.counts_lag.histogram if run.counts_lag else {},
        "reference_samples_off": run.reference_off,
        "disturbed": disturbed(run), "timing": timing(run.run)}
    probe = tr.probe
    if run.spec.device is None or probe is None:
        return out
    read_lag = probe.read_lag_ticks()
    keys, counts = np.unique(read_lag, return_counts=True)
    mean_lag = float(np.mean(read_lag))
    motor_lag = lag_ms(tb.theta_m[:, j5], tr.theta_m[:, j5])  # of the reading the plant holds
    out |= {"theta5_lag_ms": out["lag_ms"]["theta5"], "held_motor_angle_lag_ms": motor_lag,
            "device_sample_read_lag_ticks": dict(zip(keys.tolist(), counts.tolist(),
                                                     strict=True)),
            "device_sample_read_lag_mean_ticks": mean_lag,
            "predicted_read_lag_ms": mean_lag * H * 1e3,
            "held_readings": int(np.sum(probe.held)),
            "lockstep_mismatches": probe.mismatches() if run.spec.lockstep else None}
    s = run.device_summary or {}
    out["device_node"] = {k: s.get(k) for k in ("ticks", "frames", "replies", "watchdog_trips")}
    out["device_node"]["loop"] = s.get("loop")
    wait = (probe.read_ns - probe.start_ns) * 1e-9
    if run.spec.lockstep:
        # in lockstep the sample read at tick k is the device's state at k: by construction
        out |= {"device_motion_lag_ms": motor_lag,
                "used_sample_delay_ms": out["predicted_read_lag_ms"],
                "used_sample_delay_plus_device_motion_lag_ms": motor_lag,
                "predicted_read_lag_plus_age_ms": out["predicted_read_lag_ms"],
                "reply_wait_ms": {"p50": float(np.percentile(wait, 50) * 1e3),
                                  "p99": float(np.percentile(wait, 99) * 1e3)}}
        return out
    n = tr.t.size
    tick_ns = round(H * 1e9)
    release = run.origin_ns + np.arange(n) * tick_ns
    age = probe.sample_ages_s()
    motion = device_motion(run, n)
    motion_lag = None if motion is None else lag_ms(tb.theta_m[:, j5], motion)
    clock = device_clock(run)
    used = probe.own_tick >= 0
    delay_ms = None if clock is None else float(np.mean(
        release[used] - (clock[0] + probe.own_tick[used] * clock[1])) * 1e-6)
    dac = ((s.get("link") or {}).get("received") or {}).get("dac") or {}
    one_way = (((dac.get("streams") or {}).get("1") or {}).get("latency") or {}).get("mean_s")
    out |= {
        "device_motion_lag_ms": motion_lag,
        "sample_age_at_read_ms": {"mean": float(np.mean(age) * 1e3),
                                  "p50": float(np.percentile(age, 50) * 1e3),
                                  "p99": float(np.percentile(age, 99) * 1e3)},
        "read_after_tick_ms": float(np.mean((probe.start_ns - release) * 1e-9) * 1e3),
        "used_sample_delay_ms": delay_ms,
        "used_sample_delay_plus_device_motion_lag_ms":
            None if delay_ms is None or motion_lag is None else delay_ms + motion_lag,
        "predicted_read_lag_plus_age_ms": out["predicted_read_lag_ms"] + float(np.mean(age))
        * 1e3,
        "dac_one_way_ms": None if one_way is None else one_way * 1e3,
        "dac_hold_in_device_ms": 0.5 * run.spec.device.period_s * 1e3}
    return out


def h3_h4(out: ExperimentOutput, hand: HandModel, cfg: FingerConfig) -> dict[str, Any]:
    setup: FingerSetup = finger_setup(hand, test_signals(cfg.signal_scale))
    j5 = setup.physical_index
    t = np.arange(round(cfg.window_s * BASE_HZ)) * H
    ref = setup.signals.sampled(t)
    runs: dict[str, FingerRun] = {}
    repeats: dict[str, list[dict[str, Any]]] = {}
    failed: dict[str, str] = {}
    for spec in run_specs(cfg):
        progress(f"H3/H4 {spec.label}: {spec.executive} executive, "
                 f"{'real time' if spec.realtime else 'as fast as possible'}"
                 + ("" if spec.device is None else f", device {spec.device.mode} "
                    f"({spec.device.unit})"))
        if not spec.realtime:
            runs[spec.label] = run_finger(setup, spec, cfg.window_s)
        else:  # clock-dependent (with the rig's coupling, a lockstep device too)
            try:
                runs[spec.label], repeats[spec.label] = _median_repeat(setup, spec, cfg,
                                                                       runs[BASELINE])
            except RunFaultError as e:
                if spec.label in ESSENTIAL:
                    raise
                failed[spec.label] = str(e)
                continue
        _write_csv(out, runs[spec.label], ref)
    base = runs[BASELINE]
    results = {label: analyse(run, base, j5, ref) for label, run in runs.items()}
    if SYNC_REALTIME in runs:  # lockstep: the same run, unless late ticks changed it
        results[SYNC_REALTIME]["max_abs_difference_to_as_fast_as_possible_rad"] = float(
            np.max(np.abs(runs[SYNC_REALTIME].trace.q - runs[SYNCHRONOUS].trace.q)))
    for label, summary in repeats.items():
        results[label]["repeats"] = summary
    _figures(out, setup, runs, results, t, ref, cfg)
    return {"finger": "IV", "physical_joint": "IV_theta5", "window_s": cfg.window_s,
            "eigenvalues": "nominal {-40, -50, -60} x 4", "coupling": "flexible",
            "gain_cond_V": setup.design.cond_V, "runs": results, "failed_runs": failed,
            "signals": {JOINTS[j]: [{"amplitude_rad": mv.amplitude, "start_s": mv.start,
                                     "rise_s": mv.rise, "hold_s": mv.hold} for mv in ms]
                        for j, ms in enumerate(setup.signals.moves)}}


def _median_repeat(setup: FingerSetup, spec: RunSpec, cfg: FingerConfig, base: FingerRun
                   ) -> tuple[FingerRun, list[dict[str, Any]]]:
    """`cfg.repeats` runs of a clock-dependent spec; the one with the median theta5 lag, and a
    summary of each (a loaded machine can stall one run: the median is the typical one). A run
    that faults (e.g. its device stalled past the stale limit) is recorded and made again, up
    to two extra attempts; RunFaultError if none completes."""
    j5 = setup.physical_index
    reps: list[FingerRun] = []
    faults: list[str] = []
    while len(reps) < cfg.repeats and len(faults) <= 2:
        try:
            run = run_finger(setup, spec, cfg.window_s)
            if spec.device is not None and np.ptp(run.trace.theta_m[:, j5]) == 0.0:
                raise RunFaultError(f"{spec.label}: the device's angle never changed: no "
                                    "device reading moved the plant (a stalled device link)")
            reps.append(run)
        except RunFaultError as e:
            faults.append(str(e).splitlines()[0])
            progress(f"H3/H4 {spec.label}: fault, made again ({faults[-1]})")
    if not reps:
        raise RunFaultError(f"{spec.label}: every attempt faulted: {faults}")
    lags = [lag_ms(base.trace.q[:, j5], r.trace.q[:, j5]) for r in reps]
    chosen = int(np.argsort(lags)[len(lags) // 2])
    summary = [{"theta5_lag_ms": lag, "theta4_lag_ms": lag_ms(base.trace.q[:, 1], r.trace.q[:, 1]),
                "disturbed": disturbed(r), "chosen": i == chosen}
               for i, (r, lag) in enumerate(zip(reps, lags, strict=True))]
    summary += [{"fault": f} for f in faults]
    return reps[chosen], summary


def disturbed(run: FingerRun) -> str | None:
    """Why a real-time run's timing was far from its schedule, or None: a task's wake-up
    latency p99 above its own period (the machine stalled it). Lockstep runs too: the rig's
    hybrid coupling holds the device's previous reading on a late tick, so their values
    depend on the clock as well."""
    if not run.run.realtime:
        return None
    why = []
    for r in run.run.reports():
        period_us = r.divisor * H * 1e6
        if r.latency is not None and r.latency.p99_s * 1e6 > period_us:
            why.append(f"{r.name} wake-up latency p99 {r.latency.p99_s * 1e3:.1f} ms")
    return "; ".join(why) or None


def _write_csv(out: ExperimentOutput, run: FingerRun, ref: np.ndarray) -> None:
    tr = run.trace
    cols: dict[str, np.ndarray] = {"t_s": tr.t}
    for j, name in enumerate(JOINTS):
        cols[f"ref_{name}_rad"] = ref[:, j]
    for j, name in enumerate(JOINTS):
        cols[f"q_{name}_rad"] = tr.q[:, j]
    for j, name in enumerate(JOINTS):
        cols[f"motor_{name}_rad"] = tr.theta_m[:, j]
    cols["device_sample_tick"] = (np.full(tr.t.size, -1) if tr.probe is None
                                  else tr.probe.own_tick)
    label = slug(run.spec.label)
    out.csv(f"h34_{label}", cols)
    out.csv(f"h34_{label}_controller",
            {"t_s": tr.tc, **{f"u_{n}_V": tr.u[:, j] for j, n in enumerate(JOINTS)},
             **{f"measured_{n}_rad": tr.measured[:, j] for j, n in enumerate(JOINTS)}})


def _figures(out: ExperimentOutput, setup: FingerSetup, runs: dict[str, FingerRun],
             results: dict[str, Any], t: np.ndarray, ref: np.ndarray,
             cfg: FingerConfig) -> None:
    j5 = setup.physical_index
    eta = setup.encoder.gear_ratio
    out.figure(plots.signals_figure(t, ref), "fig_5_22_test_signals",
               "Test signals θ3…θ6 of finger IV (Fig. 5.22; the project's choice: staggered "
               "minimum-jerk moves, then a grasp)")
    out.figure(plots.joints_figure(runs[BASELINE], ref, "H3 classical HIL, one finger "
                                   "(flexible coupling), synchronous scheduling"),
               "fig_5_23_h3", "H3 (Fig. 5.23): joint responses θ3…θ6 (references dotted)")
    out.figure(plots.joints_figure(runs[SEPARATE], ref, "H4 hybrid HIL, θ5 actuator on the "
                                   "device node, separate tasks"),
               "fig_5_25_h4", "H4 (Fig. 5.25): joint responses with the θ5 actuator on the "
               "device node (separate tasks, as the thesis)")
    hybrid = [runs[SEPARATE], runs[SYNCHRONOUS]]
    out.figure(plots.theta5_figure(hybrid, ref, j5, eta), "fig_5_26_h4_theta5",
               "H4 (Fig. 5.26): input, motor output-shaft angle θm/η (the device's sample "
               "the simulation holds) and joint θ5")
    lags = {label: list(r["lag_ms"].values()) for label, r in results.items()}
    half = 0.012 * cfg.signal_scale  # s each side of the middle of a rise
    zooms = [(ms[0].start + ms[0].rise / 2 - half, ms[0].start + ms[0].rise / 2 + half)
             for ms in setup.signals.moves]
    out.figure(plots.compare_figure(runs[BASELINE], hybrid, lags, zooms), "fig_5_27_compare",
               "H3 vs H4 (Fig. 5.27): classical HIL solid, hybrid dashed; right, ±12 ms around "
               "the middle of each joint's first rise, where a lag shows as a horizontal shift")
    with_device = [r for r in runs.values() if r.spec.device is not None
                   and r.spec.device.unit != "nominal" and not (r.spec.lockstep
                                                                and r.spec.realtime)]
    breakdown = {r.spec.label: results[r.spec.label] for r in with_device}
    out.figure(plots.lag_sources_figure(with_device, breakdown), "h4_lag_sources",
               "Where θ5's lag comes from: how many ticks old the reading the simulation uses "
               "is (held over late ticks), the age of the device's sample at the hybrid "
               "coupling's read, and the measured lag against the predicted ones")
