"""Appendix A: inverse dynamics of the index finger along the sigmoid motion (Fig. A3-A16).

θ4, θ5 and θ6 follow the same sigmoid (Fig. A3) over 1.1 s, then twice as fast over 0.55 s
(Fig. A10); the hand is vertical (the parameter file's default posture) and θ3 = 0. The joint
torques come from the closed form (Eq. A9, `brahma.model.lagrange`), split into inertia (D θ̈),
centripetal/Coriolis (C θ̇) and gravity (G), and are cross-checked against Pinocchio's RNEA.
Joint friction β θ̇ is not part of the thesis's split (its Fig. A7-A9 show three parts), so the
compared torque is the rigid-body one, D θ̈ + C θ̇ + G; the friction torque is reported aside.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin
from scipy.optimize import brentq, least_squares

from brahma.control.references import Motion, sigmoid
from brahma.experiments.output import ExperimentOutput
from brahma.model import lagrange as lg
from brahma.model.lagrange_derivation import PARAM_NAMES
from brahma.model.multibody import build_model
from brahma.model.params import HandModel, load_hand

FINGER = "IV"
JOINTS = ("theta4", "theta5", "theta6")
DURATION_S = 1.1  # Fig. A7-A9 time axis; Fig. A14-A16: half of it
PEAK_RATE = 1.0  # rad/s at 1x (§3.1: "up to 1 rad/s", "2 rad/s"); sets the amplitude
SHAPE = "cubic"  # the sigmoid's shape (the thesis gives no formula; see references.sigmoid)
DT = 1e-3  # s, sampling of the trajectory
HOLD = 0.05 / 1.1  # rest before and after the motion, as a fraction of its duration
NMM = 1e3  # N*m -> N*mm
THESIS_PEAK_NMM = {"theta4": 6.5, "theta5": 2.3, "theta6": 0.45}  # Fig. A7-A9, A14-A16
THESIS_SHARE = {"1x": "negligible", "2x": 0.05}  # §3.1: inertia + centripetal influence
# lower ends of the torque axes of Fig. A7-A9 (1x) and A14-A16 (2x), from the extracted text
THESIS_AXIS_MIN_NMM = {"1x": {"theta4": -1.0, "theta5": -0.5, "theta6": -0.1},
                       "2x": {"theta4": -2.0, "theta5": -1.0, "theta6": -0.2}}
SPEEDS = {"1x": 1.0, "2x": 2.0}
SHARE_DEFINITION = ("max over time of |inertia + centripetal/Coriolis torque| divided by max "
                    "over time of |rigid-body torque|, per joint")
RMS_SHARE_DEFINITION = "RMS over the motion of (inertia + centripetal/Coriolis) / RMS of the torque"

_SLOPE = {"cubic": 1.5, "quintic": 1.875}  # peak rate = slope * amplitude / duration
_FORMULA = {"cubic": "3τ² − 2τ³, ADAMS STEP", "quintic": "10τ³ − 15τ⁴ + 6τ⁵"}


@dataclass(frozen=True)
class Trajectory:
    """One inverse-dynamics run along a motion."""

    t: np.ndarray  # (N,) s
    motion: Motion  # (N, 3) θ, θ̇, θ̈
    split: lg.TorqueSplit  # (N, 3) N*m
    kinetic: np.ndarray  # (N,) J
    potential: np.ndarray  # (N,) J, zero with every centre of mass at the MCP level


def amplitude(peak_rate: float = PEAK_RATE, duration: float = DURATION_S,
              shape: str = SHAPE) -> float:
    """The sigmoid's amplitude (rad) that gives `peak_rate` over `duration`."""
    return peak_rate * duration / _SLOPE[shape]


def sigmoid_motion(duration: float, amp: float, shape: str = SHAPE) -> tuple[np.ndarray, Motion]:
    """θ4 = θ5 = θ6 = sigmoid from 0 to `amp` over `duration` (Fig. A3, A10), sampled at DT,
    with a hold of HOLD * duration before and after (the thesis's axes run to 1.2 and 0.6 s)."""
    hold = HOLD * duration
    t = np.linspace(0.0, duration + 2 * hold, round((duration + 2 * hold) / DT) + 1)
    return t, sigmoid(t, np.zeros(3), np.full(3, amp), duration, t0=hold, kind=shape)


