"""The thesis's single-motor servo, S-function "controle_moderno" (Appendix C, Ts = 4 ms).

Per call, as in the C source:
    on the first call, or the call after a safety trip: reset encoder and motor, clear ∫e,
        the previous position and the previous error (all 0), then go on with this call
    e  = r − θ                   (θ: encoder position at the motor shaft, rad)
    ω  = (θ − θ_prev)/Ts         (backward difference)
    ∫e += Ts·(e + e_prev)/2      (trapezoid)
    x  = C⁻¹ [θ; ω], C⁻¹ = [[0, 3e-4], [3e-4, 0]]  →  x1 = 3e-4·ω, x2 = 3e-4·θ
    u  = 9.9·∫e + 1.34·x1 − 2834·x2, clamped to ±10 V
    DAC = u · 3276.7 · on_off    (counts; 3276.7 = 32767/10)
    outputs [θ, u]; then, if |θ| > 500 rad, arm a reset for the next call (safety)

Encoder reset. The C code calls resetEncoder() and then readEncoder() in the same call, so the
first θ after a reset is the freshly zeroed count (≈ 0) and the first ω is (0 − 0)/Ts = 0.
Here θ is an input port; with `zero_encoder_on_reset=True` (default) the servo emulates the
counter reset by subtracting the raw reading taken at the reset from it and every later one,
which reproduces that behaviour exactly for an absolute position input. With False, the input
is used as is, and the first ω is θ_raw/Ts (θ_prev = 0 after the reset). `reset` in the output
tells the rig that the motor must be reset too (motorreset()).

DAC. `dac_counts` is the float value u·3276.7·on_off. The thesis's board received
`dac_counts_int`: the C code stored the product in a float (single precision) and passed it to
`motordrive(short int v)`, a conversion that truncates toward zero. The C code kept its state in
single precision too; this class computes in double precision (differences ~1e-7 relative).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from brahma.rates import CONTROLLER_PERIOD_S


@dataclass(frozen=True)
class AppendixCParameters:
    """The constants printed in the Appendix C source."""

    Ts: float = CONTROLLER_PERIOD_S  # s (the listing's 0.004)
    k_int: float = 9.9  # V/(rad·s), on ∫e
    k_x1: float = 1.34  # on x1 = c_inv·ω
    k_x2: float = -2834.0  # on x2 = c_inv·θ
    c_inv: float = 3e-4  # the nonzero entries of C⁻¹
    u_max: float = 10.0  # V
    dac_counts_per_volt: float = 3276.7
    safety_limit: float = 500.0  # rad


@dataclass
class AppendixCState:
    """The C code's globals (controleReset, posicaoAnterior, integralErro, erroAnterior)."""

    needs_reset: bool = True
    theta_prev: float = 0.0
    int_e: float = 0.0
    e_prev: float = 0.0
    encoder_offset: float = 0.0


@dataclass(frozen=True)
class AppendixCOutput:
    theta: float  # rad, the position the controller used (output 0)
    u: float  # V, clamped (output 1)
    dac_counts: float
    dac_counts_int: int
    reset: bool  # this call reset the encoder and the motor


class AppendixCServo:
    """Inputs θ (rad), r (rad), on_off; state `AppendixCState`; outputs `AppendixCOutput`."""

    def __init__(self, params: AppendixCParameters | None = None,
                 zero_encoder_on_reset: bool = True) -> None:
        self.params = params or AppendixCParameters()
        self.zero_encoder_on_reset = zero_encoder_on_reset

    def create_state(self) -> AppendixCState:
        return AppendixCState()

    def step(self, state: AppendixCState, theta_raw: float, r: float,
             on_off: float = 1.0) -> AppendixCOutput:
        p = self.params
        reset = state.needs_reset
        if reset:
            state.needs_reset = False
            state.int_e = state.theta_prev = state.e_prev = 0.0
            state.encoder_offset = float(theta_raw) if self.zero_encoder_on_reset else 0.0
        theta = float(theta_raw) - state.encoder_offset
        e = float(r) - theta
        omega = (theta - state.theta_prev) / p.Ts
        state.theta_prev = theta
        state.int_e += (e + state.e_prev) / 2.0 * p.Ts
        state.e_prev = e
        x1, x2 = p.c_inv * omega, p.c_inv * theta
        u = min(max(p.k_int * state.int_e + (p.k_x1 * x1 + p.k_x2 * x2), -p.u_max), p.u_max)
        dac = u * p.dac_counts_per_volt * on_off
        if abs(theta) > p.safety_limit:
            state.needs_reset = True
        return AppendixCOutput(theta, u, dac, int(np.trunc(np.float32(dac))), reset)


