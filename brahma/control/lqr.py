"""LQR design on the augmented servo system (Eq. 4.5), with python-control `lqr` (slycot).

python-control returns K_lqr for u = −K_lqr x; this module returns K = −K_lqr, the thesis's
convention u = +K [x; z] (Eq. 4.6), so an LQR gain and an eigenstructure gain are
interchangeable everywhere (servo controller, `brahma design` output).
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from brahma.errors import ConfigError


@dataclass(frozen=True)
class LqrDesign:
    """K (m x N, u = +K x), the Riccati solution S, the closed-loop eigenvalues, the weights."""

    K: np.ndarray
    S: np.ndarray
    eigenvalues: np.ndarray
    Q: np.ndarray
    R: np.ndarray


def weight_matrix(weight, size: int, name: str) -> np.ndarray:
    """A weight as a matrix: a scalar w means w·I, a vector its diagonal, a matrix itself."""
    w = np.asarray(weight, dtype=float)
    if w.ndim == 0:
        W = float(w) * np.eye(size)
    elif w.ndim == 1:
        if w.size != size:
            raise ConfigError(f"{name}: {w.size} diagonal weights given, expected {size}")
        W = np.diag(w)
    elif w.shape == (size, size):
        W = w.copy()
    else:
        raise ConfigError(f"{name}: expected a scalar, {size} diagonal weights or a "
                          f"{size} x {size} matrix, got shape {w.shape}")
    if not np.all(np.isfinite(W)):
        raise ConfigError(f"{name}: weights must be finite")
    if not np.allclose(W, W.T):
        raise ConfigError(f"{name}: weight matrix must be symmetric")
    return W


def design_lqr(A: np.ndarray, B: np.ndarray, Q=1.0, R=1.0) -> LqrDesign:
    """Minimize ∫ (xᵀQx + uᵀRu) dt for x' = A x + B u; K = −K_lqr (u = +K x).

    A, B: for the servo, the augmented A', B'. Q (N x N) must be positive semidefinite with the
    integrator states weighted (else the augmented system is not detectable), R (m x m)
    positive definite; scalars and vectors expand as in `weight_matrix`.
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    N, m = B.shape
    Qm, Rm = weight_matrix(Q, N, "Q"), weight_matrix(R, m, "R")
    if np.min(np.linalg.eigvalsh(Qm)) < -1e-12 * max(1.0, np.abs(Qm).max()):
        raise ConfigError("Q must be positive semidefinite")
    if np.min(np.linalg.eigvalsh(Rm)) <= 0.0:
        raise ConfigError("R must be positive definite")
    try:
        K_lqr, S, eigs = control.lqr(A, B, Qm, Rm)
    except Exception as exc:  # python-control/slycot raise several types; name the cause
        raise ConfigError(f"LQR design failed (is (A, B) stabilizable and (A, Q) "
                          f"detectable?): {exc}") from None
    K = -np.asarray(K_lqr, dtype=float)
    return LqrDesign(K, np.asarray(S, dtype=float), np.asarray(eigs, dtype=complex), Qm, Rm)
