"""Eigenstructure assignment by the null-space method, Eq. 4.12-4.15.

For each requested closed-loop eigenvalue λi a vector [vi; gi] is taken from the null space of
S(λi) = [A − λi I, B] (4.12, 4.13); then K = [g1 … gN]·[v1 … vN]⁻¹ (4.14, 4.15), so that
(A + B K) vi = λi vi (sign convention u = +K x). Pass the augmented A', B' of Eq. 4.5.

Choice of the vectors. vi ranges over the admissible subspace range(Qi) (dimension rank B = m
when λi is controllable). An eigenvalue repeated k <= m times takes k independent vectors of
it, so the closed loop is non-defective there. The free vectors are first picked greedily (each
group as orthogonal as possible to those already chosen), then improved by sweeps of the
Kautsky-Nichols-Van Dooren "method 0" update (each vector replaced by the admissible one closest
to the normal of the others), keeping the best-conditioned V. A complex pair uses v and its
conjugate; the real V holds Re v and Im v, which makes K real. Desired eigenvectors (entries
NaN = "don't care") are projected onto the admissible subspace by least squares in its basis,
and stay fixed. The columns of V follow `EigenstructureDesign.eigenvalues` (grouped by value),
not the order of the request.

Accuracy observed on the thesis-shaped hand (24 states, 12 inputs, augmented to 36, with and
without inertia coupling; tests/control/test_eigenstructure.py): for the sets of spec §4, each
value repeated 12 times, the closed loop is non-defective with ||(A'+B'K)V − VΛ|| / (||A'+B'K||
||V||) ~ 1e-19, and np.linalg.eig returns the 12-fold eigenvalues within ~1e-10 (set 1) to
~7e-9 rad/s (set 3) of the request; cond(V) is 1.6e4 (set 1) to 5e5 (set 3), mostly the
different scales of angles, rates and integrals in the eigenvectors. For these sets K is unique
and agrees with scipy's place_poles (the method behind python-control's `place`) to ~1e-11
relative; slycot's Varga method (`place_varga`) agrees on the decoupled hand but loses accuracy
on the coupled one (eigenvalues off by ~0.03 rad/s, with a slycot warning).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from brahma.errors import ConfigError


class EigenstructureError(ConfigError):
    """A requested eigenstructure cannot be assigned; the message says why."""


class EigenvalueSetError(EigenstructureError):
    """The set itself is invalid: count, non-finite, not closed under conjugation, multiplicity."""


class UncontrollableEigenvalueError(EigenstructureError):
    """rank [A − λI, B] < n: λ cannot be assigned."""


class IllConditionedError(EigenstructureError):
    """The eigenvector matrix V is singular or too ill-conditioned to invert."""

    def __init__(self, message: str, cond: float) -> None:
        super().__init__(message)
        self.cond = cond


@dataclass(frozen=True)
class EigenstructureDesign:
    """Result of `assign_eigenstructure`.

    K (m x N): the gain, u = +K x. eigenvalues (N, complex): in the column order of V, a pair as
    λ, conj(λ). V, G (real): columns vi, gi, a pair as (Re v, Im v). cond_V: 2-norm condition
    number of V. residual: ||(A + B K) V − V Λ||_F / (||A + B K||_F ||V||_F), with
    Λ = `real_eigen_block(eigenvalues)`.
    """

    K: np.ndarray
    V: np.ndarray
    G: np.ndarray
    eigenvalues: np.ndarray
    cond_V: float
    residual: float


@dataclass
class _Column:
    lam: complex
    Q: np.ndarray  # orthonormal basis of the admissible v's
    Gc: np.ndarray  # g = Gc w for v = Q w
    is_real: bool
    desired: np.ndarray | None  # N-vector with NaN entries for "don't care", or None


def admissible_subspace(A: np.ndarray, B: np.ndarray, lam: complex,
                        rank_rtol: float = 1e-10) -> tuple[np.ndarray, np.ndarray]:
    """Basis of the null space of S(λ) = [A − λI, B] (Eq. 4.12, 4.13), split as v = Q w, g = Gc w.

    Q (N x r) is orthonormal, r = rank B; every w gives (A − λI) Q w + B Gc w = 0.
    Raises UncontrollableEigenvalueError when rank S(λ) < N.
    """
    N = B.shape[0]
    real = abs(complex(lam).imag) == 0.0
    shift = complex(lam).real if real else complex(lam)
    S = np.hstack([A - shift * np.eye(N), B])
    _, s, Vh = np.linalg.svd(S, full_matrices=True)
    rank = int(np.sum(s > rank_rtol * s[0]))
    if rank < N:
        raise UncontrollableEigenvalueError(
            f"eigenvalue {_fmt(lam)} is uncontrollable: rank [A' - λI, B'] = {rank} < {N} "
            f"(smallest singular value {s[-1]:.3g}, largest {s[0]:.3g})")
    basis = Vh[N:].conj().T  # (N + m) x m, orthonormal
    Uv, sv, Wh = np.linalg.svd(basis[:N], full_matrices=False)
    r = int(np.sum(sv > rank_rtol))
    Q = Uv[:, :r]
    Gc = basis[N:] @ (Wh[:r].conj().T / sv[:r])
    return Q, Gc


def real_eigen_block(eigenvalues: np.ndarray) -> np.ndarray:
    """Λ with (A + B K) V = V Λ for the real V: diagonal for real λ, [[σ, ω], [−ω, σ]] per pair."""
    lam = np.asarray(eigenvalues, dtype=complex)
    L = np.zeros((lam.size, lam.size))
    j = 0
    while j < lam.size:
        if lam[j].imag == 0.0:
            L[j, j] = lam[j].real
            j += 1
        else:
            s, w = lam[j].real, lam[j].imag
            L[j:j + 2, j:j + 2] = [[s, w], [-w, s]]
            j += 2
    return L


def match_eigenvalues(requested, achieved) -> np.ndarray:
    """`achieved` reordered so that element i pairs with requested[i], the one-to-one pairing of
    the two multisets with the least total distance."""
    a = np.asarray(requested, dtype=complex).ravel()
    b = np.asarray(achieved, dtype=complex).ravel()
    if a.size != b.size:
        raise ValueError(f"match_eigenvalues: {a.size} requested vs {b.size} achieved")
    rows, cols = linear_sum_assignment(np.abs(a[:, None] - b[None, :]))
    out = np.empty_like(b)
    out[rows] = b[cols]
    return out


def _fmt(lam: complex) -> str:
    lam = complex(lam)
    return f"{lam.real:g}" if lam.imag == 0 else f"{lam.real:g}{lam.imag:+g}j"


def _close(a: complex, b: complex) -> bool:
    return abs(a - b) <= 1e-9 * max(1.0, abs(a), abs(b))


def _validate(eigenvalues, N: int) -> tuple[np.ndarray, np.ndarray]:
    """Return (eigenvalues as complex with tiny imaginary parts zeroed, conjugate partner index)."""
    lam = np.asarray(eigenvalues, dtype=complex).ravel()
    if not np.all(np.isfinite(lam)):
        raise EigenvalueSetError(f"eigenvalues must be finite, got {lam[~np.isfinite(lam)]}")
    if lam.size != N:
        raise EigenvalueSetError(f"need exactly N = {N} eigenvalues (n + m of the augmented "
                                 f"system), got {lam.size}")
    tiny = np.abs(lam.imag) <= 1e-12 * np.maximum(1.0, np.abs(lam))
    lam = np.where(tiny, lam.real + 0j, lam)
    partner = np.full(N, -1)
    pos, neg = np.flatnonzero(lam.imag > 0), np.flatnonzero(lam.imag < 0)
    if pos.size != neg.size:
        raise EigenvalueSetError(f"the set is not closed under conjugation: {pos.size} "
                                 f"eigenvalues with Im > 0, {neg.size} with Im < 0")
    if pos.size:
        rows, cols = linear_sum_assignment(np.abs(lam[pos][:, None] - lam[neg][None, :].conj()))
        for i, j in zip(pos[rows], neg[cols], strict=True):
            if not _close(lam[i], lam[j].conjugate()):
                raise EigenvalueSetError(f"the set is not closed under conjugation: "
                                         f"{_fmt(lam[i])} has no conjugate partner")
            partner[i], partner[j] = j, i
            lam[j] = lam[i].conjugate()
    return lam, partner


def _desired_column(desired: np.ndarray | None, i: int, j: int, N: int) -> np.ndarray | None:
    """The desired vector for eigenvalue index i (partner j, or -1), or None when free."""
    if desired is None:
        return None
    mine = desired[:, i]
    theirs = desired[:, j].conj() if j >= 0 else np.full(N, np.nan)
    have_mine, have_theirs = np.isfinite(mine).any(), np.isfinite(theirs).any()
    if have_mine and have_theirs:
        both = np.isfinite(mine) & np.isfinite(theirs)
        if np.any(np.isfinite(mine) != np.isfinite(theirs)) or not np.allclose(mine[both],
                                                                              theirs[both]):
            raise EigenstructureError(f"desired eigenvectors {i} and {j} belong to a conjugate "
                                      "pair but are not conjugate")
    return mine if have_mine else (theirs if have_theirs else None)


def _top_directions(M: np.ndarray, k: int, real: bool) -> np.ndarray:
    """The k unit vectors w maximizing ||M w|| (real w when `real`)."""
    if real:
        M = np.vstack([M.real, M.imag])
    _, _, Wh = np.linalg.svd(M, full_matrices=True)
    return Wh[:k].conj().T


def _project_desired(col: _Column, index: int) -> np.ndarray:
    """Least-squares fit in the basis Q of the specified entries of the desired vector."""
    d = col.desired
    mask = np.isfinite(d)
    Qm, dm = col.Q[mask], d[mask]
    if col.is_real:
        Qm, dm = np.vstack([Qm.real, Qm.imag]), np.concatenate([dm.real, dm.imag])
    w = np.linalg.lstsq(Qm, dm, rcond=None)[0]
    v = col.Q @ w
    if np.linalg.norm(v) <= 1e-12 * np.linalg.norm(d[mask]):
        raise EigenstructureError(f"desired eigenvector {index} for {_fmt(col.lam)} is "
                                  "orthogonal to its admissible subspace")
    return v / np.linalg.norm(v)


def _build_columns(A, B, lam, partner, desired, rank_rtol):
    """Admissible subspaces per distinct eigenvalue: the columns of V (a pair as λ, conj λ) and,
    per group of equal eigenvalues, the indices of its columns with Im >= 0."""
    N = A.shape[0]
    groups: list[tuple[complex, list[int]]] = []  # (λ, indices with Im >= 0)
    for i in np.argsort(lam.real, kind="stable"):
        if lam[i].imag < 0:
            continue
        for g_lam, members in groups:
            if _close(g_lam, lam[i]):
                members.append(int(i))
                break
        else:
            groups.append((complex(lam[i]), [int(i)]))
    columns: list[_Column] = []
    group_cols: list[list[int]] = []
    for g_lam, members in groups:
        Q, Gc = admissible_subspace(A, B, g_lam, rank_rtol)
        if len(members) > Q.shape[1]:
            raise EigenvalueSetError(
                f"eigenvalue {_fmt(g_lam)} is requested {len(members)} times, but at most "
                f"rank B' = {Q.shape[1]} copies can be assigned (multiplicity <= m)")
        is_real = g_lam.imag == 0
        cols = []
        for i in members:
            d = _desired_column(desired, i, partner[i], N)
            cols.append(len(columns))
            columns.append(_Column(g_lam, Q, Gc, is_real, d))
            if not is_real:
                columns.append(_Column(g_lam.conjugate(), Q.conj(), Gc.conj(), False, None))
        group_cols.append(cols)
    return columns, group_cols


def _initial_vectors(columns, group_cols, N: int) -> tuple[np.ndarray, np.ndarray]:
    """Fixed (desired) vectors first, then each group greedily away from those chosen."""
    Vc = np.zeros((N, N), dtype=complex)
    W = np.zeros((max(c.Q.shape[1] for c in columns), N), dtype=complex)
    chosen: list[int] = []

    def put(j: int, w: np.ndarray) -> None:
        c = columns[j]
        Vc[:, j] = c.Q @ w
        W[: w.size, j] = w
        chosen.append(j)
        if not c.is_real:
            Vc[:, j + 1] = Vc[:, j].conj()
            W[: w.size, j + 1] = w.conj()
            chosen.append(j + 1)

    for j, c in enumerate(columns):
        if c.desired is not None:
            v = _project_desired(c, j)
            put(j, c.Q.conj().T @ v)
    for cols in group_cols:
        free = [j for j in cols if columns[j].desired is None]
        if not free:
            continue
        c = columns[free[0]]
        M = c.Q.astype(complex)
        if chosen:
            Qc, _ = np.linalg.qr(Vc[:, chosen])
            M = M - Qc @ (Qc.conj().T @ M)
        Wk = _top_directions(M, len(free), c.is_real)  # orthonormal w's: orthonormal v's
        for j, w in zip(free, Wk.T, strict=True):
            put(j, w)
    return Vc, W


def _knv_sweeps(columns, Vc, W, sweeps: int) -> tuple[np.ndarray, np.ndarray]:
    """KNV method-0 sweeps over the free columns; return the best-conditioned (Vc, W)."""
    free = [j for j, c in enumerate(columns)
            if c.desired is None and (c.is_real or c.lam.imag > 0)]
    best = (np.linalg.cond(Vc), Vc.copy(), W.copy())
    if not free:
        return best[1], best[2]
    for _ in range(sweeps):
        for j in free:
            c = columns[j]
            others = np.delete(Vc, j, axis=1)  # a pair's partner stays among the others
            Qo, _ = np.linalg.qr(others, mode="complete")
            y = Qo[:, -1]
            M = y.conj()[None, :] @ c.Q
            if np.linalg.norm(M) <= 1e-14:
                continue
            w = _top_directions(M, 1, c.is_real)[:, 0]
            r = w.size
            Vc[:, j] = c.Q @ w
            W[:r, j] = w
            if not c.is_real:
                Vc[:, j + 1] = Vc[:, j].conj()
                W[:r, j + 1] = w.conj()
        cond = np.linalg.cond(Vc)
        improved = cond < best[0] * (1.0 - 1e-6)
        if cond < best[0]:
            best = (cond, Vc.copy(), W.copy())
        if not improved:
            break
    return best[1], best[2]


def assign_eigenstructure(A, B, eigenvalues, desired=None, *, cond_max: float = 1e12,
                          sweeps: int = 30, rank_rtol: float = 1e-10) -> EigenstructureDesign:
    """Gain K with eig(A + B K) = `eigenvalues` by the null-space method (Eq. 4.12-4.15).

    A (N x N), B (N x m): for the servo, the augmented A', B' of Eq. 4.5. `eigenvalues`: N values,
    closed under conjugation, each repeated at most rank B times. `desired` (N x N, optional):
    column i is the wished eigenvector for eigenvalue i, NaN entries (or a whole NaN column) for
    "don't care". Raises an `EigenstructureError` subclass naming the problem.
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1] or B.ndim != 2 or B.shape[0] != A.shape[0]:
        raise EigenstructureError(f"need A (N x N) and B (N x m), got {A.shape} and {B.shape}")
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
        raise EigenstructureError("A and B must be finite")
    N = A.shape[0]
    lam, partner = _validate(eigenvalues, N)
    if desired is not None:
        desired = np.asarray(desired, dtype=complex)
        if desired.shape != (N, N):
            raise EigenstructureError(f"desired eigenvectors must be N x N = {(N, N)} "
                                      f"(NaN for don't care), got {desired.shape}")
    columns, group_cols = _build_columns(A, B, lam, partner, desired, rank_rtol)
    Vc, W = _initial_vectors(columns, group_cols, N)
    Vc, W = _knv_sweeps(columns, Vc, W, sweeps)
    V = np.empty((N, N))
    G = np.empty((B.shape[1], N))
    eigs = np.empty(N, dtype=complex)
    for j, c in enumerate(columns):
        g = c.Gc @ W[: c.Q.shape[1], j]
        eigs[j] = c.lam
        if c.is_real:
            V[:, j], G[:, j] = Vc[:, j].real, g.real
        elif c.lam.imag > 0:
            V[:, j], V[:, j + 1] = Vc[:, j].real, Vc[:, j].imag
            G[:, j], G[:, j + 1] = g.real, g.imag
    cond = float(np.linalg.cond(V))
    if not np.isfinite(cond) or cond > cond_max:
        raise IllConditionedError(f"eigenvector matrix V is singular or ill-conditioned: "
                                  f"cond(V) = {cond:.3g} > {cond_max:.3g}; spread the repeated "
                                  "eigenvalues or change the desired eigenvectors", cond)
    K = np.linalg.solve(V.T, G.T).T  # K = G V⁻¹ (Eq. 4.15)
    Acl = A + B @ K
    R = Acl @ V - V @ real_eigen_block(eigs)
    residual = float(np.linalg.norm(R) / (np.linalg.norm(Acl) * np.linalg.norm(V)))
    for a in (K, V, G, eigs):
        a.setflags(write=False)
    return EigenstructureDesign(K, V, G, eigs, cond, residual)
