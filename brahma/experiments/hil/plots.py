"""Figures of the HIL chapter, laid out like the thesis's (Fig. 5.9-5.10, 5.14-5.15, 5.18-5.19,
5.22-5.23, 5.25-5.27) plus the lag-source figures."""

from __future__ import annotations

import textwrap
from collections.abc import Mapping, Sequence

import numpy as np

from brahma.experiments.hil.finger import FingerRun
from brahma.experiments.hil.motor import MotorRun

U_MAX = 10.0
JOINT_LABELS = ("θ3", "θ4", "θ5", "θ6")


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _finish(ax, ylabel: str, title: str | None = None) -> None:
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    if title:
        ax.set_title(title, fontsize=10)


def _limits(ax) -> None:
    for v in (U_MAX, -U_MAX):
        ax.axhline(v, color="gray", ls=":", lw=1)


def h1_figure(run: MotorRun, title: str):
    """Fig. 5.10's four scopes: position and reference, error, motor voltage, motor torque."""
    plt = _plt()
    c, m = run.controller, run.motor
    fig, ax = plt.subplots(4, 1, figsize=(9, 9), sharex=True, layout="constrained")
    ax[0].plot(c.t, c.reference, color="tab:blue", lw=1.3, label="reference (desired)")
    ax[0].plot(m.t, m.theta, color="tab:green", lw=1.3, label="motor position (model)")
    ax[0].legend(fontsize=8, loc="upper right")
    _finish(ax[0], "angle (rad)", title)
    ax[1].plot(c.t, c.reference - c.theta[:, 0], color="tab:red", lw=1.2)
    _finish(ax[1], "error (rad)", "error measured by the controller (reference − encoder)")
    ax[2].plot(m.t, m.volts, color="tab:purple", lw=1.2)
    _limits(ax[2])
    _finish(ax[2], "voltage (V)", "motor voltage (IP220 output)")
    ax[3].plot(m.t, m.torque * 1e3, color="tab:brown", lw=1.2)
    _finish(ax[3], "torque (mN·m)", "motor torque at the motor shaft, Km (V − Kb ω)/Ra")
    ax[3].set_xlabel("time (s)")
    return fig


def h2_figure(run: MotorRun, title: str):
    """Fig. 5.14-5.15 (5.18-5.19): reference, simulated and physical response; both voltages;
    and their difference."""
    plt = _plt()
    c = run.controller
    fig, ax = plt.subplots(3, 1, figsize=(9, 8), sharex=True, layout="constrained")
    ax[0].plot(c.t, c.reference, color="tab:blue", lw=1.3, label="1) reference")
    ax[0].plot(c.t, c.theta[:, 0], color="tab:green", lw=1.3, label="2) simulated motor")
    ax[0].plot(c.t, c.theta[:, 1], color="tab:red", lw=1.1, ls="--",
               label="3) physical motor (device node)")
    ax[0].legend(fontsize=8, loc="upper right")
    _finish(ax[0], "angle (rad)", title)
    ax[1].plot(c.t, c.u[:, 0], color="tab:green", lw=1.2, label="1) control, simulated")
    ax[1].plot(c.t, c.u[:, 1], color="tab:red", lw=1.0, ls="--", label="2) control, physical")
    _limits(ax[1])
    ax[1].legend(fontsize=8, loc="upper right")
    _finish(ax[1], "voltage (V)", "control signals")
    ax[2].plot(c.t, c.theta[:, 1] - c.theta[:, 0], color="k", lw=1.1)
    _finish(ax[2], "rad", "physical − simulated position")
    ax[2].set_xlabel("time (s)")
    return fig


def attribution_figure(table: Mapping[str, Mapping[str, Mapping[str, float]]]):
    """Per reference: the RMS difference to the simulated motor of device models that differ
    from the nominal one in one respect (offline replicas)."""
    plt = _plt()
    refs = list(table)
    names = list(next(iter(table.values())))
    fig, ax = plt.subplots(1, len(refs), figsize=(6 * len(refs), 4.5), layout="constrained",
                           squeeze=False)
    for a, ref in zip(ax[0], refs, strict=True):
        vals = [table[ref][n]["rms_difference_rad"] for n in names]
        a.barh(range(len(names)), vals, color="tab:gray")
        a.set_yticks(range(len(names)), names, fontsize=8)
        a.invert_yaxis()
        _finish(a, "", f"{ref}: RMS(physical − simulated), one difference at a time")
        a.set_xlabel("rad (motor shaft)")
    return fig


