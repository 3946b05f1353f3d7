"""The chapter's sections and `run`: Chapter 4 (§4.3-4.7, Fig. 4.3-4.23) and the Appendix C
servo run (Fig. 5.9-5.10).

The multivariable servo (Eq. 4.4-4.8) with K from eigenstructure assignment (Eq. 4.12-4.15) on
the 3-finger model (III, IV, V; rigid coupling, reduced armature, hand vertical), run:
- on the nonlinear plant with the continuous servo, integrated offline by BDF (the main
  results, as the thesis's offline simulation);
- on the nonlinear plant with the discrete servo at Ts = 4 ms (the generated code's rate);
- on the linear model, exactly (matrix exponential).
Voltage limit off (as the thesis designed and simulated), then on (±10 V, with and without
the servo's anti-windup). Then: the fastest minimum-jerk move within ±10 V
(`brahma.control.trajectory_limits`), the Appendix C single-motor servo, and LQR designs on
the same model. The scenario table is `control.setup.SCENARIOS`.
"""

from __future__ import annotations

import sys
import time
from dataclasses import asdict, replace

import numpy as np
from scipy.optimize import brentq

from brahma.control.eigsets import THESIS_EIGENVALUE_SETS
from brahma.control.trajectory_limits import fastest_duration, move_reference, peak_voltage
from brahma.experiments.control import appendix_c as appc
from brahma.experiments.control import lqr, plots
from brahma.experiments.control.metrics import (
    DEFINITIONS,
    agreement,
    band_for_settling,
    eigenvalue_groups,
    lag_chain_settling,
    lag_chain_step,
    scenario_metrics,
    window_settling,
)
from brahma.experiments.control.report import write_report
from brahma.experiments.control.setup import (
    GRASP,
    NMM,
    SCENARIOS,
    STEP_EQ_4_17,
    STEP_UNCERTAIN,
    THESIS,
    U_MAX,
    ControlSetup,
    Reference,
    build_setup,
)
from brahma.experiments.control.sim import (
    ClosedLoopRun,
    simulate_bdf,
    simulate_discrete,
    simulate_linear,
)
from brahma.experiments.output import ExperimentOutput
from brahma.rates import CONTROLLER_PERIOD_S
from brahma.sim.integrators import zoh_matrices

DT = 1e-3  # s, output grid of the continuous runs
DT_MOVE = 5e-4  # s, grid of the fastest-duration search and its runs
TS = CONTROLLER_PERIOD_S  # s, the discrete servo (Appendix C's generated code)
FIGURE_SCENARIOS = ("step", "pulse", "sine", "grasp")
SET_NAMES = ("set1", "set2", "set3")
ANTI_WINDUP = ("conditional", "back_calculation")
FASTEST_CASES = {"grasp move, nominal set": ("nominal", GRASP),
                 "Eq. 4.17 move, set 3": ("set3", STEP_EQ_4_17)}
LQR_Q_Z = (1e3, 3e3, 1e4, 3e4, 1e5, 3e5, 1e6, 3e6, 1e7, 3e7, 1e8)
EIG_STARTS = (10, 15, 20, 30, 40, 50, 60, 70, 80)
POLE_MULTIPLICITIES = (1, 2, 3, 6, 12)


def _progress(msg: str) -> None:
    print(f"control: {time.strftime('%H:%M:%S')} {msg}", file=sys.stderr, flush=True)


def _grid(horizon: float, dt: float = DT) -> np.ndarray:
    return np.arange(round(horizon / dt) + 1) * dt


def _csv(out: ExperimentOutput, setup: ControlSetup, name: str, nl: ClosedLoopRun,
         lin: ClosedLoopRun) -> None:
    cols: dict[str, np.ndarray] = {"t_s": nl.t}
    for j, joint in enumerate(setup.joint_names):
        cols[f"{joint}_ref_rad"] = nl.ref[:, j]
        cols[f"{joint}_rad"] = nl.q[:, j]
        cols[f"{joint}_linear_rad"] = lin.q[:, j]
        cols[f"{joint}_rate_rad_s"] = nl.v[:, j]
        cols[f"{joint}_V"] = nl.u[:, j]
        cols[f"{joint}_drive_torque_Nmm"] = nl.tau_drive[:, j] * NMM
    out.csv(f"control_{name}", cols)