def inverse_dynamics_run(model: lg.FingerDynamics, t: np.ndarray,
                         motion: Motion) -> Trajectory:
    """Torques (Eq. A9), their parts and the energies along the motion."""
    split = lg.torque_split(model, motion.position, motion.rate, motion.acceleration)
    kinetic = np.array([lg.kinetic_energy(model, q, dq)
                        for q, dq in zip(motion.position, motion.rate, strict=True)])
    potential = np.array([lg.potential_energy(model, q) for q in motion.position])
    return Trajectory(t, motion, split, kinetic, potential)


def pinocchio_check(hand: HandModel, run: Trajectory, posture: str | None = None) -> dict:
    """Largest differences to Pinocchio along the run, each relative to the largest value of
    the quantity along the run: RNEA torque, kinetic energy, potential energy change."""
    model = build_model(hand, (FINGER,), posture)
    data = model.createData()
    tau_pin, k_pin, p_pin = [], [], []
    for q3, dq3, ddq3 in zip(*run.motion, strict=True):
        q, v, a = (np.concatenate([[0.0], x]) for x in (q3, dq3, ddq3))
        tau_pin.append(pin.rnea(model, data, q, v, a)[1:])
        k_pin.append(pin.computeKineticEnergy(model, data, q, v))
        p_pin.append(pin.computePotentialEnergy(model, data, q))
    tau_pin = np.array(tau_pin)
    tau_err = (np.linalg.norm(run.split.rigid_body - tau_pin, axis=1).max()
               / np.linalg.norm(tau_pin, axis=1).max())
    k_err = np.abs(np.array(k_pin) - run.kinetic).max() / run.kinetic.max()
    dp_pin = np.array(p_pin) - p_pin[0]
    dp_ours = run.potential - run.potential[0]
    return {"rnea_torque": float(tau_err), "kinetic_energy": float(k_err),
            "potential_energy_change": float(np.abs(dp_pin - dp_ours).max()
                                             / np.abs(dp_ours).max())}


def peaks_nmm(run: Trajectory) -> np.ndarray:
    """Peak |D θ̈ + C θ̇ + G| per joint, N*mm."""
    return np.abs(run.split.rigid_body).max(axis=0) * NMM


