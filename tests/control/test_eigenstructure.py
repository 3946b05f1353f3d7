"""Eigenstructure assignment by the null-space method (Eq. 4.12-4.15)."""

from __future__ import annotations

import warnings

import control
import numpy as np
import pytest
from scipy.signal import place_poles

from brahma.control.augmented import augment, closed_loop
from brahma.control.eigenstructure import (
    EigenvalueSetError,
    IllConditionedError,
    UncontrollableEigenvalueError,
    admissible_subspace,
    assign_eigenstructure,
    match_eigenvalues,
    real_eigen_block,
)
from brahma.control.eigsets import THESIS_EIGENVALUE_SETS, parse_eigenvalues
from brahma.errors import ConfigError

EPS = np.finfo(float).eps


def check_design(A, B, eigs, design):
    """eig(A + BK) equals the requested multiset within a Bauer-Fike bound, K real, AV = VΛ."""
    Acl = A + B @ design.K
    assert design.K.dtype == float and np.all(np.isfinite(design.K))
    # (A + BK) V = V Λ: the closed loop is non-defective with the eigenvectors V
    R = Acl @ design.V - design.V @ real_eigen_block(design.eigenvalues)
    scale = np.linalg.norm(Acl) * np.linalg.norm(design.V)
    assert np.linalg.norm(R) <= 1e3 * EPS * scale
    assert np.isclose(design.residual, np.linalg.norm(R) / scale, rtol=1e-6, atol=1e-300)
    # V diagonalizes the closed loop
    L = np.linalg.solve(design.V, Acl @ design.V)
    assert np.allclose(L, real_eigen_block(design.eigenvalues),
                       atol=1e3 * EPS * design.cond_V * np.linalg.norm(Acl))
    # requested multiset (np.linalg.eig sees the eigenvalues up to cond(V)·eps·||Acl||)
    requested = np.asarray(eigs, dtype=complex)
    achieved = match_eigenvalues(requested, np.linalg.eigvals(Acl))
    bound = 1e3 * EPS * design.cond_V * np.linalg.norm(Acl)
    assert np.max(np.abs(achieved - requested)) <= bound
    return np.max(np.abs(achieved - requested))


def test_admissible_subspace_spans_null_space(make_random_plant):
    A, B, _ = make_random_plant(0, 6, 3)
    for lam in (-2.0, -1.0 + 3.0j):
        Q, Gc = admissible_subspace(A, B, lam)
        assert Q.shape == (6, 3) and Gc.shape == (3, 3)
        assert np.allclose(Q.conj().T @ Q, np.eye(3))
        W = np.random.default_rng(1).normal(size=(3, 4))
        assert np.allclose((A - lam * np.eye(6)) @ Q @ W + B @ Gc @ W, 0.0, atol=1e-12)


@pytest.mark.filterwarnings("ignore:Convergence was not reached")
@pytest.mark.parametrize("seed", range(6))
def test_distinct_real_and_complex_on_random_servo(make_random_plant, seed):
    n, m = 4 + seed % 3, 1 + seed % 3
    aug = augment(*make_random_plant(seed, n, m))
    rng = np.random.default_rng(100 + seed)
    pairs = (aug.N - 1) // 3
    c = -rng.uniform(1, 5, pairs) + 1j * rng.uniform(0.5, 3, pairs)
    eigs = np.concatenate([-rng.uniform(1, 8, aug.N - 2 * pairs), c, c.conj()])
    design = assign_eigenstructure(aug.A, aug.B, eigs)
    check_design(aug.A, aug.B, eigs, design)
    # cross-check: python-control's place (u = -K x) reaches the same eigenvalues
    Kp = control.place(aug.A, aug.B, eigs)
    placed = match_eigenvalues(eigs, np.linalg.eigvals(aug.A - aug.B @ Kp))
    assert np.allclose(placed, eigs, atol=1e-6 * np.abs(eigs).max())


