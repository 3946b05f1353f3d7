"""fastest_duration: the result respects the voltage limit on an independent re-simulation, a
faster move violates it, and the search is monotone in the move and the limit."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from brahma.control.augmented import augment_model, closed_loop
from brahma.control.eigenstructure import assign_eigenstructure
from brahma.control.eigsets import parse_eigenvalues
from brahma.control.linearize import linearize
from brahma.control.references import minimum_jerk, sigmoid
from brahma.control.trajectory_limits import (
    fastest_duration,
    move_reference,
    peak_voltage,
    simulate_move,
)
from brahma.model import plant as pl
from brahma.model.params import load_hand

MOVE = np.array([0.1, 0.2, 0.3, 0.4, 0.31, 0.5, 0.6, 0.7, 0.61, 0.8, 0.9, 1.0])  # Eq. 4.17
# The search evaluates |u| on a 0.5 ms grid with the reference held at interval midpoints; the
# continuous-time peak differs by O(dt^2) (3e-4 V measured on this model). Re-simulations are
# allowed this grid error, and no more.
GRID_ERROR_V = 1e-3


@pytest.fixture(scope="module")
def hand_loop():
    """The §4 model (fingers III-V, rigid, reduced armature, vertical) with set 3's gain,
    whose Eq. 4.17 step needs 13.3 V, and the holding voltage u0."""
    lin = linearize(pl.build_plant(load_hand(), "thesis", saturate=False))
    aug = augment_model(lin.model)
    K = assign_eigenstructure(aug.A, aug.B, parse_eigenvalues("set3")).K
    return aug, K, lin.u0


def continuous_peak(aug, K, u0, move, T, profile="minimum_jerk") -> float:
    """max |u0 + K [x; z]| of the linear closed loop driven by the continuous move
    (an explicit high-order solver, independent of the matrix-exponential grid)."""
    Acl = closed_loop(aug, K)
    shape = minimum_jerk if profile == "minimum_jerk" else sigmoid

    def rhs(t, x):
        return Acl @ x + aug.Br @ shape(t, np.zeros_like(move), move, T).position

    t_end = T + 0.25
    sol = solve_ivp(rhs, (0.0, t_end), np.zeros(aug.N), method="DOP853", rtol=1e-11,
                    atol=1e-13, dense_output=True, max_step=T / 50)
    X = sol.sol(np.linspace(0.0, t_end, 20001)).T
    return float(np.abs(X @ K.T + u0).max())


@pytest.mark.parametrize("profile", ["minimum_jerk", "sigmoid"])
def test_result_respects_the_limit_and_a_faster_move_does_not(hand_loop, profile):
    aug, K, u0 = hand_loop
    res = fastest_duration(MOVE, aug, K, u_max=10.0, u_offset=u0, profile=profile)
    assert res.step_peak_voltage > 10.0  # the step itself violates: a real search
    assert 0.0 < res.faster_duration < res.duration
    assert res.duration - res.faster_duration <= 1e-3 * res.duration
    assert res.peak_voltage <= 10.0 < res.faster_peak_voltage
    assert continuous_peak(aug, K, u0, MOVE, res.duration, profile) <= 10.0 + GRID_ERROR_V
    fine = peak_voltage(aug, K, MOVE, res.duration, profile=profile, dt=5e-4 / 8, u_offset=u0)
    assert fine <= 10.0 + GRID_ERROR_V
    assert continuous_peak(aug, K, u0, MOVE, 0.98 * res.duration, profile) > 10.0 + GRID_ERROR_V


def test_peak_voltage_decreases_with_the_duration(hand_loop):
    aug, K, u0 = hand_loop
    durations = np.linspace(0.02, 0.4, 20)
    peaks = [peak_voltage(aug, K, MOVE, T, u_offset=u0) for T in durations]
    assert np.all(np.diff(peaks) < 0)
    assert peak_voltage(aug, K, MOVE, 0.0, u_offset=u0) > peaks[0]  # the step is the worst


def test_search_is_monotone_in_the_move_and_the_limit(hand_loop):
    aug, K, u0 = hand_loop
    T = [fastest_duration(s * MOVE, aug, K, u_offset=u0).duration for s in (1.0, 1.3, 1.8)]
    assert T[0] < T[1] < T[2]
    Tl = [fastest_duration(MOVE, aug, K, u_max=v, u_offset=u0).duration for v in (12, 10, 8)]
    assert Tl[0] < Tl[1] < Tl[2]
    # the cubic sigmoid's rate peak is 1.5/1.875 of the minimum-jerk one: a different answer
    Ts = fastest_duration(MOVE, aug, K, u_offset=u0, profile="sigmoid").duration
    assert Ts != pytest.approx(T[0], rel=1e-2)


def test_a_step_within_the_limit_needs_no_smoothing(hand_loop):
    aug, K, u0 = hand_loop
    res = fastest_duration(0.5 * MOVE, aug, K, u_offset=u0)
    assert res.duration == 0.0 and res.faster_duration is None
    assert res.peak_voltage == res.step_peak_voltage <= 10.0


def test_simulate_move_tracks_the_move(hand_loop):
    aug, K, u0 = hand_loop
    t, ref, xa, u = simulate_move(aug, K, MOVE, 0.2, u_offset=u0, settle=1.0)
    np.testing.assert_allclose(ref[-1], MOVE)
    np.testing.assert_allclose(xa[-1, :12], MOVE, rtol=1e-9)  # integral action: no error
    # at rest at the new angles: B du = -A x holds the linearized gravity there
    A, B = aug.A[:24, :24], aug.B[:24]
    du = np.linalg.lstsq(B, -A[:, :12] @ MOVE, rcond=None)[0]
    np.testing.assert_allclose(u[-1], u0 + du, atol=1e-8)
    np.testing.assert_allclose(move_reference(t, MOVE, 0.0)[1], MOVE)  # step at t = 0


def test_bad_requests_are_named(hand_loop):
    aug, K, _ = hand_loop
    with pytest.raises(ValueError, match="one amplitude per tracked output"):
        fastest_duration(MOVE[:3], aug, K)
    with pytest.raises(ValueError, match="profile"):
        fastest_duration(MOVE, aug, K, profile="trapezoid")
    with pytest.raises(ValueError, match="no duration"):
        fastest_duration(MOVE, aug, K, u_offset=np.full(12, 11.0), t_limit=1.0)
    with pytest.raises(ValueError, match="duration must be"):
        peak_voltage(aug, K, MOVE, -1.0)
