"""Numerical inverse kinematics of one finger by damped least squares (thesis §2.3.4).

The thesis solves the inverse kinematics numerically and iteratively and notes that it has
multiple solutions. Here: the task error e = W·[p* − p; log(R*·Rᵀ)] (frame 0, W a diagonal
weight/mask) is driven to zero by damped least-squares steps
    Δq = (JᵀWᵀWJ + λ²I)⁻¹ JᵀWᵀ e            (J: Eq. 2.20, active columns only)
with Levenberg-Marquardt control of λ: a step that does not lower |e| is rejected and λ raised
(×8), an accepted one lowers λ (÷2, down to `IKOptions.damping`).
Joint limits are respected by projection: a joint at a bound whose step points outward is frozen
for that iteration (the step is recomputed without it) and the new q is clipped to the limits.
A result object says whether it converged; `raise_on_failure=True` raises `IKError` instead.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from brahma.errors import BrahmaError
from brahma.model.kinematics import FingerFrames, frames, frames_jacobian
from brahma.model.params import Finger


@dataclass(frozen=True)
class Target:
    """What the fingertip should reach, in frame 0.

    `weights` scale the six error components [x, y, z, rx, ry, rz] (position in m, rotation in
    rad, both along frame-0 axes); 0 masks a component out. Default: 1 for the parts given.
    For a planar flexion task, weight only the rotation about the flexion axis (z).
    """

    position: np.ndarray | None = None  # (3,) m
    rotation: np.ndarray | None = None  # (3, 3), wanted R06
    weights: np.ndarray | None = None  # (6,)

    def __post_init__(self) -> None:
        if self.position is None and self.rotation is None:
            raise ValueError("IK target: give a position, a rotation or both")
        if self.position is not None:
            p = np.asarray(self.position, dtype=float)
            if p.shape != (3,) or not np.all(np.isfinite(p)):
                raise ValueError(f"IK target position: expected 3 finite numbers, got {p}")
            object.__setattr__(self, "position", p)
        if self.rotation is not None:
            R = np.asarray(self.rotation, dtype=float)
            if R.shape != (3, 3) or not np.allclose(R @ R.T, np.eye(3), atol=1e-9) \
                    or np.linalg.det(R) < 0:
                raise ValueError("IK target rotation: expected a 3x3 rotation matrix")
            object.__setattr__(self, "rotation", R)
        given = np.repeat([self.position is not None, self.rotation is not None], 3)
        w = given.astype(float) if self.weights is None else np.asarray(self.weights, float)
        if w.shape != (6,) or np.any(w < 0) or not np.all(np.isfinite(w)):
            raise ValueError(f"IK target weights: expected 6 non-negative numbers, got {w}")
        if np.any(w[~given] != 0):
            raise ValueError("IK target weights: non-zero weight on a part that has no target")
        if not np.any(w > 0):
            raise ValueError("IK target weights: all zero, nothing to solve for")
        object.__setattr__(self, "weights", w)


@dataclass(frozen=True)
class IKOptions:
    damping: float = 1e-4  # λ, in units of the weighted error
    tolerance: float = 1e-10  # converged when |W e| is below this
    max_iterations: int = 200
    max_step: float = 0.3  # rad, largest change of one joint per iteration
    stall_step: float = 1e-13  # rad: a step smaller than this without convergence = stalled


@dataclass(frozen=True)
class IKResult:
    q: np.ndarray  # (4,) theta3..theta6, within the joint limits
    converged: bool
    iterations: int
    residual: float  # |W e| at q
    position_error: float  # m, |p* − p| (nan without a position target)
    orientation_error: float  # rad, angle of R*·Rᵀ (nan without a rotation target)
    message: str


class IKError(BrahmaError):
    """The IK did not converge; `.result` holds the last iterate."""

    def __init__(self, result: IKResult) -> None:
        super().__init__(f"inverse kinematics did not converge: {result.message}")
        self.result = result


def limits(finger: Finger) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds (4,) of theta3..theta6, rad."""
    return (np.array([j.lower for j in finger.joints]),
            np.array([j.upper for j in finger.joints]))


def task_error(fr: FingerFrames, target: Target) -> np.ndarray:
    """Unweighted error [p* − p; log(R*·Rᵀ)] (6,) in frame 0 (zero parts where no target)."""
    e = np.zeros(6)
    if target.position is not None:
        e[:3] = target.position - fr.tip
    if target.rotation is not None:
        e[3:] = Rotation.from_matrix(target.rotation @ fr.rotation.T).as_rotvec()
    return e


def _result(fr: FingerFrames, q: np.ndarray, target: Target, converged: bool, it: int,
            message: str) -> IKResult:
    e = task_error(fr, target)
    return IKResult(
        q=q.copy(), converged=converged, iterations=it,
        residual=float(np.linalg.norm(target.weights * e)),
        position_error=float(np.linalg.norm(e[:3])) if target.position is not None else np.nan,
        orientation_error=float(np.linalg.norm(e[3:])) if target.rotation is not None else np.nan,
        message=message)


def _step(J: np.ndarray, e: np.ndarray, free: np.ndarray, damping: float) -> np.ndarray:
    """Damped least-squares step over the free joints (others 0)."""
    dq = np.zeros(J.shape[1])
    Jf = J[:, free]
    A = Jf.T @ Jf + damping**2 * np.eye(Jf.shape[1])
    dq[free] = np.linalg.solve(A, Jf.T @ e)
    return dq


