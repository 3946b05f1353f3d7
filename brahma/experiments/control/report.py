"""report.md of the Chapter 4 / Appendix C reproduction: tables and measured explanations,
each section followed by its figures (`figs`: section -> [(make_figure, name, caption)])."""

from __future__ import annotations

import numpy as np

from brahma.experiments.control.setup import (
    PULSE_PERIOD,
    SCENARIOS,
    STEP_UNCERTAIN,
    THESIS,
    ControlSetup,
)
from brahma.experiments.output import ExperimentOutput

SETS = ("set1", "set2", "set3")


def _figures(out: ExperimentOutput, figs: dict, section: str) -> None:
    for make, name, caption in figs.get(section, []):
        out.figure(make(), name, caption)


def _ms(x: float) -> str:
    return f"{x * 1e3:.0f} ms"


def write_report(out: ExperimentOutput, setup: ControlSetup, figs: dict) -> None:
    _setup(out, setup)
    _comparison(out, setup)
    _figures(out, figs, "chapter4")
    _gap(out)
    _figures(out, figs, "settling")
    _differences(out, setup)
    _saturation(out)
    _figures(out, figs, "saturation")
    _fastest(out)
    _figures(out, figs, "fastest")
    _appendix_c(out)
    _figures(out, figs, "appendix_c")
    _lqr(out)
    _figures(out, figs, "lqr")


def _setup(out: ExperimentOutput, setup: ControlSetup) -> None:
    m = out.metrics["setup"]
    unc = ", ".join(f"{setup.joint_names[i]} = {m['step_eq_4_17_rad'][i]}" for i in
                    STEP_UNCERTAIN)
    out.text(
        "## Setup\n\n"
        "Plant (§4): fingers III, IV and V, 12 joints with their drives (24 states, 12 "
        "armature-voltage inputs), **rigid coupling, reduced armature, hand vertical**, from "
        "the project's own nonlinear model (Pinocchio). Linearized analytically at rest at "
        "θ = 0 (`brahma.control.linearize`); u0 is the voltage that holds gravity there "
        f"(nonzero only on the thumb, up to {max(abs(v) for v in m['u0_V']):.2f} V). K comes "
        "from eigenstructure assignment on the augmented system (Eq. 4.5, 4.12-4.15), each "
        "eigenvalue 12 times (spec §4); cond(V) = "
        + ", ".join(f"{k} {v:.2g}" for k, v in m["cond_V"].items()) + ".\n\n"
        "Runs: (1) **nonlinear plant, continuous servo, BDF** (scipy, rtol 1e-8, atol 1e-10, "
        "restarted at every reference discontinuity) — the main results, like the thesis's "
        "offline simulation; (2) **nonlinear plant, discrete servo at Ts = 4 ms** (forward-Euler "
        "integrators, the output held over the sample; the plant by RK4 at 1 ms); (3) the "
        "**linear model, exactly** (matrix exponential, `linear_response`). The integrators "
        "start preloaded with K2 z0 = u0, so every run starts at rest. **Voltage limit off** "
        "(u_max = inf in `ServoController`, `saturate=False` in the plant), as the thesis "
        "designed and simulated; then on (section 'Saturation on'). Torque: the **drive "
        "torque** η ε τm at the joint, τm = Km (V − Kb η q̇)/Ra (the quantity the 500 N·mm "
        "output rating refers to); the link torque (after the motor's own reflected inertia "
        "and friction) is in metrics.json as `peak_link_torque_Nmm`.\n\n"
        f"Step references (Eq. 4.17, rad): {m['step_eq_4_17_rad']}. The print is reversed and "
        f"two entries are **uncertain** ({unc}; printed '13,0' and '16,0'); they are kept in "
        "`control.setup.STEP_EQ_4_17`. The pulse period (1 s, 50 %) and amplitudes (Eq. 4.17) "
        "and the half-wave sine amplitudes (Eq. 4.17) are not given by the thesis (project "
        "choices). 'grasp' is an extra, larger step chosen by the project because the Eq. 4.17 "
        "steps do not reach 10 V on this model (below).")
    rows = [[s.name, s.title, s.eig_set, s.kind, s.t0, s.horizon] for s in SCENARIOS.values()]
    out.table(["scenario", "description", "eigenvalues", "reference", "t0 (s)", "horizon (s)"],
              rows)
    defs = out.metrics["definitions"]
    out.text("Metric definitions: " + "; ".join(f"**{k}**: {v}" for k, v in defs.items())
             + ". Pulse period here: " + f"{PULSE_PERIOD:g} s.")


