"""Figures of the Chapter 4 / Appendix C reproduction (matplotlib, one call per figure)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from brahma.experiments.control.setup import NMM, U_MAX, ControlSetup, Scenario
from brahma.experiments.control.sim import ClosedLoopRun


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _colors(n: int) -> list:
    """One hue per finger (III blue, IV green, V red), darker for the distal joints."""
    plt = _plt()
    maps = [plt.get_cmap(c) for c in ("Blues", "Greens", "Reds")]
    shades = np.linspace(0.45, 0.95, 4)
    return [maps[(i // 4) % 3](shades[i % 4]) for i in range(n)]


def _limit_lines(ax) -> None:
    for s in (1, -1):
        ax.axhline(s * U_MAX, color="k", ls=":", lw=1)


def _finish(ax, ylabel: str, title: str) -> None:
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)


def scenario_figure(setup: ControlSetup, scenario: Scenario, nl: ClosedLoopRun,
                    lin: ClosedLoopRun):
    """2 x 3 panels as Fig. 4.3-4.20: references and angles, errors, rates, drive torques,
    voltages (nonlinear BDF), and the nonlinear minus linear angle difference."""
    plt = _plt()
    fig, ax = plt.subplots(2, 3, figsize=(15, 7.5), layout="constrained")
    col = _colors(nl.q.shape[1])
    for j in range(nl.q.shape[1]):
        c, lab = col[j], setup.joint_label(j)
        ax[0, 0].plot(nl.t, nl.ref[:, j], color=c, ls="--", lw=0.9)
        ax[0, 0].plot(nl.t, nl.q[:, j], color=c, lw=1.3, label=lab)
        ax[0, 1].plot(nl.t, nl.ref[:, j] - nl.q[:, j], color=c, lw=1.2)
        ax[0, 2].plot(nl.t, nl.v[:, j], color=c, lw=1.2)
        ax[1, 0].plot(nl.t, nl.tau_drive[:, j] * NMM, color=c, lw=1.2)
        ax[1, 1].plot(nl.t, nl.u[:, j], color=c, lw=1.2)
        ax[1, 2].plot(nl.t, (nl.q[:, j] - lin.q[:, j]) * 1e3, color=c, lw=1.2)
    _limit_lines(ax[1, 1])
    _finish(ax[0, 0], "angle (rad)", "reference (dashed) and joint angle")
    _finish(ax[0, 1], "error θ_ref − θ (rad)", "tracking error")
    _finish(ax[0, 2], "rate (rad/s)", "joint rate")
    _finish(ax[1, 0], "torque (N·mm)", "drive torque η ε τm at the joint")
    _finish(ax[1, 1], "voltage (V)", "armature voltage (±10 V dotted, not applied)")
    _finish(ax[1, 2], "θ_nonlinear − θ_linear (mrad)", "nonlinear plant minus linear model")
    fig.legend(*ax[0, 0].get_legend_handles_labels(), loc="outside right center",
               title="joint", fontsize=8)
    fig.suptitle(f"{scenario.title}: nonlinear plant (BDF, continuous servo), no saturation")
    return fig


def settling_figure(setup: ControlSetup, runs: dict, thesis: dict, expected: dict,
                    bands: Sequence[float]):
    """Fig. 4.21-4.23: the errors for the three sets (top), and the worst joint's normalized
    error on a log scale with the 2 % band, the thesis's times and 2π/|λmin| (bottom)."""
    plt = _plt()
    names = list(runs)
    fig, ax = plt.subplots(2, len(names), figsize=(15, 7.5), layout="constrained")
    for c, name in enumerate(names):
        nl, lin, scen = runs[name]
        col = _colors(nl.q.shape[1])
        for j in range(nl.q.shape[1]):
            ax[0, c].plot(nl.t, nl.ref[:, j] - nl.q[:, j], color=col[j], lw=1.1,
                          label=setup.joint_label(j))
        _finish(ax[0, c], "error θ_ref − θ (rad)", f"{scen.title}")
        a = np.array(scen.amplitude)
        dt_after = nl.t - scen.t0
        k = dt_after >= 0
        for run, style in ((nl, "-"), (lin, "--")):
            err = np.maximum(np.abs(run.ref - run.q)[k] / a, 1e-12)
            ax[1, c].semilogy(dt_after[k], err.max(axis=1), ls=style, lw=1.4, label=run.label)
        for b in bands:
            ax[1, c].axhline(b, color="gray", ls=":", lw=1)
            ax[1, c].text(0.59, b, f"{b:.2%} band", va="bottom", ha="right", fontsize=8)
        ax[1, c].axvline(thesis[name], color="tab:red", lw=1.2, label="thesis (read)")
        ax[1, c].axvline(expected[name], color="tab:green", lw=1.2, ls="-.",
                         label="2π/|λmin| (thesis expected)")
        ax[1, c].set_ylim(1e-6, 1.5)
        ax[1, c].set_xlim(0, 0.6)
        _finish(ax[1, c], "max_j |e_j| / step_j", "normalized error after the step")
        ax[1, c].set_xlabel("time after the step (s)")
    ax[1, 0].legend(fontsize=8, loc="lower left")
    fig.legend(*ax[0, 0].get_legend_handles_labels(), loc="outside right center",
               title="joint", fontsize=8)
    fig.suptitle("Step at 0.5 s for the eigenvalue sets 1, 2, 3 (Fig. 4.21-4.23)")
    return fig