def signals_figure(t: np.ndarray, ref: np.ndarray):
    """Fig. 5.22: the test signals theta3..theta6."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(9, 3.6), layout="constrained")
    for j in range(ref.shape[1]):
        ax.plot(t, ref[:, j], lw=1.4, label=JOINT_LABELS[j])
    ax.legend(fontsize=8)
    _finish(ax, "reference (rad)", "test signals of one finger (project's Fig. 5.22)")
    ax.set_xlabel("time (s)")
    return fig


def joints_figure(run: FingerRun, ref: np.ndarray, title: str):
    """Fig. 5.23 / 5.25: the joint responses theta3..theta6 with their references (dotted)."""
    plt = _plt()
    tr = run.trace
    fig, ax = plt.subplots(figsize=(9, 4), layout="constrained")
    for j in range(tr.q.shape[1]):
        line, = ax.plot(tr.t, tr.q[:, j], lw=1.4, label=JOINT_LABELS[j])
        ax.plot(tr.t, ref[:, j], ls=":", lw=1, color=line.get_color())
    ax.legend(fontsize=8)
    _finish(ax, "joint angle (rad)", title)
    ax.set_xlabel("time (s)")
    return fig


def theta5_figure(runs: Sequence[FingerRun], ref: np.ndarray, joint: int, eta: float):
    """Fig. 5.26: the input, the motor's output-shaft angle (theta_m / eta) and the joint angle
    theta5, for each hybrid run."""
    plt = _plt()
    fig, ax = plt.subplots(len(runs), 1, figsize=(9, 3.4 * len(runs)), sharex=True,
                           layout="constrained", squeeze=False)
    for a, run in zip(ax[:, 0], runs, strict=True):
        tr = run.trace
        a.plot(tr.t, ref[:, joint], color="tab:blue", lw=1.2, label="input (reference)")
        a.plot(tr.t, tr.theta_m[:, joint] / eta, color="tab:red", lw=1.1,
               label="motor output shaft θm/η (device sample the simulation holds)")
        a.plot(tr.t, tr.q[:, joint], color="tab:green", lw=1.2, ls="--",
               label="joint θ5 (simulated, through the coupling)")
        a.legend(fontsize=8, loc="upper right")
        _finish(a, "rad", run.spec.label)
    ax[-1, 0].set_xlabel("time (s)")
    return fig


def compare_figure(base: FingerRun, runs: Sequence[FingerRun], lags: Mapping[str, Sequence],
                   zooms: Sequence[tuple[float, float]]):
    """Fig. 5.27: classical (solid) against hybrid (dashed) per joint; right, a zoom on the
    middle of each joint's first rise, where a lag shows as a horizontal shift."""
    plt = _plt()
    m = base.trace.q.shape[1]
    fig, ax = plt.subplots(m, 2, figsize=(13, 2.6 * m), layout="constrained",
                           gridspec_kw={"width_ratios": [2.2, 1]})
    tb = base.trace
    styles = ("--", "-.", ":")
    for j in range(m):
        for col in (0, 1):
            a = ax[j, col]
            a.plot(tb.t, tb.q[:, j], color="k", lw=1.4, label=f"classical HIL ({base.spec.label})")
            for run, st in zip(runs, styles, strict=False):
                lag = lags[run.spec.label][j]
                a.plot(run.trace.t, run.trace.q[:, j], ls=st, lw=1.3,
                       label=f"{run.spec.label}: lag {lag:+.2f} ms")
            _finish(a, f"{JOINT_LABELS[j]} (rad)")
        lo, hi = zooms[j]
        sel = (tb.t >= lo) & (tb.t <= hi)
        ax[j, 1].set_xlim(lo, hi)
        y0, y1 = np.nanmin(tb.q[sel, j]), np.nanmax(tb.q[sel, j])
        pad = 0.15 * max(y1 - y0, 1e-4)
        ax[j, 1].set_ylim(y0 - pad, y1 + pad)
        ax[j, 0].legend(fontsize=7, loc="upper right")
    ax[0, 0].set_title("classical (solid) vs hybrid (dashed) HIL, one finger", fontsize=10)
    ax[0, 1].set_title("zoom: middle of each joint's first rise", fontsize=10)
    ax[-1, 0].set_xlabel("time (s)")
    ax[-1, 1].set_xlabel("time (s)")
    return fig