def _triple(sc: dict, key: str, scale: float = 1.0, fmt: str = "{:.3g}") -> list[str]:
    return [fmt.format(sc[r][key] * scale) for r in ("nonlinear_bdf", "nonlinear_discrete_4ms",
                                                       "linear")]


def _comparison(out: ExperimentOutput, setup: ControlSetup) -> None:
    S = out.metrics["scenarios"]
    G = out.metrics["settling_gap"]["sets"]
    E = out.metrics["explanations"]
    st, pu, si = S["step"], S["pulse"], S["sine"]
    nominal = (f"2π/|λmin| = {G['set2']['heuristic_2pi_over_lmin_s']:.3f}; exact "
               f"{G['set2']['exact_2pct_s']:.3f}")  # set 2 is the nominal set

    def sat(sc: dict) -> list[str]:
        return [f"{sc[r]['peak_voltage_V']:.2f} V ({sc[r]['saturation_fraction']:.1%} of time "
                "> 10 V)" for r in ("nonlinear_bdf", "nonlinear_discrete_4ms", "linear")]

    rows = [
        ["step: 2 % settling (s)", "< 0.30", nominal, *_triple(st, "settling_s")],
        ["step: overshoot (%)", "0 (none)", "0 (real eigenvalues)",
         *_triple(st, "overshoot", 100, "{:.3f}")],
        ["step: peak torque, worst joint (N·mm)", f"{THESIS['step_peak_torque_Nmm']:g}", "",
         *_triple(st, "peak_torque_Nmm", 1, "{:.0f}")],
        ["step: peak rate, worst joint (rad/s)", f"{THESIS['step_peak_rate_rad_s']:g}",
         f"{E['nominal_peak_rate_per_rad_step']:.2f} per rad of step",
         *_triple(st, "peak_rate_rad_s", 1, "{:.2f}")],
        ["step: peak voltage", "exceeds ±10 V", "", *sat(st)],
        ["pulse: 2 % settling (s)", f"≈ {THESIS['pulse_settling_s']:g}", nominal,
         *_triple(pu, "settling_s")],
        ["pulse: peak voltage", "exceeds ±10 V", "", *sat(pu)],
        ["sine: lag (s), best shift", f"≈ {THESIS['sine_lag_s']:g}",
         f"{E['nominal_sine_phase_delay_s']:.4f} (phase delay Σ atan(ω/|λ|)/ω)",
         *_triple(si, "lag_best_shift_s", 1, "{:.4f}")],
        ["sine: lag (s), peak times", "", "", *_triple(si, "lag_peak_s", 1, "{:.3f}")],
        ["sine: peak voltage", "below ±10 V", "", *sat(si)],
    ]
    for name in SETS:
        sc, g = S[name], G[name]
        rows.append([f"{name}: 2 % settling (s)", f"≈ {g['thesis_s']:g} (expected "
                     f"{g['thesis_expected_s']:g})",
                     f"2π/|λmin| = {g['heuristic_2pi_over_lmin_s']:.3f}; exact "
                     f"{g['exact_2pct_s']:.3f}", *_triple(sc, "settling_s")])
    out.text("## Comparison with the thesis\n\n"
             "'theory' is the heuristic 2π/|λmin| the thesis used, or the exact linear value "
             "where one exists. Settling times are read on a 1 ms grid (4 ms for the discrete "
             "servo).")
    out.table(["quantity", "thesis", "theory / heuristic", "nonlinear, BDF (continuous)",
               "nonlinear, discrete 4 ms", "linear (matrix exponential)"], rows)
    agree = {k: v["nonlinear_vs_linear"]["max_angle_diff_rad"] for k, v in S.items()}
    out.text("Nonlinear plant vs linear model: largest angle difference "
             + ", ".join(f"{k} {v * 1e3:.2f} mrad" for k, v in agree.items())
             + f". For the step that is {agree['step'] / 1.0:.2%} of the largest (1 rad) step: "
             "the 19:1 gear, whose reflected motor inertia "
             f"({E['reflected_motor_inertia_kgm2']:.3g} kg·m²) dominates the link inertias, hides "
             "the posture-dependent inertia and gravity, as Table 3.1 already showed.")