def dynamic_share(run: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """(peak share, RMS share) of the inertia + centripetal/Coriolis torque, per joint."""
    dyn = run.split.inertia + run.split.coriolis
    total = run.split.rigid_body
    peak = np.abs(dyn).max(axis=0) / np.abs(total).max(axis=0)
    rms = np.sqrt((dyn**2).mean(axis=0) / (total**2).mean(axis=0))
    return peak, rms


def with_lengths(model: lg.FingerDynamics, aB: float, aC: float, aD: float) -> lg.FingerDynamics:
    """The same finger with other link lengths and the centres of mass at mid-length."""
    p = dict(zip(PARAM_NAMES, model.params, strict=True))
    p.update(aB=aB, aC=aC, cx4=aB / 2, cy4=0.0, cx5=aC / 2, cy5=0.0, cx6=aD / 2, cy6=0.0)
    return replace(model, params=tuple(p[n] for n in PARAM_NAMES), tip_length=aD)


def implied_lengths(model: lg.FingerDynamics, t: np.ndarray, motion: Motion,
                    target_nmm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Link lengths (m) for which the peak torques equal `target_nmm`, masses and Izz kept,
    centres of mass at mid-length; returns (lengths, peaks reached in N*mm)."""
    def residual(lengths: np.ndarray) -> np.ndarray:
        run = inverse_dynamics_run(with_lengths(model, *lengths), t, motion)
        return peaks_nmm(run) / target_nmm - 1.0

    p = dict(zip(PARAM_NAMES, model.params, strict=True))
    x0 = np.array([p["aB"], p["aC"], 2 * p["cx6"]])
    sol = least_squares(residual, x0, bounds=(0.005, 0.3), x_scale=x0, xtol=1e-10)
    return sol.x, (sol.fun + 1.0) * target_nmm


def rate_for_share(model: lg.FingerDynamics, share: float, amp: float) -> float:
    """Peak joint rate (rad/s) at which joint 4's peak share of inertia + centripetal torque
    reaches `share`, for the sigmoid of amplitude `amp`."""
    def f(rate: float) -> float:
        t, motion = sigmoid_motion(_SLOPE[SHAPE] * amp / rate, amp)
        return dynamic_share(inverse_dynamics_run(model, t, motion))[0][0] - share

    return brentq(f, 0.05, 5.0, xtol=1e-4)


def _plot_motion(out: ExperimentOutput, runs: dict[str, Trajectory]) -> None:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 3, figsize=(13, 3.6), layout="constrained")
    for key, run in runs.items():
        ax[0].plot(run.t, run.motion.position[:, 0], label=key)
        ax[1].plot(run.t, run.motion.rate[:, 0], label=key)
        ax[2].plot(run.t, run.motion.acceleration[:, 0], label=key)
    for a, label in zip(ax, ("θ (rad)", "θ̇ (rad/s)", "θ̈ (rad/s²)"), strict=True):
        a.set_xlabel("time (s)")
        a.set_ylabel(label)
        a.grid(alpha=0.3)
    ax[0].legend(title="speed")
    fig.suptitle("Sigmoid input applied to θ4, θ5 and θ6 (Fig. A3 at 1x, Fig. A10 at 2x)")
    out.figure(fig, "fig_A3_A10_sigmoid", "Fig. A3/A10: the sigmoid joint motion, 1x and 2x")


def _plot_run(out: ExperimentOutput, key: str, run: Trajectory, figs: tuple[str, ...]) -> None:
    import matplotlib.pyplot as plt

    e_fig, t_fig, s_fig = figs
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.6), layout="constrained")
    ax[0].plot(run.t, run.kinetic * 1e3)
    ax[0].set_ylabel("kinetic energy K (mJ)")
    ax[1].plot(run.t, (run.potential - run.potential[0]) * 1e3)
    ax[1].set_ylabel("potential energy P − P(0) (mJ)")
    for a in ax:
        a.set_xlabel("time (s)")
        a.grid(alpha=0.3)
    out.figure(fig, f"fig_{e_fig}_energy_{key}",
               f"Fig. {e_fig.replace('_', '/')}: kinetic and potential energy, {key} speed")

    fig, ax = plt.subplots(figsize=(6, 3.6), layout="constrained")
    for j in range(len(JOINTS)):
        ax.plot(run.t, run.split.rigid_body[:, j] * NMM, label=f"τ{j + 4}")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("joint torque (N·mm)")
    ax.grid(alpha=0.3)
    ax.legend()
    out.figure(fig, f"fig_{t_fig}_torques_{key}", f"Fig. {t_fig}: joint torques, {key} speed")

    fig, ax = plt.subplots(1, 3, figsize=(14, 3.8), layout="constrained")
    parts = (("torque", run.split.rigid_body), ("inertia", run.split.inertia),
             ("centripetal/Coriolis", run.split.coriolis), ("gravity", run.split.gravity))
    for a, j in zip(ax, (2, 1, 0), strict=True):  # the thesis's order: joint 6, 5, 4
        for label, values in parts:
            a.plot(run.t, values[:, j] * NMM, label=label, lw=2 if label == "torque" else 1.2)
        a.set_title(f"joint {j + 4}")
        a.set_xlabel("time (s)")
        a.set_ylabel("torque (N·mm)")
        a.grid(alpha=0.3)
    ax[0].legend()
    out.figure(fig, f"fig_{s_fig}_split_{key}",
               f"Fig. {s_fig.replace('_', '-')}: torque of joints 6, 5, 4 and its parts, "
               f"{key} speed")


def _csv(out: ExperimentOutput, key: str, run: Trajectory) -> None:
    cols: dict[str, np.ndarray] = {"t_s": run.t}
    for j, name in enumerate(JOINTS):
        cols[f"{name}_rad"] = run.motion.position[:, j]
        cols[f"{name}_rate_rad_s"] = run.motion.rate[:, j]
        cols[f"{name}_acc_rad_s2"] = run.motion.acceleration[:, j]
    for j, name in enumerate(JOINTS):
        for part in ("inertia", "coriolis", "gravity", "friction", "rigid_body"):
            cols[f"tau_{name}_{part}_Nmm"] = getattr(run.split, part)[:, j] * NMM
    cols["kinetic_J"] = run.kinetic
    cols["potential_J"] = run.potential
    out.csv(f"dynamics_{key}", cols)


def run(out: ExperimentOutput) -> None:
    hand = load_hand()
    model = lg.finger_dynamics(hand, FINGER)
    amp = amplitude()
    runs = {}
    for key, speed in SPEEDS.items():
        t, motion = sigmoid_motion(DURATION_S / speed, amp)
        runs[key] = inverse_dynamics_run(model, t, motion)
    thesis = np.array([THESIS_PEAK_NMM[j] for j in JOINTS])
    f = hand.fingers[FINGER]
    m = out.metrics
    m["setup"] = {"finger": FINGER, "posture": hand.default_posture, "theta3_rad": 0.0,
                  "sigmoid_shape": SHAPE, "amplitude_rad": amp,
                  "duration_s": {k: DURATION_S / s for k, s in SPEEDS.items()},
                  "lengths_mm": [x * 1e3 for x in f.lengths],
                  "masses_g": [link.mass * 1e3 for link in f.links[1:]]}
    m["thesis"] = {"peak_torque_Nmm": THESIS_PEAK_NMM, "dynamic_share": THESIS_SHARE,
                   "split_figure_axis_min_Nmm": THESIS_AXIS_MIN_NMM}
    m["dynamic_share_definition"] = SHARE_DEFINITION
    m["dynamic_share_rms_definition"] = RMS_SHARE_DEFINITION
    for key in ("peak_rate_rad_s", "peak_torque_Nmm", "ratio_to_thesis", "dynamic_share",
                "dynamic_share_rms", "peak_inertia_Nmm", "peak_coriolis_Nmm",
                "peak_friction_Nmm", "lowest_plotted_Nmm", "pinocchio_max_rel_error"):
        m[key] = {}
    for key, r in runs.items():
        pk = peaks_nmm(r)
        share, share_rms = dynamic_share(r)
        m["peak_rate_rad_s"][key] = float(np.abs(r.motion.rate).max())
        m["peak_torque_Nmm"][key] = dict(zip(JOINTS, pk, strict=True))
        m["ratio_to_thesis"][key] = dict(zip(JOINTS, pk / thesis, strict=True))
        m["dynamic_share"][key] = dict(zip(JOINTS, share, strict=True))
        m["dynamic_share_rms"][key] = dict(zip(JOINTS, share_rms, strict=True))
        for name, part in (("inertia", r.split.inertia), ("coriolis", r.split.coriolis),
                           ("friction", r.split.friction)):
            m[f"peak_{name}_Nmm"][key] = dict(zip(JOINTS, np.abs(part).max(0) * NMM,
                                                  strict=True))
        plotted = np.stack([r.split.rigid_body, r.split.inertia, r.split.coriolis,
                            r.split.gravity])
        m["lowest_plotted_Nmm"][key] = dict(zip(JOINTS, plotted.min(axis=(0, 1)) * NMM,
                                                strict=True))
        m["pinocchio_max_rel_error"][key] = pinocchio_check(hand, r)
    # what the thesis's numbers imply for this model
    t1, motion1 = runs["1x"].t, runs["1x"].motion
    lengths, reached = implied_lengths(model, t1, motion1, thesis)
    m["implied_lengths_mm"] = dict(zip(("aB", "aC", "aD"), lengths * 1e3, strict=True))
    m["implied_lengths_reached_Nmm"] = dict(zip(JOINTS, reached, strict=True))
    amps = np.linspace(0.1, 1.6, 31)
    tau4 = [peaks_nmm(inverse_dynamics_run(model, *sigmoid_motion(DURATION_S, a)))[0]
            for a in amps]
    best = int(np.argmax(tau4))
    m["max_tau4_over_amplitude_Nmm"] = {"tau4": tau4[best], "amplitude_rad": amps[best]}
    m["peak_rate_for_5pct_share_rad_s"] = rate_for_share(model, 0.05, amp)
    alt = {}
    for shape in _SLOPE:
        a_s = amplitude(shape=shape)
        alt[shape] = {"amplitude_rad": a_s}
        for key, speed in SPEEDS.items():
            r = inverse_dynamics_run(model, *sigmoid_motion(DURATION_S / speed, a_s, shape))
            alt[shape][key] = {"peak_torque_Nmm": peaks_nmm(r).tolist(),
                               "dynamic_share": dynamic_share(r)[0].tolist()}
    m["sigmoid_shape_sensitivity"] = alt

    _plot_motion(out, runs)
    _plot_run(out, "1x", runs["1x"], ("A4_A5", "A6", "A7_A9"))
    _plot_run(out, "2x", runs["2x"], ("A11_A12", "A13", "A14_A16"))
    for key, r in runs.items():
        _csv(out, key, r)
    _report(out, hand, runs)


def _report(out: ExperimentOutput, hand: HandModel, runs: dict[str, Trajectory]) -> None:
    m = out.metrics
    s = m["setup"]
    out.text("## Setup\n\n"
             f"Index finger (IV), hand vertical (gravity along +x0), θ3 = 0. θ4, θ5 and θ6 all "
             f"follow one {s['sigmoid_shape']} sigmoid ({_FORMULA[SHAPE]}) from 0 to "
             f"{s['amplitude_rad']:.3f} rad over {DURATION_S} s (1x) and {DURATION_S / 2} s "
             "(2x), with a short rest before and after. The thesis's Fig. A3 is an image "
             "without its formula or amplitude, so the "
             f"amplitude is set to make the peak joint rate {PEAK_RATE:g} rad/s at 1x and "
             f"{2 * PEAK_RATE:g} rad/s at 2x, the two speeds named in §3.1. Link lengths "
             f"(mm) {', '.join(f'{x:.2f}' for x in s['lengths_mm'])} (anthropometry), masses "
             f"(g) {', '.join(f'{x:g}' for x in s['masses_g'])} and Izz from Table A1, centres "
             "of mass at mid-length (parameter file). Torques are the closed form D θ̈ + C θ̇ + G "
             "(Eq. A9); joint friction β θ̇ is excluded from the comparison (the thesis's split "
             "has three parts) and listed separately.")
    rows = []
    for j, name in enumerate(JOINTS):
        rows.append([f"τ{j + 4}", THESIS_PEAK_NMM[name], m["peak_torque_Nmm"]["1x"][name],
                     m["ratio_to_thesis"]["1x"][name], m["peak_torque_Nmm"]["2x"][name],
                     m["ratio_to_thesis"]["2x"][name], m["peak_friction_Nmm"]["1x"][name]])
    out.text("## Peak joint torques")
    out.table(["joint", "thesis (N·mm)", "ours 1x", "ratio 1x", "ours 2x", "ratio 2x",
               "friction β θ̇ 1x (not included)"], rows)
    rows = []
    for j, name in enumerate(JOINTS):
        rows.append([f"joint {j + 4}", m["dynamic_share"]["1x"][name],
                     m["dynamic_share_rms"]["1x"][name], m["dynamic_share"]["2x"][name],
                     m["dynamic_share_rms"]["2x"][name]])
    out.text("## Share of inertia + centripetal/Coriolis torque\n\n"
             f"Peak share: {SHARE_DEFINITION}. RMS share: {RMS_SHARE_DEFINITION}. "
             f"Thesis (§3.1): negligible up to 1 rad/s, about 5 % at 2 rad/s. Peak rates here: "
             f"{m['peak_rate_rad_s']['1x']:.3f} and {m['peak_rate_rad_s']['2x']:.3f} rad/s.")
    out.table(["joint", "peak share 1x", "RMS share 1x", "peak share 2x", "RMS share 2x"], rows)
    il = m["implied_lengths_mm"]
    mx = m["max_tau4_over_amplitude_Nmm"]
    pin_err = max(v for r in m["pinocchio_max_rel_error"].values() for v in r.values())
    sens = m["sigmoid_shape_sensitivity"]["quintic"]
    out.text(
        "## Differences from the thesis, measured\n\n"
        "- **Joint 6 agrees** (ratio "
        f"{m['ratio_to_thesis']['1x']['theta6']:.2f}): its peak is gravity on the distal link "
        "held horizontal, m6 g aD/2, so it depends only on the distal mass (Table A1, 5 g) and "
        "length; our anthropometric aD reproduces the thesis's 0.45 N·mm.\n"
        "- **Joints 5 and 4 are lower** (ratios "
        f"{m['ratio_to_thesis']['1x']['theta5']:.2f} and "
        f"{m['ratio_to_thesis']['1x']['theta4']:.2f}). The masses are the thesis's; a "
        "uniform mass scale cannot explain ratios that differ by joint. The link lengths can: "
        "keeping Table A1's masses and Izz, the lengths that reproduce all three thesis peaks "
        f"along the same motion are aB = {il['aB']:.1f}, aC = {il['aC']:.1f}, "
        f"aD = {il['aD']:.1f} mm (ours {', '.join(f'{x:.1f}' for x in s['lengths_mm'])}): "
        "the thesis's CAD finger had longer proximal and middle phalanges than the "
        "anthropometric defaults. The amplitude cannot explain it either: over common "
        f"amplitudes 0.1-1.6 rad the largest τ4 peak is {mx['tau4']:.2f} N·mm (at "
        f"{mx['amplitude_rad']:.2f} rad), below 6.5.\n"
        "- **The inertia + centripetal share is larger than the thesis states.** At 1x "
        f"(1 rad/s) it is {m['dynamic_share']['1x']['theta4']:.1%} on joint 4, at 2x "
        f"{m['dynamic_share']['2x']['theta4']:.1%}; our model reaches the thesis's 5 % at a "
        f"peak rate of {m['peak_rate_for_5pct_share_rad_s']:.2f} rad/s. The inertia torque "
        "grows with the square of the speed while gravity does not, so doubling the speed "
        "quadruples the share, whatever 'negligible' means at 1x. The "
        "thesis's own split figures point the same way (table below): Excel scales an axis to "
        "include every plotted series, and the lower ends of the torque axes double from 1x to "
        "2x, so some part (here the decelerating inertia torque) dips to the order of −1 N·mm "
        "on joint 4 at 2x, as ours does: about 15 % of the peak torque, not 5 % (an inference "
        "from the axis labels in the extracted text; the curves themselves are images).\n"
        "- **Shape of the sigmoid**: with the quintic (minimum-jerk) sigmoid at the same peak "
        f"rates, the peaks are {', '.join(f'{x:.2f}' for x in sens['1x']['peak_torque_Nmm'])}"
        f" N·mm and the 2x joint-4 share {sens['2x']['dynamic_share'][0]:.1%}: the joint-4 "
        "and -5 peaks (and so the implied lengths) move with the unknown shape and "
        "amplitude; the 2x share stays far above 5 % and joint 6 still agrees.\n"
        "- The thesis says the Coriolis terms vanish for lack of prismatic joints; they do "
        "not (terms in θ̇4 θ̇5 sin θ5 etc. are in C θ̇ here, and the whole C θ̇ matches "
        "Pinocchio). They are small along this motion: peak |C θ̇| on joint 4 is "
        f"{m['peak_coriolis_Nmm']['2x']['theta4']:.3f} N·mm at 2x.\n"
        f"- Cross-check: Pinocchio's RNEA and energies agree to a relative {pin_err:.1e} "
        "along both runs.")
    rows = [[f"joint {j + 4}", key, THESIS_AXIS_MIN_NMM[key][name],
             m["lowest_plotted_Nmm"][key][name]]
            for key in SPEEDS for j, name in enumerate(JOINTS)]
    out.text("Lowest value of the plotted torque parts vs the lower end of the thesis's axis:")
    out.table(["joint", "speed", "thesis axis min (N·mm)", "our lowest plotted (N·mm)"], rows)

