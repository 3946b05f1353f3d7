"""Closed-loop linear response and the metrics of a comparison table (energy, settling time).

`linear_response` is exact for the linear closed loop (Eq. 4.8) under a reference held constant
between samples: each step uses the matrix exponential of [[A'cl, Br], [0, 0]]·dt.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

from brahma.control.augmented import AugmentedSystem, closed_loop


def linear_response(aug: AugmentedSystem, K: np.ndarray, t: np.ndarray, theta_ref,
                    xa0: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """States [x; z] (len(t) x N) and u = K [x; z] (len(t) x m) of the unsaturated closed loop.

    t: uniform time grid. theta_ref: (m,) held for all t, or (len(t), m) held over each interval.
    """
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise ValueError("linear_response: t must be a 1-D grid of at least 2 times")
    dt = np.diff(t)
    if np.any(dt <= 0) or not np.allclose(dt, dt[0], rtol=1e-9, atol=0.0):
        raise ValueError("linear_response: t must be uniform and increasing")
    N, m = aug.N, aug.m
    r = np.broadcast_to(np.asarray(theta_ref, dtype=float), (t.size, m))
    Acl = closed_loop(aug, K)
    block = np.zeros((N + m, N + m))
    block[:N, :N] = Acl
    block[:N, N:] = aug.Br
    Phi = expm(block * dt[0])
    Ad, Bd = Phi[:N, :N], Phi[:N, N:]
    xa = np.empty((t.size, N))
    xa[0] = 0.0 if xa0 is None else xa0
    for k in range(t.size - 1):
        xa[k + 1] = Ad @ xa[k] + Bd @ r[k]
    return xa, xa @ np.asarray(K, dtype=float).T


def control_energy(t: np.ndarray, u: np.ndarray) -> float:
    """∫ Σ_i u_i(t)² dt by the trapezoid rule; u is (len(t),) or (len(t), m)."""
    u = np.asarray(u, dtype=float)
    sq = u**2 if u.ndim == 1 else np.sum(u**2, axis=1)
    return float(np.trapezoid(sq, np.asarray(t, dtype=float)))


def settling_time(t: np.ndarray, y: np.ndarray, *, band: float = 0.02, t_start: float | None = None,
                  final=None, initial=None) -> np.ndarray:
    """Time from `t_start` until y stays within ±band·|final − initial| of `final`, per channel.

    y: (len(t),) or (len(t), m). Defaults: final = y[-1], initial = y at t_start, t_start = t[0].
    A channel that is outside the band at the last sample gives inf.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    y2 = y[:, None] if y.ndim == 1 else y
    t0 = t[0] if t_start is None else float(t_start)
    k0 = int(np.searchsorted(t, t0))
    yf = y2[-1] if final is None else np.broadcast_to(np.asarray(final, float), y2.shape[1:])
    yi = y2[k0] if initial is None else np.broadcast_to(np.asarray(initial, float), y2.shape[1:])
    tol = band * np.abs(yf - yi)
    outside = np.abs(y2[k0:] - yf) > tol
    result = np.empty(y2.shape[1])
    for i in range(y2.shape[1]):
        idx = np.flatnonzero(outside[:, i])
        if idx.size == 0:
            result[i] = 0.0
        elif idx[-1] == outside.shape[0] - 1:
            result[i] = np.inf
        else:
            result[i] = t[k0 + idx[-1] + 1] - t0
    return result if y.ndim > 1 else result[:1]