def _ratio(G: dict, name: str, a: str, b: str) -> float:
    return G["sets"][name][a] / G["sets"][name][b]


def _gap(out: ExperimentOutput) -> None:
    G = out.metrics["settling_gap"]
    rows = []
    for name in SETS:
        g = G["sets"][name]
        rows.append([name, ", ".join(f"{p:g}" for p in g["eigenvalue_groups"]), g["thesis_s"],
                     g["heuristic_2pi_over_lmin_s"], g["exact_2pct_s"], g["linear_run_2pct_s"],
                     g["nonlinear_bdf_2pct_s"], g["discrete_4ms_2pct_s"], g["exact_0p5pct_s"],
                     f"{g['band_matching_thesis']:.2%}",
                     f"{g['thesis_s'] / g['heuristic_2pi_over_lmin_s'] - 1:+.0%}"])
    out.text(
        "## Where the thesis's 10-20 % gap comes from\n\n"
        "The thesis expected 2π/|λmin| and measured "
        + ", ".join(f"{_ratio(G, n, 'thesis_s', 'heuristic_2pi_over_lmin_s') - 1:.0%}"
                    for n in SETS)
        + " more, blaming solver and PC limits (§4.8). Three measurements settle it (table "
        "below, times in s):\n\n"
        "1. **Every joint responds exactly as a third-order lag chain** "
        "Π(−λi)/(s − λi) over the three distinct eigenvalues of the set: with each eigenvalue "
        "assigned 12 times (= m) and 12 independent eigenvectors, the closed loop is "
        "non-defective (no t^k e^{λt} terms) and θ_j/θ_ref,j has relative degree 3 and unit DC "
        "gain. The linear run deviates from that analytic response by at most "
        + ", ".join(f"{G['sets'][n]['linear_vs_lag_chain_max_dev']:.0e}" for n in SETS)
        + ". Its exact 2 % settling time is "
        + ", ".join(f"{_ratio(G, n, 'exact_2pct_s', 'heuristic_2pi_over_lmin_s'):.2f}"
                    for n in SETS)
        + " times 2π/|λmin|: the heuristic is not a settling-time formula, and happens to be "
        "close for these sets.\n"
        "2. **Neither the nonlinear plant nor the solver makes the response slower by "
        "10-20 %.** The nonlinear plant (BDF, tolerances 1e-8) settles within "
        + f"{max(_ratio(G, n, 'nonlinear_bdf_2pct_s', 'linear_run_2pct_s') - 1 for n in SETS):.1%}"
        + " of the linear model; the sampled servo at 4 ms settles *faster* (its loop is "
        "slightly less damped: the equivalent continuous eigenvalues ln(z)/Ts of the sampled "
        "linear loop span "
        + "; ".join(f"{n}: {out.metrics['explanations']['discrete_equivalent_eigenvalues'][n]}"
                    for n in SETS)
        + ").\n"
        "3. **The thesis's times match a tighter band.** The exact response reaches the "
        "thesis's 0.35 / 0.19 / 0.13 s at an error of "
        + " / ".join(f"{G['sets'][n]['band_matching_thesis']:.2%}" for n in SETS)
        + " of the step, i.e. "
        + " / ".join(f"{G['sets'][n]['band_matching_thesis'] * 1e3:.1f}" for n in SETS)
        + " mrad on the 1 rad joint: the 'convergence time' read "
        "from the error plots (Fig. 4.21-4.23) is where the trace visibly reaches zero, not a "
        "2 % settling time. This one reading explains all three numbers (and the pulse's "
        "≈ 0.2 s) with the exact linear response; the gap grows with |λ| because a band "
        "fixed in radians is a fixed fraction of each step while the heuristic shrinks "
        "as 1/|λmin|.")
    out.table(["set", "eigenvalues (x12)", "thesis", "2π/|λmin|", "exact 2 %", "linear run 2 %",
               "nonlinear BDF 2 %", "discrete 4 ms 2 %", "exact 0.5 %",
               "band giving the thesis time", "thesis vs heuristic"], rows)
    k = G["kfold_pole_2pct_settling_times_abs_lambda"]
    out.text("For reference, the exact 2 % settling time of a k-fold real pole λ, whose step "
             "response is 1 − e^{λt} Σ_{j<k} (−λt)^j/j! (the t^k e^{λt} terms of a defective "
             "closed loop), in units of 1/|λ|, against 2π = 6.283: "
             + ", ".join(f"k = {a}: {b:.3f}" for a, b in k.items())
             + ". A single pole settles in 3.91/|λ|, a triple pole in 7.52/|λ|; 2π/|λ| is "
             "neither. Had the 12-fold eigenvalues been assigned as one Jordan block (which the "
             "thesis's null-space method avoids), the slowest group alone would take "
             f"{k['12']:.1f}/|λ|.")


