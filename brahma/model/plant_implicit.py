"""Derivatives for the stiff-stable fixed-step integrators of `brahma.sim.integrators`.

The plant's stiffness is all in its linear part (armature pole -Ra/L, the flexible coupling's
Bc on light links, the back-EMF damping); the rigid-body terms (mass matrix, Coriolis,
gravity) are mild. Both functions here treat the linear part implicitly and the rigid-body part
explicitly, and they cost one ABA call: the implicit linear terms of each joint fold into one
extra diagonal of the mass matrix, which is Pinocchio's armature. The modified models are
cached per step in `PlantData.implicit`.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from brahma.model.plant_core import PlantData, PlantModel, affine_part, applied_input


def _diagonal(M: np.ndarray, what: str) -> np.ndarray:
    if np.any(M - np.diag(np.diag(M))):
        raise AssertionError(f"{what} should be diagonal (each drive acts on its own joint)")
    return np.diag(M).copy()


def joint_linear_terms(model: PlantModel) -> tuple[np.ndarray, np.ndarray]:
    """(D, K): the joint torque's own linear damping and stiffness, tau = ... - D v - K q
    (friction beta, the reflected motor friction and back-EMF damping of a rigid reduced
    drive, the coupling Bc and Kc of a flexible one). Both are diagonal by construction."""
    L = model.layout
    T = model.W[L.n:, : L.n]
    return _diagonal(-T[:, L.v], "joint damping"), _diagonal(-T[:, L.q], "joint stiffness")


def implicit_derivatives(model: PlantModel, data: PlantData, x: np.ndarray, u: np.ndarray,
                         h: float, out: np.ndarray | None = None) -> np.ndarray:
    """x' as `plant.derivatives`, except the joint accelerations a solve

        (M + h D + h^2 K) a + b(q, v) = tau(x, u) - h K v,

    so that the step v+ = v + h a, q+ = q + h v+ is implicit in the joint's own linear terms
    (`joint_linear_terms`) and explicit in everything else (used by "zoh_implicit")."""
    L = model.layout
    key = ("joint", h)
    cached = data.implicit.get(key)
    if cached is None:
        D, K = joint_linear_terms(model)
        pm = model.pin_model.copy()
        pm.armature = model.pin_model.armature + h * D + h * h * K
        cached = data.implicit[key] = (pm, pm.createData(), h * K, np.zeros(len(K)))
    pm, pd, hK, hKv = cached
    out, tau = affine_part(model, data, x, u, out)
    np.multiply(hK, x[L.v], out=hKv)
    tau -= hKv
    out[L.v] = pin.aba(pm, pd, x[L.q], x[L.v], tau)
    return out


def linearly_implicit_matrices(model: PlantModel, h: float, theta: float) -> tuple:
    """(W', Q, the model with the extra armature, its data, a work vector) of
    `linearly_implicit_derivatives`; also what the generated plant is built from."""
    L = model.layout
    n, nj = L.n, L.nj
    F, Wt = model.W[:n], model.W[n:]  # [F G] and [T S]
    k = np.full(n, theta * h)  # the implicit fraction of the step per state
    if L.current is not None:
        k[L.current] = h  # the armature: implicit Euler always
    P = np.linalg.inv(np.eye(n) - model.F * k[None, :])
    Ev = np.zeros((n, nj))
    Ev[L.v] = np.eye(nj)
    kTP = (Wt[:, :n] * k[None, :]) @ P
    Wp = np.vstack([F, Wt + kTP @ F])  # rows: r = F x + G u, tau' = tau + T K P r
    Q = np.hstack([P, P @ Ev])  # d = P r + P Ev a
    pm = model.pin_model.copy()
    pm.armature = model.pin_model.armature + _diagonal(-kTP @ Ev, "implicit joint terms")
    return Wp, Q, pm, pm.createData(), np.zeros(n + nj)


def linearly_implicit_derivatives(model: PlantModel, data: PlantData, x: np.ndarray,
                                  u: np.ndarray, h: float, theta: float,
                                  out: np.ndarray | None = None) -> np.ndarray:
    """The rate d of a linearly implicit step x+ = x + h d:

        d = F (x + K d) + G u + [0; a],   M(q) a + b(q, v) = tau(x + K d, u),

    i.e. the whole affine part (drives, couplings, friction) implicit, at x + K d, and the
    rigid-body part (M, Coriolis, gravity) explicit, at x. K = diag(theta h) except for the
    armature currents, which always take K = h: theta = 1 is implicit Euler in the affine part
    (L-stable); theta = 1/2 the implicit midpoint (trapezoidal) rule there, second order and
    A-stable (the step stays first order overall, through the rigid-body terms at x). The
    armature pole (-Ra/L) lies far beyond 1/h at real-time steps and its response is
    quasi-static there, so it gets the L-stable Euler rather than the trapezoid's ringing.
    Eliminating the drive states per joint leaves (M + diag(c)) a = tau' - b: one ABA call on a
    model with the extra armature c."""
    n = model.layout.n
    key = ("linear", h, theta)
    cached = data.implicit.get(key)
    if cached is None:
        cached = data.implicit[key] = linearly_implicit_matrices(model, h, theta)
    Wp, Q, pm, pd, r = cached
    L = model.layout
    xu = data.xu
    xu[:n] = x
    applied_input(model, u, out=xu[n:])
    np.dot(Wp, xu, out=r)
    r[n:] = pin.aba(pm, pd, x[L.q], x[L.v], r[n:])
    if out is None:
        out = np.empty(n)
    return np.dot(Q, r, out=out)