@pytest.mark.filterwarnings("ignore::UserWarning")
@pytest.mark.parametrize("seed", range(3))
def test_single_input_gain_is_unique_and_matches_place(make_random_plant, seed):
    aug = augment(*make_random_plant(10 + seed, 4, 1))
    eigs = [-1.0, -2.0, -3.0, -4.0 + 1.0j, -4.0 - 1.0j]
    design = assign_eigenstructure(aug.A, aug.B, eigs)
    check_design(aug.A, aug.B, eigs, design)
    for K_ref in (control.place(aug.A, aug.B, eigs), control.place_varga(aug.A, aug.B, eigs)):
        assert np.allclose(design.K, -K_ref, rtol=1e-6, atol=1e-8 * np.abs(K_ref).max())


@pytest.mark.parametrize("seed", range(5))
def test_repeated_eigenvalues_up_to_m(make_random_plant, seed):
    n, m = 7, 3
    aug = augment(*make_random_plant(20 + seed, n, m))
    # -2 three times (= m), -3 twice, a complex pair repeated twice, -5
    eigs = [-2.0] * 3 + [-3.0] * 2 + [-1 + 2j, -1 - 2j] * 2 + [-5.0]
    design = assign_eigenstructure(aug.A, aug.B, eigs)
    check_design(aug.A, aug.B, eigs, design)
    assert design.cond_V < 1e8


def test_full_multiplicity_gain_is_unique_and_matches_place(make_random_plant):
    """With each eigenvalue repeated m times the eigenspaces, and so K, are unique."""
    aug = augment(*make_random_plant(30, 4, 2))
    eigs = [-2.0, -2.0, -3.0, -3.0, -4.0, -4.0]
    design = assign_eigenstructure(aug.A, aug.B, eigs)
    check_design(aug.A, aug.B, eigs, design)
    K_place = -control.place(aug.A, aug.B, eigs)
    assert np.allclose(design.K, K_place, rtol=1e-6, atol=1e-8 * np.abs(K_place).max())


@pytest.mark.parametrize("name", sorted(THESIS_EIGENVALUE_SETS))
def test_thesis_sets_on_36_state_hand(thesis_plant, name):
    A, B, E = thesis_plant
    aug = augment(A, B, E)
    assert aug.N == 36 and aug.m == 12
    eigs = parse_eigenvalues(THESIS_EIGENVALUE_SETS[name])
    design = assign_eigenstructure(aug.A, aug.B, eigs)
    worst = check_design(aug.A, aug.B, eigs, design)
    # observed accuracy of np.linalg.eig on these closed loops: ~1e-9 .. 1e-8 rad/s
    assert worst < 1e-6
    # each eigenvalue is semisimple: 12 independent eigenvectors per value
    for lam in np.unique(eigs.real):
        cols = np.isclose(design.eigenvalues.real, lam)
        assert np.linalg.matrix_rank(design.V[:, cols]) == 12


def _place_yt(A, B, eigs):
    """scipy's place_poles (YT), which python-control's `place` wraps, with few iterations:
    the nominal set leaves nothing to iterate on, and the default takes a minute here."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return -place_poles(A, B, np.real(eigs), maxiter=2).gain_matrix


def test_nominal_gain_on_decoupled_hand_matches_place_and_varga(make_thesis_plant):
    """The nominal set repeats each value m = 12 times, so K is unique (the spans are fixed)."""
    aug = augment(*make_thesis_plant(coupled=False))
    eigs = parse_eigenvalues("nominal")
    K = assign_eigenstructure(aug.A, aug.B, eigs).K
    with pytest.warns(Warning):  # slycot's stability heuristic on large gains
        K_varga = -control.place_varga(aug.A, aug.B, eigs)
    scale = np.abs(K).max()
    assert np.abs(K - _place_yt(aug.A, aug.B, eigs)).max() < 1e-8 * scale
    assert np.abs(K - K_varga).max() < 1e-8 * scale


def test_nominal_gain_on_coupled_hand_matches_place_and_beats_varga(make_thesis_plant):
    """On the coupled hand Varga's Schur method loses accuracy (slycot warns); ours does not."""
    aug = augment(*make_thesis_plant(coupled=True))
    eigs = parse_eigenvalues("nominal")
    K = assign_eigenstructure(aug.A, aug.B, eigs).K
    assert np.abs(K - _place_yt(aug.A, aug.B, eigs)).max() < 1e-8 * np.abs(K).max()
    with pytest.warns(Warning):
        K_varga = -control.place_varga(aug.A, aug.B, eigs)

    def subspace_error(K):  # (A' + B'K − λI) Q(λ) = 0 on the whole admissible subspace
        Acl = aug.A + aug.B @ K
        return max(np.linalg.norm((Acl - lam * np.eye(36)) @ admissible_subspace(
            aug.A, aug.B, lam)[0]) / np.linalg.norm(Acl) for lam in (-40.0, -50.0, -60.0))

    def eig_error(K):
        return np.abs(match_eigenvalues(eigs, np.linalg.eigvals(aug.A + aug.B @ K)) - eigs).max()

    assert subspace_error(K) < 1e-15 and eig_error(K) < 1e-7
    assert eig_error(K_varga) < 0.1  # the same design, to Varga's accuracy
    assert subspace_error(K) < 1e-3 * subspace_error(K_varga)


