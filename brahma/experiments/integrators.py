"""Integrator study (spec §5, thesis §3.2 and §5.2), with the linearized model of §3.1/§4.

Which fixed-step methods stay stable, and how accurate are they, at the thesis's real-time
steps (1, 4 and 5 ms) for the stiff motor-plus-joint model, measured against a BDF reference?
Plant: fingers III, IV, V (the §4 model) hanging vertically, with rigid or flexible coupling and
full or reduced armature, driven open loop by a piecewise-constant voltage test signal whose
switching times lie on a 20 ms grid, so that every step size samples it exactly and the errors
are the integrators' alone.

Definitions (reported in metrics.json):
  error    max over time and joints of |q - q_BDF| (rad), sampled at every control step (the
           rate error, of q', likewise; right after a voltage step it is large for any method);
  stable   every state finite and error < STABLE_FACTOR * max |q_BDF| (the error stays smaller
           than the motion itself); also the spectral radius of the one-step map linearized at
           rest (finite differences of `step`): < 1 means linearly stable;
  accurate error < ACCURATE_RAD.
The linearization entry holds Table 3.1 beside the thesis's, its explanation from our
parameters, and the controllability/observability of the 3-finger model.
"""

from __future__ import annotations

import time
from functools import partial
from itertools import cycle
from typing import Any

import numpy as np

from brahma.control import linearize as lz
from brahma.experiments.output import ExperimentOutput
from brahma.model import plant as pl
from brahma.model.params import HandModel, load_hand
from brahma.sim.integrators import METHODS, make_integrator
from brahma.sim.scenario import Trajectory, run_bdf, run_fixed_step
from brahma.sim.signals import PiecewiseConstant

FINGERS = ("III", "IV", "V")
STEPS = (1e-3, 4e-3, 5e-3)
CONFIGS = (("rigid", "reduced"), ("rigid", "full"), ("flexible", "reduced"),
           ("flexible", "full"))
SUBSTEPS = (2, 4, 8, 16, 32, 64)  # tried, in order, for a method unstable at one step
EVALS = {"euler": 1, "semi_implicit_euler": 1, "rk4": 4, "zoh": 1, "zoh_implicit": 1,
         "imex_euler": 1, "imex_midpoint": 1}  # ABA calls per step
STABLE_FACTOR = 1.0
ACCURATE_RAD = 1e-3
T_FINAL = 1.0
GRID = 1e-3  # the reference is sampled on the 1 ms grid, which holds all step grids


def test_signal(n_inputs: int, t_final: float = T_FINAL, seed: int = 7) -> PiecewiseConstant:
    """Voltage steps of 1.5-3 V with random signs every 100 ms for the first half, then a 2 Hz,
    2 V sine per joint (phase-shifted) held on a 20 ms grid."""
    rng = np.random.default_rng(seed)
    half = round(t_final / 2, 12)
    t_steps = np.round(np.arange(0, half, 0.1), 12)
    steps = rng.choice([-1, 1], (len(t_steps), n_inputs)) * rng.uniform(1.5, 3.0, (
        len(t_steps), n_inputs))
    t_sine = np.round(np.arange(half, t_final, 0.02), 12)
    phase = np.linspace(0, np.pi, n_inputs)
    sine = 2.0 * np.sin(2 * np.pi * 2.0 * (t_sine[:, None] - half) + phase[None, :])
    return PiecewiseConstant(np.concatenate([t_steps, t_sine]), np.vstack([steps, sine]))


def _step_map_radius(system: pl.PlantSystem, method: str, h: float, substeps: int,
                     x0: np.ndarray, u0: np.ndarray) -> float:
    """Spectral radius of d x_{k+1} / d x_k at rest (central differences of one step)."""
    integ = make_integrator(system, method, h, substeps)
    n = len(x0)
    J = np.zeros((n, n))
    for i in range(n):
        d = 1e-7 * (1.0 + abs(x0[i]))
        xp, xm = x0.copy(), x0.copy()
        xp[i] += d
        xm[i] -= d
        with np.errstate(all="ignore"):
            integ.step(0.0, xp, u0)
            integ.step(0.0, xm, u0)
        J[:, i] = (xp - xm) / (2 * d)
    if not np.all(np.isfinite(J)):
        return float("inf")
    return float(np.max(np.abs(np.linalg.eigvals(J))))


