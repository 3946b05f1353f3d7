"""LQR on the augmented system, and the response metrics of the comparison table."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm, solve_continuous_are

from brahma.control.augmented import augment, closed_loop
from brahma.control.lqr import design_lqr, weight_matrix
from brahma.control.response import control_energy, linear_response, settling_time
from brahma.errors import ConfigError


def test_lqr_sign_convention_and_riccati(make_random_plant):
    aug = augment(*make_random_plant(3, 4, 2))
    Q = np.diag(np.arange(1.0, 7.0))
    R = np.diag([0.5, 2.0])
    d = design_lqr(aug.A, aug.B, Q, R)
    S = solve_continuous_are(aug.A, aug.B, Q, R)
    assert np.allclose(d.S, S, rtol=1e-8, atol=1e-10)
    assert np.allclose(d.K, -np.linalg.solve(R, aug.B.T @ S), rtol=1e-8, atol=1e-10)  # u = +Kx
    eig = np.linalg.eigvals(closed_loop(aug, d.K))
    assert np.all(eig.real < 0)
    assert np.allclose(np.sort_complex(eig), np.sort_complex(d.eigenvalues), atol=1e-8)


def test_lqr_on_hand_tracks_a_step(make_thesis_plant):
    A, B, E = make_thesis_plant(coupled=True)
    aug = augment(A, B, E)
    q = np.concatenate([np.full(12, 1e2), np.full(12, 1e-2), np.full(12, 1e5)])
    d = design_lqr(aug.A, aug.B, q, 1.0)
    t = np.arange(0.0, 2.0, 0.001)
    r = np.linspace(0.1, 1.0, 12)
    xa, u = linear_response(aug, d.K, t, r)
    assert np.allclose(E @ xa[-1, :24], r, rtol=1e-3)
    assert np.allclose(u, xa @ d.K.T)


@pytest.mark.parametrize(("Q", "R", "message"), [
    (np.ones(3), 1.0, "diagonal weights"),
    (-1.0, 1.0, "semidefinite"),
    (1.0, 0.0, "positive definite"),
    (np.eye(3), 1.0, "expected a scalar"),
    (1.0, np.nan, "finite"),
])
def test_lqr_bad_weights(Q, R, message):
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    with pytest.raises(ConfigError, match=message):
        design_lqr(A, B, Q, R)


def test_lqr_undetectable_integrators_fail_clearly():
    aug = augment(np.array([[0.0, 1.0], [0.0, -1.0]]), np.array([[0.0], [1.0]]),
                  np.array([[1.0, 0.0]]))
    with pytest.raises(ConfigError, match="LQR design failed"):
        design_lqr(aug.A, aug.B, np.diag([1.0, 1.0, 0.0]), 1.0)


def test_weight_matrix_forms():
    assert np.array_equal(weight_matrix(2.0, 3, "Q"), 2 * np.eye(3))
    assert np.array_equal(weight_matrix([1, 2], 2, "Q"), np.diag([1.0, 2.0]))
    with pytest.raises(ConfigError, match="symmetric"):
        weight_matrix([[1, 1], [0, 1]], 2, "Q")


def test_linear_response_is_exact_for_a_scalar_loop():
    """x' = −x + u, z' = r − x, u = 2z: the samples equal expm of the closed loop."""
    aug = augment(np.array([[-1.0]]), np.array([[1.0]]), np.array([[1.0]]))
    t = np.linspace(0.0, 1.0, 11)
    xa, u = linear_response(aug, np.array([[0.0, 2.0]]), t, [0.5])
    Acl = np.array([[-1.0, 2.0], [-1.0, 0.0]])
    blk = np.zeros((3, 3))
    blk[:2, :2], blk[1, 2] = Acl, 1.0
    for k, tk in enumerate(t):
        assert np.allclose(xa[k], (expm(blk * tk) @ [0.0, 0.0, 0.5])[:2], atol=1e-13)
    assert np.allclose(u[:, 0], 2 * xa[:, 1])
    with pytest.raises(ValueError, match="uniform"):
        linear_response(aug, np.array([[0.0, 2.0]]), np.array([0.0, 0.1, 0.3]), [0.5])


def test_control_energy():
    t = np.linspace(0.0, 2 * np.pi, 20001)
    assert control_energy(t, np.sin(t)) == pytest.approx(np.pi, rel=1e-8)
    u2 = np.column_stack([np.sin(t), np.full_like(t, 2.0)])
    assert control_energy(t, u2) == pytest.approx(np.pi + 4 * 2 * np.pi, rel=1e-8)


def test_settling_time_first_order():
    tau = 0.05
    t = np.arange(0.0, 1.0, 1e-5)
    y = 1 - np.exp(-t / tau)
    ts = settling_time(t, y, band=0.02, final=1.0)
    assert ts[0] == pytest.approx(tau * np.log(50), abs=2e-5)
    # a step applied at 0.5 s, measured from there, per channel
    y2 = np.where(t < 0.5, 0.0, 1 - np.exp(-(t - 0.5) / tau))
    both = settling_time(t, np.column_stack([y2, 2 * y2]), t_start=0.5, final=[1.0, 2.0])
    assert both == pytest.approx([tau * np.log(50)] * 2, abs=2e-5)
    # still outside the band at the end: inf
    assert settling_time(t, t, final=2.0)[0] == np.inf
