"""The servo system with integral action (D'Azzo & Houpis), Eq. 4.4-4.8.

    z' = θ_ref − E x                                             (4.4)
    [x'; z'] = [[A, 0], [−E, 0]] [x; z] + [B; 0] u + [0; I] θ_ref  (4.5)
    u = K1 x + K2 z = K [x; z]          (sign convention u = +K x)  (4.6, 4.7)
    A'cl = [[A + B K1, B K2], [−E, 0]]                            (4.8)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from brahma.control.linear_model import LinearModel


@dataclass(frozen=True)
class AugmentedSystem:
    """A' (N x N), B' (N x m) and the reference input Br = [0; I] (N x m), N = n + m."""

    A: np.ndarray
    B: np.ndarray
    Br: np.ndarray
    E: np.ndarray

    @property
    def n(self) -> int:
        """Plant states."""
        return self.E.shape[1]

    @property
    def m(self) -> int:
        """Inputs = tracked outputs = integrator states."""
        return self.B.shape[1]

    @property
    def N(self) -> int:
        """Augmented states n + m."""
        return self.A.shape[0]


def augment(A: np.ndarray, B: np.ndarray, E: np.ndarray) -> AugmentedSystem:
    """Build the augmented servo system of Eq. 4.5 from the plant (A, B) and tracked outputs E."""
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    E = np.asarray(E, dtype=float)
    n, m = B.shape
    if A.shape != (n, n) or E.shape != (m, n):
        raise ValueError(f"augment: need A (n x n), B (n x m), E (m x n); got A {A.shape}, "
                         f"B {B.shape}, E {E.shape}")
    Aa = np.zeros((n + m, n + m))
    Aa[:n, :n] = A
    Aa[n:, :n] = -E
    Ba = np.zeros((n + m, m))
    Ba[:n] = B
    Br = np.zeros((n + m, m))
    Br[n:] = np.eye(m)
    for a in (Aa, Ba, Br, E):
        a.setflags(write=False)
    return AugmentedSystem(Aa, Ba, Br, E.copy())


def augment_model(model: LinearModel) -> AugmentedSystem:
    """Eq. 4.5 for a `LinearModel`, tracking w = model.E x."""
    return augment(model.A, model.B, model.E)


def split_gain(K: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """K = [K1, K2] (Eq. 4.7): K1 acts on the plant state, K2 on the integrators."""
    return K[:, :n], K[:, n:]


def closed_loop(aug: AugmentedSystem, K: np.ndarray) -> np.ndarray:
    """A'cl = A' + B' K (Eq. 4.8; u = +K [x; z])."""
    K = np.asarray(K, dtype=float)
    if K.shape != (aug.m, aug.N):
        raise ValueError(f"closed_loop: K must have shape {(aug.m, aug.N)}, got {K.shape}")
    return aug.A + aug.B @ K
