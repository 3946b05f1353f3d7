"""Scenario runs: a system driven by an input signal, integrated either by a fixed-step
integrator (the real-time way) or offline by BDF (the reference), on one time grid."""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

from brahma.errors import BrahmaError, ConfigError
from brahma.sim.integrators import FixedStep
from brahma.sim.signals import TIME_TOL

# Offline reference tolerances: relative 1e-8 and absolute 1e-10 (rad, rad/s, A) make the BDF
# error orders of magnitude below the fixed-step errors studied (checked against tighter runs
# in the integrator study).
BDF_RTOL = 1e-8
BDF_ATOL = 1e-10


@dataclass(frozen=True)
class Trajectory:
    t: np.ndarray  # (N,)
    x: np.ndarray  # (N, n)
    u: np.ndarray  # (N, m): the input applied from t[k] on
    stats: dict[str, Any]


def _grid(t_final: float, h: float) -> np.ndarray:
    n = round(t_final / h)
    if n < 1 or abs(n * h - t_final) > 1e-9 * max(1.0, t_final):
        raise ConfigError(f"scenario: t_final={t_final} is not a whole number of steps h={h}")
    return np.arange(n + 1) * h


def run_fixed_step(integrator: FixedStep, x0: np.ndarray, signal: Callable[[float], np.ndarray],
                   t_final: float, stop_if_diverged: bool = True) -> Trajectory:
    """Step from x0 for t_final seconds; the input is sampled at each step and held (ZOH).
    With `stop_if_diverged`, a non-finite state ends the run (the rest of x is NaN)."""
    t = _grid(t_final, integrator.h)
    x = np.array(x0, dtype=float)
    X = np.full((len(t), len(x)), np.nan)
    U = np.zeros((len(t), integrator.system.n_inputs))
    X[0] = x
    for k in range(len(t) - 1):
        U[k] = signal(t[k])
        with np.errstate(all="ignore"):
            integrator.step(t[k], x, U[k])
        if stop_if_diverged and not np.all(np.isfinite(x)):
            break
        X[k + 1] = x
    U[-1] = signal(t[-1])
    return Trajectory(t=t, x=X, u=U, stats={"method": integrator.name, "h": integrator.h})


def _piece_input(signal: Callable[[float], np.ndarray], a: float, b: float,
                 hold: bool) -> Callable[[float], np.ndarray]:
    """The input on the piece [a, b] of `run_bdf`: signal(a) held, or signal(t) inside it."""
    if hold:
        u = np.array(signal(a), dtype=float)
        return lambda _t: u
    lo, hi = a + TIME_TOL, b - TIME_TOL
    return lambda t: signal(min(max(t, lo), hi))


def run_bdf(system: Any, x0: np.ndarray, signal: Callable[[float], np.ndarray], t_final: float,
            t_eval: np.ndarray, rtol: float = BDF_RTOL, atol: float = BDF_ATOL,
            method: str = "BDF", analytic_jacobian: bool = True,
            hold: bool = True) -> Trajectory:
    """Offline reference: scipy's stiff `solve_ivp` (BDF, variable order 1-5 and step), restarted
    at each breakpoint of the signal (`signal.breakpoints(t_final)`, if it has them).

    hold True: a piecewise-constant signal, read once at the start of each piece and held on it.
    hold False: the signal varies between its breakpoints (e.g. a reference into a closed
    loop): it is read at every solver time, clamped strictly inside the current piece, so that
    a step at a breakpoint belongs to the piece it starts."""
    t_eval = np.asarray(t_eval, dtype=float)
    bps = getattr(signal, "breakpoints", None)
    cuts = [0.0, *(bps(t_final) if bps else []), t_final]
    x = np.array(x0, dtype=float)
    X = np.zeros((len(t_eval), len(x)))
    U = np.array([signal(t) for t in t_eval])
    stats = {"nfev": 0, "njev": 0, "nlu": 0, "method": method, "rtol": rtol, "atol": atol}
    for a, b in itertools.pairwise(cuts):
        u_of = _piece_input(signal, a, b, hold)
        mask = (t_eval >= a) & ((t_eval < b) if b < t_final else (t_eval <= b))
        t_seg = np.union1d(t_eval[mask], [b])  # always ends at b, to restart from there
        jac = ((lambda t, y, u_of=u_of: system.jacobians(t, y, u_of(t))[0])
               if analytic_jacobian else None)
        sol = solve_ivp(lambda t, y, u_of=u_of: system.derivatives(t, y, u_of(t)), (a, b), x,
                        method=method, t_eval=t_seg, rtol=rtol, atol=atol, jac=jac)
        if not sol.success:
            raise BrahmaError(f"{method} failed on [{a}, {b}]: {sol.message}")
        X[mask] = sol.y.T[np.searchsorted(t_seg, t_eval[mask])]
        x = sol.y[:, -1]
        for key in ("nfev", "njev", "nlu"):
            stats[key] += int(getattr(sol, key))
    return Trajectory(t=t_eval, x=X, u=U, stats=stats)
