"""Metrics of the Chapter 4 runs and the settling-time analysis of §4.7.

Definitions (also written into metrics.json):
- settling: 2 % settling time (`brahma.control.response.settling_time`) from the reference
  edge, band 2 % of the step, target the reference itself; the scenario's value is the worst
  joint (and, for the pulse, the worst edge).
- overshoot: largest excursion beyond the target, as a fraction of the step, worst joint.
- peak torque: max |drive torque η ε τm| (N·mm), worst joint (see `control.sim`).
- saturation fraction: the fraction of samples in which at least one commanded |u_i| > 10 V
  (the unsaturated command K1 x + K2 z; with the limit on, the time spent clipped).
- sine lag: the shift τ that minimizes the RMS of y(t) − θ_ref(t − τ) over the run (best-shift
  lag; searched on a 0.1 ms grid, refined by a parabola), worst joint; and the peak lag, the
  time of the output's first maximum minus the reference's.
"""

from __future__ import annotations

from math import factorial

import numpy as np
from scipy.optimize import brentq

from brahma.control.response import settling_time
from brahma.experiments.control.setup import NMM, U_MAX, Reference, Scenario
from brahma.experiments.control.sim import ClosedLoopRun

DEFINITIONS = {
    "settling_s": "2 % settling time after the reference edge, worst joint (pulse: worst edge)",
    "overshoot": "max excursion beyond the target / step size, worst joint",
    "peak_torque_Nmm": "max |drive torque| = |eta*eps*tau_m| at the joint, worst joint",
    "peak_link_torque_Nmm": "max |drive torque - eta^2 eps (Dm qdd + Bm qd)|, worst joint",
    "peak_rate_rad_s": "max |joint rate|, worst joint",
    "peak_voltage_V": "max |u| (commanded armature voltage), worst joint",
    "saturation_fraction": "fraction of samples with at least one commanded |u_i| > 10 V",
    "lag_best_shift_s": "tau minimizing RMS(y(t) - ref(t - tau)), worst joint",
    "lag_peak_s": "time of the first output maximum minus that of the reference, worst joint",
}


def window_settling(run: ClosedLoopRun, window, band: float = 0.02) -> np.ndarray:
    """Per-joint settling time in one window (t_start, t_end, initial, final)."""
    t0, t1, initial, final = window
    k = (run.t >= t0 - 1e-12) & (run.t < t1 - 1e-12)
    moved = np.abs(final - initial) > 0
    ts = settling_time(run.t[k], run.q[k][:, moved], band=band, final=final[moved],
                       initial=initial[moved])
    out = np.zeros(final.size)
    out[moved] = ts
    return out


def overshoot(run: ClosedLoopRun, window) -> np.ndarray:
    """Per-joint overshoot (fraction of the step) in one window."""
    t0, t1, initial, final = window
    k = (run.t >= t0 - 1e-12) & (run.t < t1 - 1e-12)
    d = final - initial
    moved = np.abs(d) > 0
    beyond = (run.q[k][:, moved] - final[moved]) * np.sign(d[moved])
    out = np.zeros(final.size)
    out[moved] = np.maximum(beyond.max(axis=0), 0.0) / np.abs(d[moved])
    return out


def best_shift_lag(t: np.ndarray, y: np.ndarray, reference: Reference,
                   max_lag: float = 0.3, resolution: float = 1e-4) -> np.ndarray:
    """Per-joint τ minimizing RMS(y(t) − θ_ref(t − τ)) (module docstring)."""
    shifts = np.arange(0.0, max_lag + resolution / 2, resolution)
    cost = np.array([np.mean((y - reference(t - s)) ** 2, axis=0) for s in shifts])
    lags = np.empty(y.shape[1])
    for j in range(y.shape[1]):
        i = int(np.argmin(cost[:, j]))
        lags[j] = shifts[i]
        if 0 < i < shifts.size - 1:
            c0, c1, c2 = cost[i - 1: i + 2, j]
            curv = c0 - 2 * c1 + c2
            if curv > 0:
                lags[j] += 0.5 * resolution * (c0 - c2) / curv
    return lags


def peak_lag(run: ClosedLoopRun, t_end: float) -> np.ndarray:
    """Per-joint time of the output's maximum minus the reference's, over t < t_end."""
    k = run.t < t_end
    return run.t[k][np.argmax(run.q[k], axis=0)] - run.t[k][np.argmax(run.ref[k], axis=0)]