def evaluate(system: pl.PlantSystem, method: str, h: float, substeps: int, x0: np.ndarray,
             signal: PiecewiseConstant, ref: Trajectory, rest: tuple[np.ndarray, np.ndarray],
             t_final: float = T_FINAL) -> dict[str, Any]:
    """Run one method and compare it with the reference on its step grid."""
    integ = make_integrator(system, method, h, substeps)
    t0 = time.perf_counter()
    tr = run_fixed_step(integ, x0, signal, t_final)
    wall = time.perf_counter() - t0
    done = max(int(np.sum(np.all(np.isfinite(tr.x), axis=1))) - 1, 1)
    q, v = system.model.layout.q, system.model.layout.v
    idx = np.round(tr.t / GRID).astype(int)
    finite = bool(np.all(np.isfinite(tr.x)))
    scale = float(np.abs(ref.x[:, q]).max())
    err = float(np.abs(tr.x[:, q] - ref.x[idx][:, q]).max()) if finite else float("inf")
    rate_err = float(np.abs(tr.x[:, v] - ref.x[idx][:, v]).max()) if finite else float("inf")
    return {"method": method, "h_ms": h * 1e3, "substeps": substeps,
            "evals_per_step": EVALS[method] * substeps, "max_error_rad": err,
            "max_rate_error_rad_s": rate_err,
            "relative_error": err / scale, "finite": finite,
            "stable": finite and err < STABLE_FACTOR * scale,
            "accurate": finite and err < ACCURATE_RAD,
            "step_map_spectral_radius": _step_map_radius(system, method, h, substeps, *rest),
            "us_per_step": wall / done * 1e6, "trajectory": tr}


def study(hand: HandModel, fingers=FINGERS, configs=CONFIGS, steps=STEPS, methods=METHODS,
          t_final: float = T_FINAL, substeps=SUBSTEPS) -> dict[str, Any]:
    """The study's results per configuration: reference statistics, plain runs and, for the
    runs that are unstable, the fewest substeps that make them stable."""
    results: dict[str, Any] = {}
    for coupling, armature in configs:
        system = pl.PlantSystem(pl.build_plant(hand, fingers, coupling=coupling,
                                               armature=armature))
        signal = test_signal(system.n_inputs, t_final)
        x0 = system.rest_state()
        grid = np.arange(round(t_final / GRID) + 1) * GRID
        t0 = time.perf_counter()
        ref = run_bdf(system, x0, signal, t_final, grid)
        bdf_wall = time.perf_counter() - t0
        tight = run_bdf(system, x0, signal, t_final, grid, rtol=1e-10, atol=1e-12)
        q = system.model.layout.q
        lin = lz.linearize(system.model).model
        eig = np.linalg.eigvals(lin.A)
        rest = system.equilibrium()
        runs, fixes = [], []
        for h in steps:
            for method in methods:
                r = evaluate(system, method, h, 1, x0, signal, ref, rest, t_final)
                runs.append(r)
                fixes += _substep_search(r, substeps, partial(
                    _evaluate_substeps, system, method, h, x0, signal, ref, rest, t_final))
        results[f"{coupling}/{armature}"] = {
            "coupling": coupling, "armature": armature, "n_states": system.n_states,
            "fastest_pole": float(eig.real.min()), "slowest_pole": float(eig.real.max()),
            "reference": {**ref.stats, "wall_s": bdf_wall,
                          "max_abs_q": float(np.abs(ref.x[:, q]).max()),
                          "max_abs_rate": float(np.abs(ref.x[:, system.model.layout.v]).max()),
                          "error_vs_tighter_bdf_rad": float(np.abs(ref.x[:, q]
                                                                   - tight.x[:, q]).max())},
            "runs": runs, "substep_fixes": fixes, "ref": ref, "q": q,
        }
    return results