def _differences(out: ExperimentOutput, setup: ControlSetup) -> None:
    G = out.metrics["settling_gap"]["sets"]
    S = out.metrics["scenarios"]
    E = out.metrics["explanations"]
    st = S["step"]
    nb, dz = st["nonlinear_bdf"], st["nonlinear_discrete_4ms"]
    out.text(
        "## Other differences from the thesis, measured\n\n"
        f"- **Saturation is not exceeded by the Eq. 4.17 step or pulse here** (the thesis "
        f"says it was). The peak is {nb['peak_voltage_V']:.2f} V on "
        f"{E['step_peak_voltage_joint']} (the 1 rad step): "
        f"{E['step_peak_voltage_back_emf_V']:.2f} V of back-EMF Kb η q̇ plus "
        f"{E['step_peak_voltage_resistive_V']:.2f} V across Ra. It scales with the step, so "
        f"steps {E['step_scale_to_reach_10V']:.2f} times those of Eq. 4.17 reach 10 V (the "
        "'grasp' step does, and set 3 does). The peak voltage of the nominal design is set by "
        "the eigenvalues and our motor constants (RE 25 datasheet values, reduced armature); "
        "the thesis's ADAMS plant and its motor data are not available, so the reason it "
        "saturated cannot be pinned down. The discrete servo at 4 ms does exceed 10 V "
        f"slightly ({dz['peak_voltage_V']:.2f} V, {dz['saturation_fraction']:.1%} of the time): "
        "its integrators jump by Ts·e at each sample and the held voltage leads.\n"
        f"- **Peak torque {nb['peak_torque_Nmm']:.0f} N·mm** (drive torque, "
        f"{E['step_peak_torque_joint']}; thesis 470 N·mm). "
        f"{E['step_peak_torque_armature_share']:.0%} of it accelerates the reflected rotor and "
        f"gearhead inertia η² ε Dm = {E['reflected_motor_inertia_kgm2']:.3g} kg·m², so it "
        "scales with the gearhead inertia and efficiency, which the thesis does not give "
        f"(project defaults). With the discrete servo the peak is {dz['peak_torque_Nmm']:.0f} "
        "N·mm (less damped loop, voltage changing in 4 ms steps while the motor is still at "
        "rest). Both stay below the 500 N·mm rating, as in the thesis.\n"
        f"- **Peak rate {nb['peak_rate_rad_s']:.2f} rad/s** (thesis 11.5). The linear closed "
        "loop's peak rate is a property of the eigenvalues alone: "
        f"{E['nominal_peak_rate_per_rad_step']:.2f} rad/s per rad of step for {{−40, −50, "
        f"−60}}. 11.5 rad/s is what a {11.5 / E['nominal_peak_rate_per_rad_step']:.2f} rad "
        "step gives, or a 1 rad step with a response "
        f"{E['nominal_peak_rate_per_rad_step'] / 11.5 - 1:.0%} slower than the assigned one. "
        "The 0.9 rad joint here peaks at "
        f"{st['nonlinear_bdf']['per_joint']['peak_rate_rad_s'][10]:.2f} rad/s.\n"
        f"- **Sine lag {S['sine']['nonlinear_bdf']['lag_best_shift_s']:.3f} s** (thesis ≈ 0.1 "
        "s, read by comparing Fig. 4.15 and 4.16). For the assigned eigenvalues the phase "
        f"delay at 5 rad/s is Σ atan(ω/|λi|)/ω = {E['nominal_sine_phase_delay_s']:.4f} s and "
        f"the low-frequency delay Σ 1/|λi| = {E['nominal_group_delay_s']:.4f} s; nonlinear, "
        "discrete and linear runs all give it. A 0.1 s lag would need the eigenvalues scaled "
        f"by {E['eigenvalue_scale_for_thesis_sine_lag']:.2f}, which would make the step settle "
        f"in {E['settling_at_that_scale_s']:.2f} s (2 %), contradicting the thesis's own "
        "0.19 s: the 0.1 s is a rough reading. The sine stays far from saturation "
        f"({S['sine']['nonlinear_bdf']['peak_voltage_V']:.2f} V), as in the thesis.\n"
        f"- **Pulse settling {S['pulse']['nonlinear_bdf']['settling_s']:.3f} s** (thesis "
        "≈ 0.2): the same design as set 2, and the same reading: the exact response reaches "
        f"{G['set2']['band_matching_thesis']:.2%} of the step at 0.19 s.\n"
        "- **No overshoot**, as designed (real eigenvalues): the linear response is monotone; "
        f"the nonlinear plant overshoots by {nb['overshoot']:.3%} at most (gravity and inertia "
        "changing along the motion).")