def lag_sources_figure(runs: Sequence[FingerRun], breakdown: Mapping[str, Mapping]):
    """Where the lag comes from (hybrid runs): how old (in ticks) the device reading the
    simulation used was, the device sample's age at the hybrid coupling's read, and per run the
    measured theta5 lag against the predictions and the device's own motion lag."""
    plt = _plt()
    fig, ax = plt.subplots(1, 3, figsize=(17, 4.8), layout="constrained",
                           gridspec_kw={"width_ratios": [1, 1, 1.4]})
    width = 0.8 / max(1, len(runs))
    for i, run in enumerate(runs):
        probe = run.trace.probe
        if probe is None:
            continue
        keys, counts = np.unique(probe.read_lag_ticks(), return_counts=True)
        sel = keys <= 8
        ax[0].bar(keys[sel] + (i - (len(runs) - 1) / 2) * width, counts[sel] / counts.sum(),
                  width=width, label=run.spec.label)
        age = probe.sample_ages_s()
        if age.size:
            ax[1].hist(age * 1e3, bins=np.linspace(0, 4, 41), histtype="step", lw=1.4,
                       density=True, label=run.spec.label)
    ax[0].set_xlabel("plant tick − tick of the device reading it used (1 tick = 1 ms)")
    ax[0].legend(fontsize=7)
    _finish(ax[0], "fraction of plant ticks", "age of the θ5 reading the plant holds (ticks)")
    ax[1].set_xlabel("ms")
    ax[1].legend(fontsize=7)
    _finish(ax[1], "density", "age of the device's newest sample at the coupling's read")
    names = list(breakdown)
    y = np.arange(len(names))
    bars = (("theta5_lag_ms", "measured θ5 lag"),
            ("predicted_read_lag_ms", "predicted: mean read lag × 1 ms"),
            ("predicted_read_lag_plus_age_ms", "predicted: + sample age at the read"),
            ("device_motion_lag_ms", "device's own motion lag"))
    h = 0.8 / len(bars)
    for i, (key, label) in enumerate(bars):
        vals = [breakdown[n][key] if breakdown[n][key] is not None else np.nan for n in names]
        ax[2].barh(y + (i - (len(bars) - 1) / 2) * h, vals, h, label=label)
    ax[2].set_yticks(y, [textwrap.fill(n, 24) for n in names], fontsize=8)
    ax[2].invert_yaxis()
    ax[2].axvline(0, color="k", lw=0.8)
    ax[2].legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=2)
    _finish(ax[2], "", "behind the classical HIL (ms)")
    ax[2].set_xlabel("ms")
    return fig


def rig_figure(t: np.ndarray, base: np.ndarray, traces: Mapping[str, np.ndarray],
               ref: np.ndarray):
    """theta4 and theta5 of each rig run against the in-process baseline, with a zoom on
    theta5's first rise."""
    plt = _plt()
    fig, ax = plt.subplots(2, 2, figsize=(13, 6), layout="constrained",
                           gridspec_kw={"width_ratios": [2.2, 1]})
    rise = t[np.argmax(ref[:, 2] > 0.5 * ref[:, 2].max())]
    styles = ("--", "-.", ":")
    for row, j in enumerate((1, 2)):
        for col in (0, 1):
            a = ax[row, col]
            a.plot(t, ref[:, j], color="tab:blue", lw=0.9, ls=":", label="reference")
            a.plot(t, base[:, j], color="k", lw=1.4, label="in process, synchronous")
            for (label, q), st in zip(traces.items(), styles, strict=False):
                a.plot(t, q[:, j], ls=st, lw=1.3, label=label)
            _finish(a, f"{JOINT_LABELS[j]} (rad)")
        ax[row, 1].set_xlim(rise - 0.01, rise + 0.01)
        sel = (t >= rise - 0.01) & (t <= rise + 0.01)
        lo, hi = np.nanmin(base[sel, j]), np.nanmax(base[sel, j])
        pad = 0.2 * max(hi - lo, 1e-4)
        ax[row, 1].set_ylim(lo - pad, hi + pad)
    ax[0, 0].legend(fontsize=7, loc="upper right")
    ax[0, 0].set_title("the rig's processes (brahma run) vs the in-process classical run",
                       fontsize=10)
    ax[0, 1].set_title("zoom: ±10 ms around θ5's half rise", fontsize=10)
    ax[1, 0].set_xlabel("time (s)")
    ax[1, 1].set_xlabel("time (s)")
    return fig