def _evaluate_substeps(system, method, h, x0, signal, ref, rest, t_final, n) -> dict:
    return evaluate(system, method, h, n, x0, signal, ref, rest, t_final)


def _substep_search(plain: dict, substeps, run) -> list[dict]:
    """For a run that is unstable or inaccurate: the runs with the fewest substeps that are
    stable and that are accurate (one run if the same n is both)."""
    found: list[dict] = []
    need_stable, need_accurate = not plain["stable"], not plain["accurate"]
    for n in substeps:
        if not (need_stable or need_accurate):
            break
        r = run(n)
        if (need_stable and r["stable"]) or (need_accurate and r["accurate"]):
            found.append(r)
            need_stable = need_stable and not r["stable"]
            need_accurate = need_accurate and not r["accurate"]
    return found


def _row(r: dict) -> list:
    rho = r["step_map_spectral_radius"]
    return [r["method"] + (f" x{r['substeps']}" if r["substeps"] > 1 else ""),
            f"{r['h_ms']:g}", r["evals_per_step"],
            f"{r['max_error_rad']:.3g}" if r["finite"] else "diverged",
            f"{r['max_rate_error_rad_s']:.3g}" if r["finite"] else "-",
            "yes" if r["stable"] else "NO", "yes" if r["accurate"] else "no",
            f"{rho:.6f}" if rho < 10 else f"{rho:.3g}" if np.isfinite(rho) else "inf",
            f"{r['us_per_step']:.0f}" if r["finite"] else "-"]


def _metrics_rows(res: dict) -> list[dict]:
    return [{k: v for k, v in r.items() if k != "trajectory"}
            for r in (*res["runs"], *res["substep_fixes"])]


def _recommendation(results: dict) -> tuple[str, dict]:
    """Pick, from the numbers, the method the real-time loop should use: the cheapest one that
    is stable in every configuration at every step without substeps (ties: smallest worst
    error); and the most accurate stable method for the thesis's own model (rigid, reduced)."""
    methods = {r["method"] for res in results.values() for r in res["runs"]}
    always = []
    for m in sorted(methods):
        rs = [r for res in results.values() for r in res["runs"] if r["method"] == m]
        if all(r["stable"] for r in rs):
            always.append((max(r["evals_per_step"] for r in rs),
                           max(r["max_error_rad"] for r in rs), m))
    rec: dict[str, Any] = {"stable_everywhere": [m for *_, m in sorted(always)]}
    lines = []
    if always:
        cost, worst, m = min(always)
        rec["real_time_loop"] = m
        rec["real_time_loop_worst_error_rad"] = worst
        lines.append(f"**Real-time loop: `{m}`.** It is the only kind of method here that is "
                     f"stable for every configuration at 1, 4 and 5 ms without substeps"
                     f" ({cost} model evaluation per step; worst joint-angle error {worst:.3g}"
                     f" rad over the 1 s test)." if len(always) == 1 else
                     f"**Real-time loop: `{m}`**, the cheapest of the methods stable "
                     f"everywhere ({', '.join(rec['stable_everywhere'])}); worst error "
                     f"{worst:.3g} rad.")
    rec["cheapest_accurate"] = choices = _cheapest_accurate(results)
    lines.append("The cheapest accurate choice per configuration and step (plain or "
                 "sub-stepped; fewest ABA calls per step, then smallest error):\n\n"
                 + "\n".join(f"- {key} at {h} ms: " + (
                     f"`{c['method']}`" + (f" x{c['substeps']}" if c["substeps"] > 1 else "")
                     + f" ({c['evals_per_step']} ABA calls per step, error "
                     f"{c['max_error_rad']:.3g} rad)"
                     if c else "none within the substeps tried")
                     for key, per_h in choices.items() for h, c in per_h.items()))
    thesis = results.get("rigid/reduced")
    if thesis:
        eu = [r for r in thesis["runs"] if r["method"] == "euler" and r["h_ms"] in (4, 5)]
        if eu:
            lines.append("The thesis's own choice, explicit Euler on the reduced-armature, "
                         "rigid model, is " + "; ".join(
                             f"{'stable' if r['stable'] else 'UNSTABLE'} at {r['h_ms']:g} ms "
                             f"(error {r['max_error_rad']:.3g} rad)" for r in eu) + ".")
        for h in sorted({r["h_ms"] for r in thesis["runs"]}):
            ok = [r for r in thesis["runs"] if r["h_ms"] == h and r["stable"]]
            if ok:
                best = min(ok, key=lambda r: (r["max_error_rad"], r["evals_per_step"]))
                rec[f"rigid_reduced_best_at_{h:g}ms"] = best["method"]
                lines.append(f"For the thesis's model (rigid coupling, reduced armature) at "
                             f"{h:g} ms the most accurate stable method is `{best['method']}` "
                             f"(error {best['max_error_rad']:.3g} rad).")
    return "\n\n".join(lines), rec