def solve(finger: Finger, target: Target, q0: np.ndarray | None = None, *,
          active: Sequence[bool] | None = None, options: IKOptions | None = None,
          theta1: float = 0.0, theta2: float = 0.0,
          raise_on_failure: bool = False) -> IKResult:
    """Joint angles (theta3..theta6) putting the tip on `target`, starting from `q0` (default
    0; clipped into the limits). Joints with `active` False keep their (clipped) q0 value."""
    opt = options or IKOptions()
    lo, hi = limits(finger)
    q = np.zeros(4) if q0 is None else np.asarray(q0, dtype=float)
    act = np.ones(4, bool) if active is None else np.asarray(active, dtype=bool)
    if q.shape != (4,) or act.shape != (4,) or not act.any():
        raise ValueError("IK: q0 and active must have 4 entries, at least one joint active")
    q = np.clip(q, lo, hi)
    W = target.weights
    converged, message, it = False, "", 0
    lam = opt.damping
    fr = frames(finger, q, theta1, theta2)
    e = W * task_error(fr, target)
    while True:
        if np.linalg.norm(e) < opt.tolerance:
            converged, message = True, f"converged in {it} iterations"
            break
        if it == opt.max_iterations:
            message = f"no convergence in {it} iterations (residual {np.linalg.norm(e):.3g})"
            break
        J = W[:, None] * frames_jacobian(fr)
        free = act.copy()
        while True:  # freeze joints pushed outward at a bound, then re-solve
            dq = _step(J, e, free, lam)
            blocked = free & (((q <= lo) & (dq < 0)) | ((q >= hi) & (dq > 0)))
            if not blocked.any() or blocked.sum() == free.sum():
                dq[blocked] = 0.0
                break
            free &= ~blocked
        dq *= min(1.0, opt.max_step / max(np.abs(dq).max(), 1e-300))
        q_new = np.clip(q + dq, lo, hi)
        it += 1
        if np.abs(q_new - q).max() < opt.stall_step:
            message = (f"stalled after {it} iterations at residual {np.linalg.norm(e):.3g}: the "
                       "target is out of reach within the joint limits (or a local minimum)")
            break
        fr_new = frames(finger, q_new, theta1, theta2)
        e_new = W * task_error(fr_new, target)
        if np.linalg.norm(e_new) < np.linalg.norm(e):  # Levenberg-Marquardt: accept, relax
            q, fr, e = q_new, fr_new, e_new
            lam = max(lam / 2, opt.damping)
        else:  # reject, damp harder (shorter, more gradient-like step)
            lam *= 8
    result = _result(fr, q, target, converged, it, message)
    if raise_on_failure and not converged:
        raise IKError(result)
    return result


def solve_many(finger: Finger, target: Target, q0: np.ndarray | None = None, *,
               seeds: int = 32, rng: np.random.Generator | int | None = 0,
               distinct: float = 1e-3, active: Sequence[bool] | None = None,
               options: IKOptions | None = None, theta1: float = 0.0,
               theta2: float = 0.0) -> list[IKResult]:
    """Distinct converged solutions from `seeds` random starts inside the limits (active joints
    drawn uniformly; inactive ones from q0). Two solutions are distinct when some joint differs
    by more than `distinct` rad. Sorted by residual; empty if none converged."""
    lo, hi = limits(finger)
    gen = np.random.default_rng(rng)
    base = np.clip(np.zeros(4) if q0 is None else np.asarray(q0, dtype=float), lo, hi)
    act = np.ones(4, bool) if active is None else np.asarray(active, dtype=bool)
    found: list[IKResult] = []
    for _ in range(seeds):
        start = np.where(act, gen.uniform(lo, hi), base)
        r = solve(finger, target, start, active=act, options=options, theta1=theta1,
                  theta2=theta2)
        if r.converged and all(np.abs(r.q - s.q).max() > distinct for s in found):
            found.append(r)
    return sorted(found, key=lambda r: r.residual)


@dataclass(frozen=True)
class TrajectoryResult:
    q: np.ndarray  # (N, 4)
    results: list[IKResult] = field(repr=False)

    @property
    def converged(self) -> np.ndarray:
        return np.array([r.converged for r in self.results])

    @property
    def iterations(self) -> np.ndarray:
        return np.array([r.iterations for r in self.results])

    @property
    def residual(self) -> np.ndarray:
        return np.array([r.residual for r in self.results])


def solve_trajectory(finger: Finger, targets: Sequence[Target], q0: np.ndarray, *,
                     active: Sequence[bool] | None = None, options: IKOptions | None = None,
                     theta1: float = 0.0, theta2: float = 0.0,
                     raise_on_failure: bool = False) -> TrajectoryResult:
    """IK at every sample of a tip trajectory, each warm-started from the previous solution."""
    results: list[IKResult] = []
    q = np.asarray(q0, dtype=float)
    for target in targets:
        r = solve(finger, target, q, active=active, options=options, theta1=theta1,
                  theta2=theta2, raise_on_failure=raise_on_failure)
        results.append(r)
        q = r.q
    return TrajectoryResult(q=np.array([r.q for r in results]), results=results)
