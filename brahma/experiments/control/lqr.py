"""LQR against eigenstructure assignment on the §4 model: control energy vs settling time.

Every design is scored on the unsaturated linear closed loop (exact, `linear_response`) for the
Eq. 4.17 step: the worst joint's 2 % settling time, its overshoot, the peak |u| and the control
energy ∫ Σ u_i² dt (V²·s, u the deviation from the holding voltage).
LQR family: Q = diag(0 (angles), 0 (rates), q_z I (integrators)), R = I, q_z swept.
Eigenstructure family: {a, a + 10, a + 20} x 12 for a sweep of a (the thesis's sets are
a = 20, 40, 60).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from brahma.control.lqr import design_lqr
from brahma.control.response import control_energy, linear_response, settling_time
from brahma.experiments.control.setup import STEP_EQ_4_17, ControlSetup, design

HORIZON = 2.5  # s
DT = 5e-4  # s


def score(setup: ControlSetup, K: np.ndarray) -> dict:
    """Settling, overshoot, peak voltage and energy of gain K for the Eq. 4.17 step."""
    r = np.array(STEP_EQ_4_17)
    t = np.arange(round(HORIZON / DT) + 1) * DT
    xa, u = linear_response(setup.aug, K, t, r)
    q = xa[:, :r.size]
    ts = settling_time(t, q, final=r, initial=np.zeros_like(r))
    return {"settling_s": float(ts.max()),
            "overshoot": float(max(((q - r) / r).max(), 0.0)),
            "peak_voltage_V": float(np.abs(u).max()),
            "energy_V2s": control_energy(t, u)}


def lqr_family(setup: ControlSetup, q_z: Sequence[float]) -> list[dict]:
    n, m = setup.lin.model.n, setup.lin.model.m
    out = []
    for q in q_z:
        Q = np.concatenate([np.zeros(n), np.full(m, float(q))])
        d = design_lqr(setup.aug.A, setup.aug.B, Q, 1.0)
        slow = float(np.max(d.eigenvalues.real))
        out.append({"q_z": float(q), "slowest_eigenvalue": slow, **score(setup, d.K)})
    return out


def eig_family(setup: ControlSetup, starts: Sequence[float]) -> list[dict]:
    out = []
    for a in starts:
        text = f"-{a:g}x12,-{a + 10:g}x12,-{a + 20:g}x12"
        d = design(setup.hand, text)
        out.append({"eigenvalues": text, "a": float(a), **score(setup, d.K)})
    return out