def _saturation(out: ExperimentOutput) -> None:
    S = out.metrics["saturation_on"]
    F = out.metrics["scenarios"]
    rows = []
    for name, e in S.items():
        free = F[name]["nonlinear_bdf"]
        cells = [name, f"{free['peak_voltage_V']:.2f}"]
        for res in (free, e["bdf"]["none"], e["bdf"].get("back_calculation"),
                    e["discrete_4ms"]["none"], e["discrete_4ms"].get("conditional"),
                    e["discrete_4ms"].get("back_calculation")):
            if res is None:
                cells.append("")
                continue
            ts = res.get("settling_s", res.get("lag_best_shift_s", np.nan))
            cells.append(f"{ts:.3f} / {res.get('overshoot', 0.0):.1%} / "
                         f"{res['saturation_fraction']:.1%}")
        rows.append(cells)
    out.text(
        "## Saturation on (±10 V)\n\n"
        "Cells: settling (s; the lag for the sine) / overshoot / fraction of time clipped. "
        "'bc' = back-calculation anti-windup (tracking time 10 ms), 'cond' = conditional "
        "integration (a switching law: it chatters at the limit and stalls BDF, so it runs "
        "with the discrete servo only). Anti-windup variants are run where the free "
        "command exceeds 10 V.")
    out.table(["scenario", "free peak (V)", "limit off", "±10 V, BDF", "±10 V, BDF, bc",
               "±10 V, 4 ms", "±10 V, 4 ms, cond", "±10 V, 4 ms, bc"], rows)
    g, s3 = S["grasp"], S["set3"]
    out.text(
        "What the limit does: where the free command stays below 10 V (the Eq. 4.17 step, "
        "pulse and sine with the nominal design; set 1 and 2) nothing changes on the "
        "continuous servo; the discrete servo clips for a few samples there (its free peak "
        "is just above 10 V) without a visible effect. Where it "
        "exceeds it (set 3; the grasp step) the clipped voltage slows the start, the "
        "integrators keep accumulating the large error (windup) and the joint **overshoots**: "
        f"{s3['bdf']['none']['overshoot']:.1%} (set 3) and {g['bdf']['none']['overshoot']:.1%} "
        "(grasp), where the design promised none, and it settles later. Back-calculation "
        "removes most of the overshoot "
        f"({s3['bdf']['back_calculation']['overshoot']:.2%}, "
        f"{g['bdf']['back_calculation']['overshoot']:.2%}); conditional integration also "
        f"({s3['discrete_4ms']['conditional']['overshoot']:.2%}, "
        f"{g['discrete_4ms']['conditional']['overshoot']:.2%}) but chatters at the limit "
        "(figure). The discrete servo without anti-windup winds up more: "
        f"{s3['discrete_4ms']['none']['overshoot']:.1%} and "
        f"{g['discrete_4ms']['none']['overshoot']:.1%} overshoot. The alternatives §4.7 "
        "names, smoother references or smaller eigenvalues, avoid the limit altogether (next "
        "section).")


