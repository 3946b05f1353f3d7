"""Energy conservation of the closed-form finger dynamics under a stiff (BDF) integrator.

No friction, no input torque, released from rest at a flexed posture: the finger swings as a
triple pendulum for 10 s. K + P must stay constant. Tolerances found by a sweep on this model
(relative drift): rtol/atol 1e-8/1e-10 -> 3e-6, 1e-9/1e-11 -> 4e-7, 1e-10/1e-12 -> 5e-8;
1e-12/1e-14 fails ("step size less than spacing"), as the accelerations are only accurate to
about cond(D) * eps.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.integrate import solve_ivp

from brahma.model import lagrange as lg
from brahma.model.params import load_hand

RTOL, ATOL = 1e-10, 1e-12


def test_energy_is_conserved_for_10_s():
    model = lg.finger_dynamics(load_hand(), "IV")
    model = dataclasses.replace(model, damping=np.zeros(3))
    tau = np.zeros(3)

    def rhs(_t: float, x: np.ndarray) -> np.ndarray:
        return np.concatenate([x[3:], lg.forward_dynamics(model, x[:3], x[3:], tau)])

    x0 = np.array([1.0, 0.8, 0.5, 0.0, 0.0, 0.0])
    sol = solve_ivp(rhs, (0.0, 10.0), x0, method="BDF", rtol=RTOL, atol=ATOL)
    assert sol.success, sol.message
    kinetic = np.array([lg.kinetic_energy(model, x[:3], x[3:]) for x in sol.y.T])
    potential = np.array([lg.potential_energy(model, x[:3]) for x in sol.y.T])
    energy = kinetic + potential
    e0 = energy[0]
    # normalize by the smaller of |E0| (P is zero at the MCP level) and the energy above rest
    scale = min(abs(e0), e0 - lg.potential_energy(model, np.zeros(3)))
    drift = np.abs(energy - e0).max() / scale
    assert drift < 1e-6, drift
    # the motion is not trivial: most of the energy is exchanged, the finger swings through rest
    assert kinetic.max() > 0.5 * scale
    assert sol.y[0].min() < 0.0 < sol.y[0].max()