def chapter4(out: ExperimentOutput, setup: ControlSetup) -> tuple[dict, list]:
    """The scenarios without saturation: nonlinear BDF, discrete 4 ms, linear."""
    runs, m = {}, {}
    for name, sc in SCENARIOS.items():
        _progress(f"scenario {name}")
        ref, t = sc.reference(), _grid(sc.horizon)
        nl = simulate_bdf(setup, sc.eig_set, ref, t)
        lin = simulate_linear(setup, sc.eig_set, ref, t)
        disc = simulate_discrete(setup, sc.eig_set, ref, sc.horizon, Ts=TS)
        runs[name] = (nl, lin, disc)
        m[name] = {"title": sc.title, "eig_set": sc.eig_set, "t0_s": sc.t0,
                   "horizon_s": sc.horizon,
                   "nonlinear_bdf": scenario_metrics(nl, sc),
                   "nonlinear_discrete_4ms": scenario_metrics(disc, sc),
                   "linear": scenario_metrics(lin, sc),
                   "nonlinear_vs_linear": agreement(nl, lin)}
        _csv(out, setup, name, nl, lin)
    out.metrics["scenarios"] = m
    figs = []
    for name in FIGURE_SCENARIOS:
        nl, lin, _ = runs[name]
        figs.append((lambda n=name, a=nl, b=lin: plots.scenario_figure(setup, SCENARIOS[n], a, b),
                     f"fig_{name}", f"{SCENARIOS[name].title}: angles, errors, rates, drive "
                     "torques, voltages and the nonlinear-minus-linear angle difference"))
    nl, lin, disc = runs["step"]
    worst = m["step"]["nonlinear_bdf"]["peak_voltage_V_joint"]
    figs.append((lambda: plots.discrete_figure(setup, (nl, disc, lin), worst),
                 "fig_step_discrete", "Step: continuous servo (BDF) vs discrete servo at 4 ms "
                 "vs linear model, worst joint"))
    return runs, figs


def saturation(out: ExperimentOutput, setup: ControlSetup, runs: dict) -> list:
    """The same scenarios with ±10 V active (continuous servo, BDF; and the discrete servo at
    4 ms). Where the unsaturated command exceeds 10 V, the servo's anti-windup variants too:
    back-calculation in both forms, the conditional one (a switching law) discrete only."""
    m, cases = {}, {}
    for name, sc in SCENARIOS.items():
        _progress(f"saturation on: {name}")
        ref, t = sc.reference(), _grid(sc.horizon)
        sat = simulate_bdf(setup, sc.eig_set, ref, t, u_max=U_MAX, label="±10 V (BDF)")
        entry = {"bdf": {"none": scenario_metrics(sat, sc)}, "discrete_4ms": {}}
        free = out.metrics["scenarios"][name]["nonlinear_bdf"]
        saturating = free["saturation_fraction"] > 0
        variants = [replace(runs[name][0], label="limit off (BDF)"), sat]
        if saturating:
            bc = simulate_bdf(setup, sc.eig_set, ref, t, u_max=U_MAX,
                              anti_windup="back_calculation",
                              label="±10 V, back-calculation (BDF)")
            entry["bdf"]["back_calculation"] = scenario_metrics(bc, sc)
            variants.append(bc)
        for aw in ("none", *ANTI_WINDUP) if saturating else ("none",):
            d = simulate_discrete(setup, sc.eig_set, ref, sc.horizon, Ts=TS, u_max=U_MAX,
                                  anti_windup=aw, label=f"±10 V, 4 ms, anti-windup {aw}")
            entry["discrete_4ms"][aw] = scenario_metrics(d, sc)
            variants.append(d)
        if saturating:
            cases[sc.title.split(" (")[0]] = (variants, free["peak_voltage_V_joint"], sc.t0)
        m[name] = entry
    out.metrics["saturation_on"] = m
    if not cases:
        return []
    return [(lambda: plots.saturation_figure(setup, cases), "fig_saturation",
             "Voltage limit ±10 V on: worst joint of each scenario whose unsaturated command "
             "exceeds 10 V, without and with anti-windup")]


