"""The Appendix C servo "controle_moderno": hand-worked steps, clamp, safety reset, poles."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

from brahma.control.appendix_c import (
    AppendixCServo,
    closed_loop_poles,
    discrete_closed_loop_matrix,
    discrete_closed_loop_poles,
    reduced_motor,
)

TS = 0.004


def test_first_five_steps_by_hand():
    """Raw encoder readings θ_raw and references r; the servo zeroes the encoder on the first
    call, so θ = θ_raw − 0.5. After the reset θ_prev = e_prev = ∫e = 0; the first θ is the
    freshly zeroed count (0), so the first ω = (0 − 0)/Ts = 0, as resetEncoder() followed by
    readEncoder() in the same call gave on the board."""
    servo = AppendixCServo()
    state = servo.create_state()
    theta_raw = [0.5, 0.51, 0.53, 0.56, 0.60]
    r = [1.0, 1.0, 1.0, 2.0, 2.0]
    out = [servo.step(state, th, rk) for th, rk in zip(theta_raw, r, strict=True)]

    # k = 0: θ = 0, e = 1, ω = 0, ∫e = Ts(1 + 0)/2 = 0.002, x = [0, 0]
    u0 = 9.9 * 0.002
    # k = 1: θ = 0.01, e = 0.99, ω = 0.01/0.004 = 2.5, ∫e = 0.002 + 0.004(0.99 + 1)/2 = 0.00598
    #        x1 = 3e-4·2.5 = 7.5e-4, x2 = 3e-4·0.01 = 3e-6
    u1 = 9.9 * 0.00598 + 1.34 * 7.5e-4 - 2834 * 3e-6
    # k = 2: θ = 0.03, e = 0.97, ω = 0.02/0.004 = 5, ∫e = 0.00598 + 0.004(0.97 + 0.99)/2 = 0.0099
    u2 = 9.9 * 0.0099 + 1.34 * (3e-4 * 5) - 2834 * (3e-4 * 0.03)
    # k = 3: θ = 0.06, r = 2, e = 1.94, ω = 7.5, ∫e = 0.0099 + 0.004(1.94 + 0.97)/2 = 0.01572
    u3 = 9.9 * 0.01572 + 1.34 * (3e-4 * 7.5) - 2834 * (3e-4 * 0.06)
    # k = 4: θ = 0.10, e = 1.9, ω = 10, ∫e = 0.01572 + 0.004(1.9 + 1.94)/2 = 0.0234
    u4 = 9.9 * 0.0234 + 1.34 * (3e-4 * 10) - 2834 * (3e-4 * 0.10)

    assert [o.theta for o in out] == pytest.approx([0.0, 0.01, 0.03, 0.06, 0.10], abs=1e-15)
    assert [o.u for o in out] == pytest.approx([u0, u1, u2, u3, u4], rel=1e-12)
    assert [o.u for o in out] == pytest.approx([0.0198, 0.051705, 0.074514, 0.107631, 0.15066],
                                               rel=1e-12)
    assert [o.reset for o in out] == [True, False, False, False, False]
    assert out[4].dac_counts == pytest.approx(0.15066 * 3276.7, rel=1e-12)
    assert out[4].dac_counts_int == 493  # 493.67... truncated toward zero, as C's float -> short
    assert state.int_e == pytest.approx(0.0234, rel=1e-12)


def test_without_encoder_zeroing_the_first_rate_is_a_jump():
    servo = AppendixCServo(zero_encoder_on_reset=False)
    state = servo.create_state()
    o = servo.step(state, 0.2, 0.0)
    # e = −0.2, ω = (0.2 − 0)/Ts = 50, ∫e = Ts(−0.2 + 0)/2 = −4e-4
    assert o.theta == 0.2
    assert o.u == pytest.approx(9.9 * -4e-4 + 1.34 * 3e-4 * 50 - 2834 * 3e-4 * 0.2, rel=1e-12)


def test_clamp_and_dac_counts():
    servo = AppendixCServo()
    state = servo.create_state()
    servo.step(state, 0.0, 0.0)
    mid = servo.step(state, -1.0, 0.0)
    # e = 1, ω = −1/Ts = −250, ∫e = 0.004(1 + 0)/2 = 0.002: u = 0.0198 − 0.1005 + 0.8502 = 0.7695
    assert mid.u == pytest.approx(9.9 * 0.002 + 1.34 * 3e-4 * -250 + 2834 * 3e-4, rel=1e-12)
    hi = servo.step(state, -100.0, 0.0)  # −2834·3e-4·(−100) = +85 V before the clamp
    assert hi.u == 10.0 and hi.dac_counts == pytest.approx(32767.0)
    assert hi.dac_counts_int == 32767
    lo = servo.step(state, 100.0, 0.0)
    assert lo.u == -10.0 and lo.dac_counts_int == -32767


def test_dac_integer_truncates_toward_zero():
    servo = AppendixCServo()
    state = servo.create_state()
    servo.step(state, 0.0, 0.0)
    # e = −0.003, ω = 0.75, ∫e = −6e-6: u = −5.94e-5 + 3.015e-4 − 2.5506e-3 = −2.3085e-3
    o = servo.step(state, 0.003, 0.0)
    assert o.u == pytest.approx(-2.3085e-3, rel=1e-12)
    assert o.dac_counts_int == -7  # −7.564 toward zero
    assert o.dac_counts_int == int(np.trunc(o.dac_counts))
    assert o.dac_counts_int > o.dac_counts  # toward zero, not down


def test_on_off_zero_silences_the_dac_only():
    servo = AppendixCServo()
    s_on, s_off = servo.create_state(), servo.create_state()
    for th, rk in [(0.0, 1.0), (0.01, 1.0), (0.02, 1.0)]:
        on = servo.step(s_on, th, rk, on_off=1.0)
        off = servo.step(s_off, th, rk, on_off=0.0)
        assert off.u == on.u and off.theta == on.theta
        assert off.dac_counts == 0.0 and off.dac_counts_int == 0
        assert on.dac_counts != 0.0


def test_safety_reset_after_500_rad():
    servo = AppendixCServo()
    state = servo.create_state()
    servo.step(state, 0.0, 0.0)
    servo.step(state, 400.0, 0.0)
    trip = servo.step(state, 500.5, 0.0)
    # the tripping call still outputs its (clamped) voltage; the reset comes on the next call
    assert trip.theta == 500.5 and trip.u == -10.0 and not trip.reset
    assert state.needs_reset
    after = servo.step(state, 501.0, 3.0)
    assert after.reset and after.theta == 0.0  # encoder zeroed at 501 rad
    # all cleared: e = 3, ω = 0, ∫e = Ts·3/2
    assert after.u == pytest.approx(9.9 * 0.004 * 3.0 / 2.0, rel=1e-12)
    assert state.int_e == pytest.approx(0.006) and state.e_prev == 3.0
    below = servo.step(state, 501.0 - 499.0, 0.0)  # θ = −499: inside the limit
    assert not state.needs_reset and not below.reset
    servo.step(state, 501.0 - 500.01, 0.0)  # θ = −500.01 trips on the negative side too
    assert state.needs_reset


def test_continuous_poles_reproduce_the_spec():
    """Spec §6: with the RE 25 data the reduced motor closed with these gains has poles at
    about −12.8 ± 12.4j and −199 rad/s. These come out with the rotor inertia alone."""
    p = closed_loop_poles()
    real = p[np.abs(p.imag) < 1e-9].real
    pair = p[p.imag > 0]
    assert real.size == 1 and pair.size == 1
    assert round(float(real[0])) == -199
    assert round(pair[0].real, 1) == -12.8 and round(pair[0].imag, 1) == 12.4


def test_extra_inertia_moves_the_fast_pole():
    base = closed_loop_poles()
    more = closed_loop_poles(J_extra=0.5e-7)  # e.g. a gearhead's own inertia
    assert np.min(more.real) > np.min(base.real)  # the fast pole slows down


def test_discrete_matrix_is_the_servo_on_a_zoh_motor():
    """F from `discrete_closed_loop_matrix` reproduces the servo object driving an exact ZOH
    motor, so its eigenvalues are the sampled loop's poles."""
    A, B = reduced_motor()
    M = expm(np.block([[A, B], [np.zeros((1, 3))]]) * TS)
    Ad, Bd = M[:2, :2], M[:2, 2]
    servo = AppendixCServo()
    state = servo.create_state()
    x = np.array([0.0, 30.0])  # at the origin, spinning at 30 rad/s
    thetas = []
    for _ in range(60):
        out = servo.step(state, x[0], 0.0)
        assert abs(out.u) < 10.0  # stays linear
        thetas.append(out.theta)
        x = Ad @ x + Bd * out.u
    F = discrete_closed_loop_matrix()
    s = np.array([0.0, 30.0, 0.0, 0.0, 0.0])
    expected = []
    for _ in range(60):
        expected.append(s[0])
        s = F @ s
    assert np.allclose(thetas, expected, rtol=1e-9, atol=1e-12)
    z = discrete_closed_loop_poles()
    assert np.max(np.abs(z)) < 1.0  # stable at 4 ms
    s_poles = np.log(z[np.abs(z) > 0.3].astype(complex)) / TS
    slow = s_poles[np.argmax(s_poles.imag)]
    assert abs(slow - closed_loop_poles()[np.argmax(closed_loop_poles().imag)]) < 2.0