def saturation_figure(setup: ControlSetup, cases: dict):
    """Per saturating scenario (title -> (runs, joint, t0)): the worst joint's angle, voltage
    and error with the ±10 V limit off, on, and on with the servo's anti-windup variants."""
    plt = _plt()
    fig, ax = plt.subplots(len(cases), 3, figsize=(15, 3.8 * len(cases)), layout="constrained",
                           squeeze=False)
    for r, (title, (runs, joint, t0)) in enumerate(cases.items()):
        for run in runs:
            ax[r, 0].plot(run.t, run.q[:, joint], lw=1.3, label=run.label)
            ax[r, 1].plot(run.t, run.u[:, joint], lw=1.3)
            ax[r, 2].plot(run.t, run.ref[:, joint] - run.q[:, joint], lw=1.3)
        ax[r, 0].plot(runs[0].t, runs[0].ref[:, joint], "k--", lw=0.9, label="reference")
        _limit_lines(ax[r, 1])
        lab = setup.joint_label(joint)
        _finish(ax[r, 0], "angle (rad)", f"{title}: {lab}")
        _finish(ax[r, 1], "voltage (V)", f"{lab}: armature voltage")
        _finish(ax[r, 2], "error (rad)", f"{lab}: tracking error")
        ax[r, 0].legend(fontsize=8)
        for a in ax[r]:
            a.set_xlim(t0 - 0.05, t0 + 0.4)
    fig.suptitle("Voltage limit ±10 V active (nonlinear plant; continuous servo by BDF, "
                 "discrete servo at 4 ms)")
    return fig


def discrete_figure(setup: ControlSetup, runs: Sequence[ClosedLoopRun], joint: int):
    """The step on the worst joint: continuous servo (BDF), discrete servo at 4 ms, linear."""
    plt = _plt()
    fig, ax = plt.subplots(1, 3, figsize=(15, 3.8), layout="constrained")
    for run in runs:
        style = "-" if run.t.size > 300 else ".-"
        ax[0].plot(run.t, run.q[:, joint], style, ms=2, lw=1.2, label=run.label)
        ax[1].plot(run.t, run.u[:, joint], style, ms=2, lw=1.2)
        ax[2].plot(run.t, run.tau_drive[:, joint] * NMM, style, ms=2, lw=1.2)
    _limit_lines(ax[1])
    lab = setup.joint_label(joint)
    _finish(ax[0], "angle (rad)", f"step, {lab}")
    _finish(ax[1], "voltage (V)", f"{lab}: armature voltage")
    _finish(ax[2], "torque (N·mm)", f"{lab}: drive torque")
    for a in ax:
        a.set_xlim(0.05, 0.45)
    ax[0].legend(fontsize=8)
    fig.suptitle("Continuous vs discrete (4 ms, forward-Euler integrators, ZOH) servo")
    return fig