def settling_gap(out: ExperimentOutput, setup: ControlSetup, runs: dict) -> list:
    """§4.7's 10-20 % gap: heuristic 2π/|λmin| vs exact settling, nonlinear vs linear, the
    sampled servo, and the band at which the exact response gives the thesis's times."""
    rows = {}
    for name in SET_NAMES:
        poles = eigenvalue_groups(THESIS_EIGENVALUE_SETS[name])
        lam_min = min(abs(p) for p in poles)
        sc = SCENARIOS[name]
        nl, lin, disc = runs[name]
        w = sc.settling_windows()[0]
        k = lin.t >= sc.t0
        y = (lin.q[k] / np.array(sc.amplitude))  # normalized linear response
        exact = lag_chain_step(poles, lin.t[k] - sc.t0)
        thesis = THESIS["set_settling_s"][name]
        rows[name] = {
            "eigenvalue_groups": poles,
            "heuristic_2pi_over_lmin_s": 2 * np.pi / lam_min,
            "thesis_expected_s": THESIS["set_expected_s"][name],
            "thesis_s": thesis,
            "exact_2pct_s": lag_chain_settling(poles, 0.02),
            "linear_run_2pct_s": float(window_settling(lin, w).max()),
            "nonlinear_bdf_2pct_s": float(window_settling(nl, w).max()),
            "discrete_4ms_2pct_s": float(window_settling(disc, w).max()),
            "exact_0p5pct_s": lag_chain_settling(poles, 0.005),
            "band_matching_thesis": band_for_settling(poles, thesis),
            "linear_vs_lag_chain_max_dev": float(np.abs(y - exact[:, None]).max()),
            "single_pole_2pct_s": lag_chain_settling([poles[0]], 0.02),
        }
    multiples = {str(k): lag_chain_settling([-1.0] * k, 0.02) for k in POLE_MULTIPLICITIES}
    out.metrics["settling_gap"] = {
        "sets": rows,
        "kfold_pole_2pct_settling_times_abs_lambda": multiples,
        "two_pi": 2 * np.pi,
        "definition": "exact = unit-step response of prod(-l)/(s - l) over the distinct "
                      "eigenvalues of the set (the closed loop is non-defective, so every "
                      "joint responds with exactly this third-order lag chain)",
    }
    bands = (0.02, float(np.mean([r["band_matching_thesis"] for r in rows.values()])))
    data = {n: (*runs[n][:2], SCENARIOS[n]) for n in SET_NAMES}
    return [(lambda: plots.settling_figure(setup, data, THESIS["set_settling_s"],
                                           THESIS["set_expected_s"], bands),
             "fig_4_21_4_23_sets",
             "Fig. 4.21-4.23: errors for the eigenvalue sets 1, 2, 3 (top) and the worst joint's "
             "normalized error with the 2 % band and the mean thesis-matching band (bottom)")]


def fastest(out: ExperimentOutput, setup: ControlSetup) -> list:
    """Shortest minimum-jerk move within ±10 V, found on the linear loop, checked on the
    nonlinear plant (BDF, limit not applied) at T* and at 0.9 T*."""
    m, cases = {}, {}
    u0 = setup.lin.u0
    for title, (eig_set, move) in FASTEST_CASES.items():
        _progress(f"fastest duration: {title}")
        K = setup.design(eig_set).K
        res = fastest_duration(move, setup.aug, K, u_max=U_MAX, u_offset=u0, dt=DT_MOVE)
        sig = fastest_duration(move, setup.aug, K, u_max=U_MAX, u_offset=u0, dt=DT_MOVE,
                               profile="sigmoid")
        entry = {"eig_set": eig_set, "move_rad": list(move), "minimum_jerk": asdict(res),
                 "sigmoid_cubic": asdict(sig)}
        T = res.duration
        shown = {}
        for key, dur in (("at", T), ("faster", 0.9 * T)):
            ref = Reference(lambda t, d=dur, mv=move: move_reference(t, mv, d), (dur,))
            t = _grid(dur + 0.4, DT_MOVE)
            lin = simulate_linear(setup, eig_set, ref, t)
            nl = simulate_bdf(setup, eig_set, ref, t)
            shown[key] = (dur, lin, nl)
            entry[key] = {"duration_s": dur,
                          "linear_peak_V": float(np.abs(lin.u).max()),
                          "nonlinear_peak_V": float(np.abs(nl.u).max()),
                          "nonlinear_within_limit": bool(np.abs(nl.u).max() <= U_MAX)}
        durations = list(np.linspace(0.2, 3.0, 29) * T) if T > 0 else []
        peaks = [peak_voltage(setup.aug, K, move, d, u_offset=u0, dt=DT_MOVE)
                 for d in durations]
        entry["scan"] = {"durations_s": durations, "peak_V": peaks,
                         "monotone_decreasing": bool(np.all(np.diff(peaks) <= 1e-9))}
        cases[title] = {**shown, "scan": (durations, peaks, T)}
        m[title] = entry
    for name in ("nominal", "set1"):
        res = fastest_duration(STEP_EQ_4_17, setup.aug, setup.design(name).K, u_max=U_MAX,
                               u_offset=u0, dt=DT_MOVE)
        m[f"Eq. 4.17 move, {name}"] = {"eig_set": name, "minimum_jerk": asdict(res)}
    out.metrics["fastest_duration"] = m
    return [(lambda: plots.fastest_figure(cases), "fig_fastest_move",
             "Fastest minimum-jerk move within ±10 V: all voltages at T* and at 0.9 T*, and the "
             "peak voltage against the duration")]