def _cheapest_accurate(results: dict) -> dict[str, dict[str, dict | None]]:
    choices: dict[str, dict[str, dict | None]] = {}
    for key, res in results.items():
        per_h: dict[str, dict | None] = {}
        for h in sorted({r["h_ms"] for r in res["runs"]}):
            ok = [r for r in (*res["runs"], *res["substep_fixes"])
                  if r["h_ms"] == h and r["accurate"] and r["stable"]]
            best = min(ok, key=lambda r: (r["evals_per_step"], r["max_error_rad"]), default=None)
            per_h[f"{h:g}"] = None if best is None else {
                k: best[k] for k in ("method", "substeps", "evals_per_step", "max_error_rad")}
        choices[key] = per_h
    return choices


def _figures(out: ExperimentOutput, results: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex=True, sharey=True)
    for ax, (key, res) in zip(axes.ravel(), results.items(), strict=False):
        marks, styles = cycle("osD^v<>"), cycle(["-", "--", "-", ":", "-.", "--", "-"])
        for m in METHODS:
            rs = [r for r in res["runs"] if r["method"] == m]
            h = [r["h_ms"] for r in rs]
            e = [r["max_error_rad"] if r["stable"] else np.nan for r in rs]
            line, = ax.semilogy(h, e, marker=next(marks), ls=next(styles), label=m)
            bad = [r["h_ms"] for r in rs if not r["stable"]]
            ax.semilogy(bad, [3.0] * len(bad), "x", color=line.get_color(), ms=9)
        ax.set_title(f"{key} (fastest pole {res['fastest_pole']:.0f} rad/s)")
        ax.set_xlabel("step h (ms)")
        ax.set_ylabel("max |q - q_BDF| (rad)")
        ax.grid(True, which="both", alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("Fixed-step integrators vs BDF, fingers III-V, 1 s open-loop test "
                 "(x at the top: unstable)")
    out.figure(fig, "integrator_errors", "Maximum joint-angle error against the BDF reference "
               "per method and step; an x at the top marks an unstable run.")

    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    j = 1  # III_theta4
    for ax, key, picks in ((axes[0], "rigid/reduced", [("euler", 5.0), ("rk4", 5.0),
                                                        ("imex_midpoint", 5.0)]),
                           (axes[1], "flexible/full", [("zoh_implicit", 5.0),
                                                        ("imex_euler", 5.0),
                                                        ("imex_midpoint", 5.0)])):
        res = results.get(key)
        if res is None:
            continue
        ref = res["ref"]
        ax.plot(ref.t, ref.x[:, j], "k-", lw=2.5, alpha=0.4, label="BDF reference")
        for m, h in picks:
            r = next((r for r in res["runs"] if r["method"] == m and r["h_ms"] == h), None)
            if r is not None and r["finite"]:
                ax.plot(r["trajectory"].t, r["trajectory"].x[:, j], lw=1, label=f"{m} {h:g} ms")
        ax.set_title(f"III_theta4, {key}")
        ax.set_xlabel("t (s)")
        ax.set_ylabel("rad")
        ax.legend(fontsize=8)
    out.figure(fig, "integrator_trajectories", "Joint III_theta4 under the test signal: BDF "
               "reference and fixed-step runs.")


def linearization_metrics(hand: HandModel) -> dict[str, Any]:
    """Table 3.1 (ours and the thesis's), its explanation, and the §4 model's ranks."""
    lin = lz.linearize(pl.build_plant(hand, FINGERS))
    eig = np.linalg.eigvals(lin.model.A)
    return {**lz.table_3_1(hand), "table_3_1_analysis": lz.table_3_1_analysis(hand),
            "model_4_1": {"fingers": list(FINGERS), "coupling": "rigid", "armature": "reduced",
                          "n": lin.model.n, "m": lin.model.m, "p": lin.model.p,
                          "eigenvalues_real_min": float(eig.real.min()),
                          "eigenvalues_real_max": float(eig.real.max()),
                          "ranks": lz.rank_report(lin.model)}}


def _linearization_report(out: ExperimentOutput, lm: dict) -> None:
    m41 = lm["model_4_1"]
    out.text("## The linearized 3-finger model of §4")
    out.text(f"Fingers {', '.join(m41['fingers'])} with rigid coupling and reduced armature, "
             f"linearized at rest hanging vertically (q0 = 0, u0 holding gravity): n = "
             f"{m41['n']} states (angles, rates), m = {m41['m']} voltage inputs, p = {m41['p']} "
             f"outputs (angles, rates); eigenvalues {m41['eigenvalues_real_min']:.4g} .. "
             f"{m41['eigenvalues_real_max']:.3g} rad/s. The thesis's ADAMS model names the "
             "fingers C, D and E (E hangs from the carpus like a thumb); we use III (middle), "
             "IV (index) and V (thumb).")
    rows = []
    for key in ("controllability", "observability"):
        r = m41["ranks"][key]
        rows.append([key, r["rank_numpy_default"], f"{r['sigma_max']:.3g} .. "
                     f"{r['sigma_min']:.3g}", r["scaled_rank_rtol"],
                     f"{r['scaled_sigma_max']:.3g} .. {r['scaled_sigma_min']:.3g}",
                     f"{r['pbh_min_relative_sigma']:.3g}",
                     "full" if r["pbh_full_rank"] else "DEFICIENT"])
    out.table(["test", "Kalman rank (numpy default tol.)", "singular values",
               f"scaled Kalman rank (rtol {m41['ranks']['rtol']:g})", "scaled singular values",
               "PBH min rel. sigma", "PBH"], rows)
    out.text("The unscaled Kalman matrices are hopeless numerically (A^23 with poles from "
             "-0.005 to -217 rad/s spans ~50 orders of magnitude), so numpy's rank under-counts; "
             "after balancing the states and scaling time and the input/output columns the "
             "Kalman ranks are full, and so is the PBH test: the model is controllable and "
             "observable (trivially so for observability, since C = I).")
    t, th, an = lm["table_3_1"], lm["thesis_table_3_1"], lm["table_3_1_analysis"]
    v = an["vertical"]
    motor_ratio = v["thesis_motor_inertia_for_our_damping"] / v["motor_inertia"]
    k_ratio = v["thesis_gravity_stiffness_for_our_damping"] / v["gravity_stiffness_joint"]
    out.text("## Linearized roots, Table 3.1 (finger III, theta4 alone with its drive)")
    out.text("Rigid coupling, reduced armature; the other joints of finger III fixed at 0. "
             "'Vertical' is the hand hanging (gravity along +x0, q0 = 0, the rest of Appendix "
             "A's G terms). 'Horizontal' is the palm facing down with the finger straight "
             "(gravity along -y0, q0 = 0): the gravity moment is largest there and u0 holds it, "
             "but its derivative, the gravity stiffness, is zero, so the slow root is 0.")
    out.table(["posture", "ours: root 1", "ours: root 2", "thesis: root 1", "thesis: root 2"],
              [[k, t[k][0], t[k][1], th[k][0], th[k][1]] for k in ("vertical", "horizontal")])
    out.text(
        f"The model is D s^2 + B s + K = 0 at the joint. Ours: D = {v['inertia_joint']:.4g} "
        f"kg m^2 (link {v['link_inertia_joint']:.3g} + reflected motor eta^2 eps Dm "
        f"{v['reflected_motor_inertia_joint']:.3g}), B = {v['damping_joint']:.4g} N m s "
        f"(of which the back-EMF eta^2 eps Km Kb/Ra is {v['electrical_damping_joint']:.4g}), "
        f"K = {v['gravity_stiffness_joint']:.4g} N m/rad. The fast root is about -B/D = "
        f"{v['fast_estimate']:.4g} (electrical damping over reflected inertia), the slow one "
        f"about -K/B = {v['slow_estimate']:.4g} (gravity stiffness over damping).\n\n"
        f"The thesis's roots give B/D = {v['thesis_B_over_D']:.4g} against our "
        f"{v['ours_B_over_D']:.4g}. With the datasheet damping that needs D = "
        f"{v['thesis_inertia_for_our_damping']:.3g} kg m^2, i.e. a motor-side inertia of "
        f"{v['thesis_motor_inertia_for_our_damping']:.3g} kg m^2 (ours: rotor + gearhead "
        f"{v['motor_inertia']:.3g}), {motor_ratio:.2f} times ours. Its slow root then needs "
        f"K = {v['thesis_gravity_stiffness_for_our_damping']:.3g} N m/rad, {k_ratio:.2f} "
        f"times ours: our finger III (scaled up from the index finger's Table A1 masses by "
        f"length^3) carries {1 / k_ratio:.2f} times the thesis's gravity moment. No single "
        f"parameter moves both roots onto the thesis's: the fast root is set by "
        f"inertia/damping, the slow one by stiffness/damping.\n\n"
        f"The thesis's horizontal slow root, {th['horizontal'][0]}, is "
        f"{an['thesis_horizontal_stiffness_ratio']:.3f} of its vertical stiffness: the gravity "
        f"stiffness of a finger {an['thesis_horizontal_equivalent_tilt_deg']:.2f} deg off "
        f"horizontal (or a centre of mass off the link axis); at exactly horizontal it is 0.")


def _armature_and_coupling_differences(results: dict) -> dict[str, float]:
    """How far apart the models' BDF responses are (max joint-angle difference, rad)."""
    ref = {k: r["ref"].x[:, r["q"]] for k, r in results.items()}
    pairs = {"full_vs_reduced_armature_rigid": ("rigid/full", "rigid/reduced"),
             "full_vs_reduced_armature_flexible": ("flexible/full", "flexible/reduced"),
             "flexible_vs_rigid_coupling_reduced": ("flexible/reduced", "rigid/reduced")}
    return {name: float(np.abs(ref[a] - ref[b]).max()) for name, (a, b) in pairs.items()
            if a in ref and b in ref}


def run(out: ExperimentOutput) -> None:
    hand = load_hand()
    results = study(hand, FINGERS, CONFIGS, STEPS, METHODS, T_FINAL, SUBSTEPS)
    out.text(__doc__.split("\n\n", 1)[1].strip())
    header = ["method", "h (ms)", "evals/step", "max error (rad)", "rate error (rad/s)", "stable",
              f"accurate (< {ACCURATE_RAD:g} rad)", "step-map radius", "us/step"]
    for key, res in results.items():
        r = res["reference"]
        out.text(f"## {key}: {res['n_states']} states, poles {res['fastest_pole']:.4g} .. "
                 f"{res['slowest_pole']:.3g} rad/s")
        out.text(f"BDF reference (rtol {r['rtol']:g}, atol {r['atol']:g}): {r['nfev']} "
                 f"evaluations, {r['wall_s']:.2f} s; max |q| {r['max_abs_q']:.3g} rad, max "
                 f"|q'| {r['max_abs_rate']:.3g} rad/s; its own "
                 f"error against rtol 1e-10/atol 1e-12: {r['error_vs_tighter_bdf_rad']:.2g} rad.")
        out.table(header, [_row(x) for x in res["runs"]])
        if res["substep_fixes"]:
            out.text("Sub-stepping the unstable or inaccurate runs: the fewest substeps "
                     f"(tried: {', '.join(map(str, SUBSTEPS))}) that make them stable, and "
                     "accurate:")
            out.table(header, [_row(x) for x in res["substep_fixes"]])
    text, rec = _recommendation(results)
    out.text("## Recommendation")
    out.text(text)
    out.text(_explanation(results))
    diffs = _armature_and_coupling_differences(results)
    out.text("Model differences (BDF, same test signal, max joint-angle difference): "
             + "; ".join(f"{k.replace('_', ' ')} {v:.3g} rad" for k, v in diffs.items()) + ".")
    _figures(out, results)
    lm = linearization_metrics(hand)
    _linearization_report(out, lm)
    out.metrics.update({
        "definitions": {"error": "max over time and joints of |q - q_BDF| (rad)",
                        "stable_factor": STABLE_FACTOR, "accurate_rad": ACCURATE_RAD,
                        "t_final_s": T_FINAL, "fingers": list(FINGERS)},
        "table": {k: _metrics_rows(v) for k, v in results.items()},
        "reference": {k: v["reference"] for k, v in results.items()},
        "poles": {k: [v["fastest_pole"], v["slowest_pole"]] for k, v in results.items()},
        "recommendation": rec, "model_differences_rad": diffs, "linearization": lm,
        "table_3_1": lm["table_3_1"], "thesis_table_3_1": lm["thesis_table_3_1"],
    })


def _explanation(results: dict) -> str:
    """Why: the stability limits from the fastest poles, against what the runs showed."""
    lines = []
    for key, res in results.items():
        lam = -res["fastest_pole"]
        lines.append(f"- {key}: fastest pole -{lam:.4g} rad/s, so explicit Euler needs h < "
                     f"2/|lambda| = {2e3 / lam:.3g} ms and RK4 h < 2.785/|lambda| = "
                     f"{2.785e3 / lam:.3g} ms.")
    return ("Explicit methods are only stable while h |lambda| stays inside their stability "
            "region:\n" + "\n".join(lines) + "\n\nThe full armature's pole (-Ra/L, about "
            "-9600 rad/s) makes every explicit method unstable at 1 ms and above; `zoh` "
            "integrates the armature (and the motor side) exactly over the step, which removes "
            "that limit. The flexible coupling's damping Bc on the light distal links gives "
            "poles beyond -10^4 rad/s on the joint side, which `zoh` leaves explicit; "
            "`zoh_implicit` takes the joint's own linear damping and coupling stiffness "
            "implicitly (one ABA call with a modified mass-matrix diagonal), but splits the "
            "joint from its motor, and that first-order splitting costs accuracy. `imex_euler` "
            "and `imex_midpoint` take the whole affine part (armature, motor, coupling, "
            "friction) implicitly and only the rigid-body terms explicitly, still with one ABA "
            "call: stable at every step for every configuration; the midpoint version is "
            "second order in the affine part (first order overall, through the rigid-body "
            "terms held over the step, but with a far smaller error) and so the most accurate "
            "per ABA call, but it is "
            "not L-stable: the stiffest modes (the flexible coupling on the light distal links) "
            "ring in the joint rates after a voltage step (see the rate-error column); "
            "`imex_euler` damps them and is first order. Sub-stepping fixes any method at a "
            "cost of n model evaluations per step.")