def _fastest(out: ExperimentOutput) -> None:
    F = out.metrics["fastest_duration"]
    rows = []
    for title, e in F.items():
        mj = e["minimum_jerk"]
        if mj["duration"] == 0.0:
            rows.append([title, f"{mj['step_peak_voltage']:.2f}", "0 (the step is within "
                         "10 V)", "", "", "", ""])
            continue
        rows.append([title, f"{mj['step_peak_voltage']:.2f}", f"{mj['duration'] * 1e3:.1f}",
                     f"{e['at']['linear_peak_V']:.3f} / {e['at']['nonlinear_peak_V']:.3f}",
                     f"{e['faster']['linear_peak_V']:.3f} / {e['faster']['nonlinear_peak_V']:.3f}",
                     f"{e['sigmoid_cubic']['duration'] * 1e3:.1f}",
                     "yes" if e["scan"]["monotone_decreasing"] else "NO"])
    out.text(
        "## The fastest smooth move within ±10 V\n\n"
        "`brahma.control.trajectory_limits.fastest_duration(move, aug, K, u_max=10, "
        "profile='minimum_jerk', u_offset=u0)`: the shortest duration T of a minimum-jerk "
        "move (per-joint amplitudes) whose unsaturated linear closed loop keeps |u0 + u| ≤ "
        "10 V, by doubling then bisection (relative bracket 1e-3) on simulations with the "
        "exact matrix exponential (0.5 ms grid, the reference held at interval midpoints). "
        "It is then re-simulated on the nonlinear plant (BDF, limit not applied) at T* and at "
        "0.9 T*. Peaks in V as linear / nonlinear.")
    out.table(["move", "step peak (V)", "T* minimum jerk (ms)", "peak at T*", "peak at 0.9 T*",
               "T* cubic sigmoid (ms)", "peak decreasing in T"], rows)
    out.text(
        "With integral action the reference enters through the integrators only, so even a "
        "step gives a continuous voltage, and a small enough step needs no smoothing (T* = 0 "
        "for the Eq. 4.17 step with the nominal design and set 1). Larger moves or faster "
        "eigenvalues need the T* in the table; the nonlinear plant agrees with the linear "
        f"prediction to {_fastest_agreement(F) * 1e3:.0f} mV or better at T* and 0.9 T*, stays "
        "within 10 V at T* and exceeds it at 0.9 T*. The cubic sigmoid (ADAMS STEP) peaks at "
        "1.5 Δθ/T in rate against the minimum-jerk profile's 1.875 Δθ/T; the table shows "
        "which allows the shorter move at the same limit.")


def _fastest_agreement(F: dict) -> float:
    diffs = [abs(e[k]["linear_peak_V"] - e[k]["nonlinear_peak_V"]) for e in F.values()
             for k in ("at", "faster") if k in e]
    return max(diffs) if diffs else float("nan")