def fastest_figure(cases: dict):
    """Per move: all voltages at the fastest duration T* and at a faster one (linear solid,
    nonlinear dashed), and the peak voltage against the duration."""
    plt = _plt()
    fig, ax = plt.subplots(len(cases), 3, figsize=(15, 3.8 * len(cases)), layout="constrained",
                           squeeze=False)
    for r, (title, c) in enumerate(cases.items()):
        for col, key in ((0, "at"), (1, "faster")):
            T, lin, nl = c[key]
            for j in range(lin.u.shape[1]):
                ax[r, col].plot(lin.t, lin.u[:, j], lw=1.1, color=_colors(12)[j])
                ax[r, col].plot(nl.t, nl.u[:, j], lw=0.9, ls="--", color=_colors(12)[j])
            _limit_lines(ax[r, col])
            peak = max(np.abs(lin.u).max(), np.abs(nl.u).max())
            _finish(ax[r, col], "voltage (V)",
                    f"{title}: T = {T * 1e3:.1f} ms, peak {peak:.2f} V")
            ax[r, col].set_xlim(0, T + 0.3)
        durations, peaks, T_star = c["scan"]
        ax[r, 2].plot(np.array(durations) * 1e3, peaks, "o-", ms=3)
        ax[r, 2].axhline(U_MAX, color="k", ls=":")
        ax[r, 2].axvline(T_star * 1e3, color="tab:red", label=f"T* = {T_star * 1e3:.1f} ms")
        _finish(ax[r, 2], "peak |u| (V)", f"{title}: peak voltage vs duration (linear)")
        ax[r, 2].set_xlabel("duration T (ms)")
        ax[r, 2].legend(fontsize=8)
    fig.suptitle("Fastest minimum-jerk move within ±10 V (solid: linear closed loop, dashed: "
                 "nonlinear plant, BDF, limit not applied)")
    return fig


def appendix_c_figure(runs: Sequence, title: str):
    """Fig. 5.9/5.10: position vs reference, error, voltage, motor torque (4 s, 4 ms)."""
    plt = _plt()
    fig, ax = plt.subplots(4, 1, figsize=(9, 10), layout="constrained", sharex=True)
    ax[0].plot(runs[0].t, runs[0].ref, color="tab:blue", lw=1.3, label="reference")
    for run, c in zip(runs, ("tab:green", "tab:orange"), strict=False):
        ax[0].plot(run.t, run.theta, color=c, lw=1.2, label=run.label)
        ax[1].plot(run.t, run.ref - run.theta, color=c, lw=1.2)
        ax[2].step(run.t, run.u, where="post", color=c, lw=1.0)
        ax[3].plot(run.t, run.torque * 1e3, color=c, lw=1.0)
    _limit_lines(ax[2])
    ax[0].legend(fontsize=8)
    for a, (lab, tt) in zip(ax, (("motor angle (rad)", "position and reference"),
                                 ("error (rad)", "error"), ("voltage (V)", "motor voltage"),
                                 ("torque (mN·m)", "motor torque at the motor shaft")),
                            strict=True):
        _finish(a, lab, tt)
    fig.suptitle(title)
    return fig


def lqr_figure(lqr_points: Sequence[dict], eig_points: Sequence[dict], named: Sequence[dict]):
    """Control energy against settling time: the LQR family, the eigenstructure family and
    the thesis's sets (linear closed loop, Eq. 4.17 step)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 5), layout="constrained")
    for pts, style, lab in ((lqr_points, "o-", "LQR, Q = q_z I on the integrators, R = I"),
                            (eig_points, "s-", "eigenstructure {a, a+10, a+20} x 12")):
        ax.loglog([p["settling_s"] for p in pts], [p["energy_V2s"] for p in pts], style,
                  ms=4, label=lab)
    for p in named:
        ax.plot(p["settling_s"], p["energy_V2s"], "k*", ms=11)
        ax.annotate(p["name"], (p["settling_s"], p["energy_V2s"]), textcoords="offset points",
                    xytext=(6, 6))
    ax.set_xlabel("2 % settling time, worst joint (s)")
    ax.set_ylabel("control energy ∫ Σ u² dt (V²·s)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=9)
    ax.set_title("Control energy vs settling time for the Eq. 4.17 step (linear closed loop)")
    return fig