def appendix_c(out: ExperimentOutput, setup: ControlSetup) -> list:
    _progress("Appendix C servo")
    hand = setup.hand
    t = appc.time_grid()
    m = {"setup": {"Ts_s": appc.TS, "duration_s": appc.DURATION,
                   "amplitude_rad": appc.AMPLITUDE, "omega_rad_s": appc.OMEGA,
                   "pulse_period_s": appc.PULSE_PERIOD, **appc.poles(hand)}}
    figs = []
    for key, fn in appc.REFERENCES.items():
        ref = fn(t)
        runs = (appc.run_motor(hand, ref, "motor (rotor + gearhead), ZOH-exact"),
                appc.run_finger(hand, ref, "motor + finger III θ4 (nonlinear, RK4 1 ms)"))
        m[key] = {"motor": appc.run_metrics(runs[0], fn), "finger": appc.run_metrics(runs[1], fn)}
        fig_no = "5_9" if key == "sine" else "5_10"
        what = "half-wave sine 15 rad, 5 rad/s" if key == "sine" else "pulse 15 rad, period 2 s"
        figs.append((lambda r=runs, w=what: plots.appendix_c_figure(
            r, f"Appendix C servo, {w}, Ts = 4 ms"), f"fig_{fig_no}_appendix_c_{key}",
            f"Fig. {fig_no.replace('_', '.')}: Appendix C servo on the motor model, {what}: "
            "position vs reference, error, voltage, motor torque"))
        out.csv(f"appendix_c_{key}", {"t_s": t, "ref_rad": ref, "motor_rad": runs[0].theta,
                                      "motor_V": runs[0].u,
                                      "motor_torque_mNm": runs[0].torque * 1e3,
                                      "finger_motor_rad": runs[1].theta,
                                      "finger_V": runs[1].u})
    out.metrics["appendix_c"] = m
    return figs


def lqr_comparison(out: ExperimentOutput, setup: ControlSetup) -> list:
    _progress("LQR comparison")
    lq = lqr.lqr_family(setup, LQR_Q_Z)
    eig = lqr.eig_family(setup, EIG_STARTS)
    named = [{"name": n, **lqr.score(setup, setup.design(n).K)} for n in ("set1", "nominal",
                                                                          "set3")]
    out.metrics["lqr"] = {"lqr_family": lq, "eigenstructure_family": eig, "thesis_sets": named,
                          "definition": lqr.__doc__.strip()}
    return [(lambda: plots.lqr_figure(lq, eig, named), "fig_lqr_energy",
             "Control energy against settling time: LQR and eigenstructure designs")]


def _discrete_equivalent(setup: ControlSetup, eig_set: str) -> str:
    """Range of ln(z)/Ts over the eigenvalues z of the sampled linear loop: ZOH plant, the
    discrete servo with forward-Euler integrators (`ServoController.step`) at TS."""
    m, K = setup.lin.model, setup.design(eig_set).K
    Ad, Bd = zoh_matrices(m.A, m.B, TS)
    K1, K2 = K[:, : m.n], K[:, m.n:]
    F = np.block([[Ad + Bd @ K1, Bd @ K2], [-TS * m.E, np.eye(m.m)]])
    s = np.log(np.linalg.eigvals(F).astype(complex)) / TS
    return (f"Re {s.real.min():.1f} to {s.real.max():.1f}, |Im| <= "
            f"{np.abs(s.imag).max():.1f} rad/s")