def _feedback_gains(p: AppendixCParameters) -> tuple[float, float, float]:
    """(k_i, k_ω, k_θ) with u = k_i ∫e + k_ω ω − k_θ θ."""
    return p.k_int, p.k_x1 * p.c_inv, -p.k_x2 * p.c_inv


def reduced_motor(Ra: float = 5.29, Km: float = 35.6e-3, Kb: float = 35.6e-3,
                  J_rotor: float = 10.6e-7, b_viscous: float = 7.7e-7,
                  J_extra: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of J θ̈ = (Km/Ra) V − (b + Km Kb/Ra) θ̇, state [θ, ω] (armature as a gain, §3.1.1).

    J = J_rotor + J_extra (e.g. gearhead inertia, or a joint load reflected through η²).
    Defaults: Maxon RE 25 118754 data of spec §3 (SI units).
    """
    J = J_rotor + J_extra
    A = np.array([[0.0, 1.0], [0.0, -(b_viscous + Km * Kb / Ra) / J]])
    B = np.array([[0.0], [Km / (Ra * J)]])
    return A, B


def closed_loop_poles(params: AppendixCParameters | None = None, **motor) -> np.ndarray:
    """Poles (rad/s) of the continuous approximation: exact ∫e and ω, on `reduced_motor(**motor)`.

    State [θ, ω, ∫e]: u = k_i ∫e + k_ω ω − k_θ θ, d∫e/dt = −θ (r = 0).
    """
    ki, kw, kt = _feedback_gains(params or AppendixCParameters())
    A, B = reduced_motor(**motor)
    Acl = np.zeros((3, 3))
    Acl[:2, :2] = A + B @ np.array([[-kt, kw]])
    Acl[:2, 2] = B[:, 0] * ki
    Acl[2, 0] = -1.0
    return np.sort_complex(np.linalg.eigvals(Acl))


def discrete_closed_loop_matrix(params: AppendixCParameters | None = None,
                                **motor) -> np.ndarray:
    """s_{k+1} = F s_k for the sampled loop: ZOH motor and the exact Appendix C law at Ts (r = 0).

    State s_k = [θ_k, ω_k, θ_{k−1}, ∫e_{k−1}, e_{k−1}]; u_k = k_i ∫e_k + k_ω (θ_k − θ_{k−1})/Ts
    − k_θ θ_k with ∫e_k = ∫e_{k−1} + Ts (e_k + e_{k−1})/2 and e_k = −θ_k. No clamp (linear).
    """
    p = params or AppendixCParameters()
    ki, kw, kt = _feedback_gains(p)
    Ts = p.Ts
    A, B = reduced_motor(**motor)
    M = expm(np.block([[A, B], [np.zeros((1, 3))]]) * Ts)
    Ad, Bd = M[:2, :2], M[:2, 2:]
    # ∫e_k and u_k as rows acting on s_k
    int_e = np.array([-Ts / 2, 0.0, 0.0, 1.0, Ts / 2])
    u = ki * int_e + np.array([kw / Ts - kt, 0.0, -kw / Ts, 0.0, 0.0])
    F = np.zeros((5, 5))
    F[:2, :2] = Ad
    F[:2] += Bd @ u[None, :]
    F[2, 0] = 1.0
    F[3] = int_e
    F[4, 0] = -1.0
    return F


def discrete_closed_loop_poles(params: AppendixCParameters | None = None,
                               **motor) -> np.ndarray:
    """z-plane poles of `discrete_closed_loop_matrix`; ln(z)/Ts compares with
    `closed_loop_poles`."""
    return np.linalg.eigvals(discrete_closed_loop_matrix(params, **motor))