def test_complex_pairs_on_hand(make_thesis_plant):
    aug = augment(*make_thesis_plant(coupled=True))
    eigs = parse_eigenvalues("-40+10jx6,-50x12,-60x4,-70x4,-80x4")
    design = assign_eigenstructure(aug.A, aug.B, eigs)
    check_design(aug.A, aug.B, eigs, design)


def test_desired_eigenvectors_are_projected(make_random_plant):
    aug = augment(*make_random_plant(40, 4, 2))
    eigs = [-1.0, -2.0, -3.0, -4.0, -5.0, -6.0]
    N = aug.N
    rng = np.random.default_rng(3)
    desired = np.full((N, N), np.nan)
    # column 0: an admissible vector is reproduced exactly (up to scale)
    Q0, _ = admissible_subspace(aug.A, aug.B, -1.0)
    v_adm = Q0 @ np.array([0.6, -0.8])
    desired[:, 0] = v_adm
    # column 1: a random vector becomes its least-squares projection onto the subspace
    d1 = rng.normal(size=N)
    desired[:, 1] = d1
    # column 2: only two entries specified
    desired[:2, 2] = [1.0, -1.0]
    design = assign_eigenstructure(aug.A, aug.B, eigs, desired)
    check_design(aug.A, aug.B, eigs, design)
    V = design.V / np.linalg.norm(design.V, axis=0)

    def column(lam):  # V's columns follow design.eigenvalues, not the requested order
        return V[:, int(np.flatnonzero(design.eigenvalues == lam)[0])]

    assert abs(abs(column(-1.0) @ v_adm) - 1.0) < 1e-10
    Q1, _ = admissible_subspace(aug.A, aug.B, -2.0)
    proj = Q1 @ (Q1.T @ d1)
    assert abs(abs(column(-2.0) @ proj) / np.linalg.norm(proj) - 1.0) < 1e-10
    Q2, _ = admissible_subspace(aug.A, aug.B, -3.0)
    w = np.linalg.lstsq(Q2[:2], [1.0, -1.0], rcond=None)[0]
    fit = Q2 @ w
    assert abs(abs(column(-3.0) @ fit) / np.linalg.norm(fit) - 1.0) < 1e-10


def test_desired_complex_pair_vector(make_random_plant):
    aug = augment(*make_random_plant(41, 4, 2))
    eigs = [-1 + 1j, -1 - 1j, -2.0, -3.0, -4.0, -5.0]
    Q, _ = admissible_subspace(aug.A, aug.B, -1 + 1j)
    v = Q @ np.array([1.0, 1j]) / np.sqrt(2)
    desired = np.full((6, 6), np.nan, dtype=complex)
    desired[:, 1] = v.conj()  # given for the conjugate member
    design = assign_eigenstructure(aug.A, aug.B, eigs, desired)
    check_design(aug.A, aug.B, eigs, design)
    j = int(np.flatnonzero(design.eigenvalues.imag > 0)[0])
    got = design.V[:, j] + 1j * design.V[:, j + 1]
    assert abs(abs(np.vdot(got, v)) / np.linalg.norm(got) - 1.0) < 1e-10
    desired[:, 0] = 2.0 * v  # both members given but not conjugate
    with pytest.raises(ConfigError, match="not conjugate"):
        assign_eigenstructure(aug.A, aug.B, eigs, desired)


