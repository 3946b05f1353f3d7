"""Test plants for the control layer: random controllable systems and a thesis-shaped hand."""

from __future__ import annotations

import numpy as np
import pytest


def random_plant(seed: int, n: int, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, E) of a random plant, E picking the first m states."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n))
    B = rng.normal(size=(n, m))
    E = np.eye(m, n)
    return A, B, E


def thesis_like_plant(coupled: bool, seed: int = 7) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """24 states, 12 inputs: 12 motor-driven joints, x = [θ (12); ω (12)], E = [I, 0].

    Each joint is θ'' = −k θ − d θ' + b u with a fast electrical-damping root near −90 rad/s
    and a slow gravity root (as Table 3.1). `coupled` adds a symmetric positive definite
    inertia coupling M (θ'' = M⁻¹(−K θ − D θ' + B u)), as between the joints of one finger.
    """
    rng = np.random.default_rng(seed)
    j = 12
    k = rng.uniform(0.5, 10.0, j)
    d = rng.uniform(80.0, 100.0, j)
    b = rng.uniform(300.0, 600.0, j)
    Mi = np.eye(j)
    if coupled:
        R = rng.normal(size=(j, j))
        Mi = np.linalg.inv(np.eye(j) + 0.05 * R @ R.T)
    A = np.block([[np.zeros((j, j)), np.eye(j)], [-Mi @ np.diag(k), -Mi @ np.diag(d)]])
    B = np.vstack([np.zeros((j, j)), Mi @ np.diag(b)])
    E = np.hstack([np.eye(j), np.zeros((j, j))])
    return A, B, E


@pytest.fixture(params=[False, True], ids=["decoupled", "coupled"])
def thesis_plant(request):
    return thesis_like_plant(request.param)


@pytest.fixture
def make_random_plant():
    return random_plant


@pytest.fixture
def make_thesis_plant():
    return thesis_like_plant