def _appendix_c(out: ExperimentOutput) -> None:
    A = out.metrics["appendix_c"]
    rows = []
    for ref in ("sine", "pulse"):
        for plant in ("motor", "finger"):
            r = A[ref][plant]
            rows.append([ref, plant, r["rms_error_rad"], r["max_abs_error_rad"],
                         r["lag_best_shift_s"], r["peak_voltage_V"],
                         f"{r['saturation_fraction']:.1%}", r["peak_torque_mNm"]])
    p = A["setup"]["continuous_poles_rad_s"]
    out.text(
        "## Appendix C: the single-motor servo (Fig. 5.9-5.10)\n\n"
        "`AppendixCServo` (u = 9.9 ∫e + 1.34·3e-4 ω − 2834·3e-4 θ, ±10 V, trapezoidal ∫e, "
        "backward-difference ω, Ts = 4 ms) for 4 s, references at the motor shaft: the "
        "half-wave sine 15 rad at 5 rad/s and the pulse 15 rad with a 2 s period. Plants, "
        "reduced armature: **motor** = RE 25 rotor + gearhead inertia, no load, ZOH-exact (as "
        "the thesis's H1 'discretized motor model'); **finger** = the same motor driving "
        "finger III θ4 through the gear (nonlinear, gravity, hand vertical), RK4 at 1 ms. "
        "θ is the exact motor angle (no encoder quantization). Continuous poles of the "
        "motor loop: " + ", ".join(f"{a:.1f}{b:+.1f}j" for a, b in p) + " rad/s.")
    out.table(["reference", "plant", "RMS error (rad)", "max |error| (rad)", "lag (s)",
               "peak |u| (V)", "time at ±10 V", "peak motor torque (mN·m)"], rows)
    z = complex(*max(p, key=lambda c: abs(c[1])))
    pm = A["pulse"]["motor"]
    out.text(f"The loop is slow (dominant pair ζ = {-z.real / abs(z):.2f}, ωn = {abs(z):.1f} "
             "rad/s): the 5 rad/s half-wave sine is followed with a lag of "
             f"{_ms(A['sine']['motor']['lag_best_shift_s'])} and an RMS error of "
             f"{A['sine']['motor']['rms_error_rad']:.1f} rad, and the pulse settles (2 %) in "
             f"{pm['settling_2pct_s']:.2f} s after its rising edge with "
             f"{pm['overshoot']:.1%} overshoot. The finger's load changes little: reflected "
             "through η², its inertia is small beside the rotor's. The thesis gives these runs "
             "as figures only (no numbers to compare).")


def _lqr(out: ExperimentOutput) -> None:
    L = out.metrics["lqr"]
    rows = [["LQR", f"q_z = {p['q_z']:.0e}", p["settling_s"], f"{p['overshoot']:.1%}",
             p["peak_voltage_V"], p["energy_V2s"]] for p in L["lqr_family"]]
    rows += [["eigenstructure", p["eigenvalues"], p["settling_s"], f"{p['overshoot']:.1%}",
              p["peak_voltage_V"], p["energy_V2s"]] for p in L["eigenstructure_family"]]
    out.text(
        "## LQR vs eigenstructure assignment\n\n"
        "Same augmented model (Eq. 4.5), linear closed loop, Eq. 4.17 step; energy = ∫ Σ u² dt "
        "of the deviation from u0. LQR: Q = diag(0, 0, q_z I) on (angles, rates, "
        "integrators), R = I (`brahma.control.lqr.design_lqr`).")
    out.table(["design", "weights / eigenvalues", "2 % settling (s)", "overshoot",
               "peak |u| (V)", "energy (V²·s)"], rows)
    ov = [p["overshoot"] for p in L["lqr_family"]]
    out.text("Both families trade energy for speed (figure). The LQR designs of this family "
             f"overshoot by {min(ov):.1%} to {max(ov):.1%}, which lengthens their 2 % settling, "
             "while the assigned real eigenvalues give a monotone response; the figure shows "
             "which family needs less energy for a given settling time on this model. This "
             "compares one LQR weight family only; other Q structures trade differently.")