def explanations(out: ExperimentOutput, setup: ControlSetup, runs: dict) -> None:
    """Measurements behind the differences from the thesis (see report.md)."""
    nl = runs["step"][0]
    d = setup.plant.drive
    mv = out.metrics["scenarios"]["step"]["nonlinear_bdf"]
    j = mv["peak_voltage_V_joint"]
    k = int(np.argmax(np.abs(nl.u[:, j])))
    back_emf = d.back_emf_constant * d.ratio * nl.v[k, j]
    jt = mv["peak_torque_Nmm_joint"]
    kt = int(np.argmax(np.abs(nl.tau_drive[:, jt])))
    armature = setup.plant.pin_model.armature[jt] * nl.a[kt, jt]
    poles = eigenvalue_groups(THESIS_EIGENVALUE_SETS["nominal"])
    t = np.linspace(0.0, 0.3, 300001)
    rate_per_rad = float(np.max(np.gradient(lag_chain_step(poles, t), t)))
    w = 5.0
    phase_delay = float(sum(np.arctan(w / abs(p)) for p in poles) / w)
    scale = brentq(lambda c: sum(np.arctan(w / (c * abs(p))) for p in poles) / w
                   - THESIS["sine_lag_s"], 0.05, 1.0)
    out.metrics["explanations"] = {
        "discrete_equivalent_eigenvalues": {n: _discrete_equivalent(setup, n) for n in SET_NAMES},
        "step_peak_voltage_joint": setup.joint_names[j],
        "step_peak_voltage_back_emf_V": float(back_emf),
        "step_peak_voltage_resistive_V": float(nl.u[k, j] - back_emf),
        "step_scale_to_reach_10V": float(U_MAX / mv["peak_voltage_V"]),
        "step_peak_torque_joint": setup.joint_names[jt],
        "step_peak_torque_armature_share": float(armature / nl.tau_drive[kt, jt]),
        "reflected_motor_inertia_kgm2": float(setup.plant.pin_model.armature[jt]),
        "nominal_peak_rate_per_rad_step": rate_per_rad,
        "nominal_sine_phase_delay_s": phase_delay,
        "nominal_group_delay_s": float(sum(1.0 / abs(p) for p in poles)),
        "eigenvalue_scale_for_thesis_sine_lag": float(scale),
        "settling_at_that_scale_s": lag_chain_settling([scale * p for p in poles], 0.02),
    }


def run(out: ExperimentOutput) -> None:
    t0 = time.perf_counter()
    setup = build_setup()
    out.metrics["setup"] = {
        "fingers": ["III", "IV", "V"], "joint_names": list(setup.joint_names),
        "coupling": "rigid", "armature": "reduced", "posture": "vertical",
        "operating_point": "rest at theta = 0; u0 holds gravity (integrators preloaded)",
        "u0_V": setup.lin.u0.tolist(),
        "step_eq_4_17_rad": list(STEP_EQ_4_17),
        "step_uncertain_joints": [setup.joint_names[i] for i in STEP_UNCERTAIN],
        "eigenvalue_sets": dict(THESIS_EIGENVALUE_SETS),
        "cond_V": {k: d.cond_V for k, d in setup.designs.items()},
        "closed_loop_eigenvalue_error_rad_s": {k: setup.eigenvalue_error(k)
                                               for k in setup.designs},
        "dt_s": DT, "discrete_Ts_s": TS,
        "torque": "drive torque eta*eps*tau_m at the joint (motor torque through the gearhead)",
    }
    out.metrics["definitions"] = DEFINITIONS
    out.metrics["thesis"] = dict(THESIS)
    runs, figs_ch4 = chapter4(out, setup)
    explanations(out, setup, runs)
    figs = {"chapter4": figs_ch4, "saturation": saturation(out, setup, runs),
            "settling": settling_gap(out, setup, runs), "fastest": fastest(out, setup),
            "appendix_c": appendix_c(out, setup), "lqr": lqr_comparison(out, setup)}
    _progress("figures and report")
    write_report(out, setup, figs)
    _progress(f"done in {time.perf_counter() - t0:.1f} s")