# errors

def test_multiplicity_above_m_is_rejected(make_random_plant):
    aug = augment(*make_random_plant(50, 4, 2))
    with pytest.raises(EigenvalueSetError, match=r"requested 3 times.*at most rank B' = 2"):
        assign_eigenstructure(aug.A, aug.B, [-1.0] * 3 + [-2.0, -3.0, -4.0])


def test_uncontrollable_eigenvalue_is_rejected():
    A = np.diag([-1.0, -2.0, -3.0])
    B = np.array([[1.0], [1.0], [0.0]])  # the mode at -3 is not reachable
    with pytest.raises(UncontrollableEigenvalueError, match=r"-3 is uncontrollable.*rank"):
        assign_eigenstructure(A, B, [-3.0, -4.0, -5.0])
    # without -3 in the set every S(λ) has full rank, but the mode at -3 cannot move, so the
    # admissible vectors cannot span the state space: V is singular
    with pytest.raises(IllConditionedError):
        assign_eigenstructure(A, B, [-4.0, -5.0, -6.0])


def test_ill_conditioned_v_reports_condition_number(make_random_plant):
    aug = augment(*make_random_plant(51, 4, 2))
    eigs = [-1.0, -1.0 - 1e-13, -2.0, -3.0, -4.0, -5.0]
    desired = np.full((6, 6), np.nan)
    Q, _ = admissible_subspace(aug.A, aug.B, -1.0)
    desired[:, 0] = desired[:, 1] = Q[:, 0]  # the same vector twice: V singular
    with pytest.raises(IllConditionedError, match=r"cond\(V\) = ") as info:
        assign_eigenstructure(aug.A, aug.B, eigs, desired)
    assert info.value.cond > 1e12
    with pytest.raises(IllConditionedError):
        assign_eigenstructure(aug.A, aug.B, [-1.0, -2, -3, -4, -5, -6], cond_max=1.0)


@pytest.mark.parametrize(("eigs", "message"), [
    ([-1.0, -2.0, -3.0 + 1j, -4.0, -5.0, -6.0], "not closed under conjugation"),
    ([-1.0, -2.0, -3.0 + 1j, -3.0 - 2j, -5.0, -6.0], "no conjugate partner"),
    ([-1.0, -2.0, -3.0], "exactly N = 6"),
    ([-1.0, -2.0, np.nan, -4.0, -5.0, -6.0], "finite"),
])
def test_invalid_sets_are_rejected(make_random_plant, eigs, message):
    aug = augment(*make_random_plant(52, 4, 2))
    with pytest.raises(EigenvalueSetError, match=message):
        assign_eigenstructure(aug.A, aug.B, eigs)


def test_non_finite_matrices_are_rejected(make_random_plant):
    aug = augment(*make_random_plant(53, 4, 2))
    A = np.array(aug.A)
    A[0, 0] = np.inf
    with pytest.raises(ConfigError, match="finite"):
        assign_eigenstructure(A, aug.B, [-1.0] * 2 + [-2.0] * 2 + [-3.0] * 2)


def test_errors_are_value_errors(make_random_plant):
    aug = augment(*make_random_plant(54, 4, 2))
    with pytest.raises(ValueError):
        assign_eigenstructure(aug.A, aug.B, [-1.0])


def test_closed_loop_is_eq_4_8(make_random_plant):
    A, B, E = make_random_plant(55, 4, 2)
    aug = augment(A, B, E)
    K = np.random.default_rng(0).normal(size=(2, 6))
    K1, K2 = K[:, :4], K[:, 4:]
    expected = np.block([[A + B @ K1, B @ K2], [-E, np.zeros((2, 2))]])
    assert np.array_equal(closed_loop(aug, K), expected)