def scenario_metrics(run: ClosedLoopRun, scenario: Scenario) -> dict:
    """The metrics of one run (module docstring); per-joint lists under "per_joint"."""
    u = np.abs(run.u)
    per: dict = {"peak_torque_Nmm": np.abs(run.tau_drive).max(axis=0) * NMM,
           "peak_link_torque_Nmm": np.abs(run.tau_link).max(axis=0) * NMM,
           "peak_rate_rad_s": np.abs(run.v).max(axis=0),
           "peak_voltage_V": u.max(axis=0)}
    m: dict = {}
    windows = scenario.settling_windows()
    if windows:
        ts = np.max([window_settling(run, w) for w in windows], axis=0)
        ov = np.max([overshoot(run, w) for w in windows], axis=0)
        per["settling_s"], per["overshoot"] = ts, ov
        if scenario.kind == "pulse":
            m["settling_by_edge_s"] = [float(window_settling(run, w).max()) for w in windows]
    if scenario.kind == "sine":
        per["lag_best_shift_s"] = best_shift_lag(run.t, run.q, scenario.reference())
        per["lag_peak_s"] = peak_lag(run, scenario.t0 + np.pi / 5.0)
    for key, values in per.items():
        m[key] = float(np.max(values))
        if key.startswith("peak_") or key in ("settling_s",):
            m[f"{key}_joint"] = int(np.argmax(values))
    m["saturation_fraction"] = float(np.mean(np.any(np.abs(run.command) > U_MAX, axis=1)))
    m["per_joint"] = {k: np.asarray(v).tolist() for k, v in per.items()}
    m["stats"] = run.stats
    return m


def agreement(a: ClosedLoopRun, b: ClosedLoopRun) -> dict:
    """Largest differences between two runs on the same grid."""
    return {"max_angle_diff_rad": float(np.abs(a.q - b.q).max()),
            "max_voltage_diff_V": float(np.abs(a.u - b.u).max())}


# --- settling time of a chain of first-order lags: the §4.7 heuristic and the 10-20 % gap ---

def lag_chain_step(poles, t) -> np.ndarray:
    """Unit step response of Π (−λi)/(s − λi) (unit DC gain; real poles < 0, repeats allowed)
    by partial fractions with the t^k e^{λt} terms of repeated poles (exact)."""
    poles = np.asarray(poles, dtype=float)
    t = np.asarray(t, dtype=float)
    if np.any(poles >= 0):
        raise ValueError("poles must be negative reals")
    values, counts = np.unique(np.round(poles, 12), return_counts=True)
    if values.size == 1:  # k-fold pole: 1 − e^{λt} Σ_{j<k} (−λt)^j / j!
        lam, k = values[0], counts[0]
        x = -lam * t
        return 1.0 - np.exp(-x) * sum(x**j / factorial(j) for j in range(k))
    if np.any(counts > 1):
        raise ValueError("mixed repeated and distinct poles are not needed here")
    y = np.ones_like(t)
    for i, lam in enumerate(values):  # residue of Π(−λ)/(s Π(s − λ)) at λi
        others = np.delete(values, i)
        r = np.prod(-values) / (lam * np.prod(lam - others))
        y += r * np.exp(lam * t)
    return y


def lag_chain_settling(poles, band: float = 0.02) -> float:
    """Exact band settling time of `lag_chain_step` (the response is monotone: a chain of
    first-order lags has a positive impulse response, so the band is crossed once)."""
    slow = float(np.min(np.abs(poles)))
    return float(brentq(lambda s: 1.0 - lag_chain_step(poles, np.array([s]))[0] - band,
                        1e-9 / slow, 200.0 / slow, xtol=1e-12))


def band_for_settling(poles, target: float) -> float:
    """The band at which `lag_chain_settling(poles, band)` equals `target` seconds."""
    return float(1.0 - lag_chain_step(poles, np.array([target]))[0])


def eigenvalue_groups(eig_set_text: str) -> list[float]:
    """The distinct values of a thesis set: "-40x12,-50x12,-60x12" -> [-40, -50, -60]."""
    return [float(part.split("x")[0]) for part in eig_set_text.split(",")]
