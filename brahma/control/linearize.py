"""Linearization of the nonlinear plant at an operating point (spec §4 "Plant", Eq. 4.1-4.2):
x' = A dx + B du, y = C dx + D du about (x0, u0), with v0 = 0 and u0 holding gravity at q0.

A and B are analytic (Pinocchio's ABA derivatives, `brahma.model.plant.jacobians`); central
finite differences are there to check them. Outputs: the joint angles, then the joint rates
(the thesis's 12 angles + 12 rates for the 3-finger model); E selects the joint angles.
Also here: controllability/observability ranks with their singular values, and the linearized
roots of Table 3.1. The thesis's §4 model (from ADAMS) names its three fingers C, D and E (E
hangs from the carpus like a thumb); the project's are III (middle), IV (index) and V (thumb).
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np
import pinocchio as pin
import scipy.linalg

from brahma.control.linear_model import LinearModel, make_linear_model
from brahma.errors import ConfigError
from brahma.model import plant as pl
from brahma.model.params import HandModel, load_hand
from brahma.model.plant_implicit import joint_linear_terms

THESIS_TABLE_3_1 = {"vertical": [-0.096, -93.634], "horizontal": [-0.002, -93.535]}
# Which operating point is "horizontal": the palm facing down (gravity along -y0) with the
# finger straight, q0 = 0. There the gravity moment on theta4 is largest (u0 holds it) but its
# derivative, the gravity stiffness, is zero, so the slow root is 0 (a free integrator).
TABLE_3_1_POSTURES = {"vertical": "vertical", "horizontal": "horizontal"}


@dataclass(frozen=True)
class Linearization:
    """The LTI model about (x0, u0) of a plant, with the operating point."""

    model: LinearModel
    plant: pl.PlantModel
    q0: np.ndarray
    x0: np.ndarray
    u0: np.ndarray


def finite_difference_jacobians(plant: pl.PlantModel, x: np.ndarray, u: np.ndarray,
                                eps: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """(df/dx, df/du) by central differences, step eps*(1 + |x_i|) per coordinate."""
    data = plant.create_data()

    def f(xx: np.ndarray, uu: np.ndarray) -> np.ndarray:
        return pl.derivatives(plant, data, xx, uu)

    def columns(z: np.ndarray, fz) -> np.ndarray:
        J = np.zeros((plant.n_states, len(z)))
        for i in range(len(z)):
            d = eps * (1.0 + abs(z[i]))
            zp, zm = z.copy(), z.copy()
            zp[i] += d
            zm[i] -= d
            J[:, i] = (fz(zp) - fz(zm)) / (2 * d)
        return J

    return columns(x, lambda xx: f(xx, u)), columns(u, lambda uu: f(x, uu))


def linearize(plant: pl.PlantModel, q0: np.ndarray | float | None = None, *,
              method: str = "analytic", eps: float = 1e-6) -> Linearization:
    """Linearize `plant` at rest at joint angles q0 (default 0), u0 holding gravity."""
    if method not in ("analytic", "finite_difference"):
        raise ConfigError(f"method: expected 'analytic' or 'finite_difference', got {method!r}")
    data = plant.create_data()
    x0, u0 = pl.equilibrium(plant, data, q0)
    if method == "analytic":
        A, B = pl.jacobians(plant, data, x0, u0)
    else:
        A, B = finite_difference_jacobians(plant, x0, u0, eps)
    L = plant.layout
    nj, n = L.nj, L.n
    C = np.zeros((2 * nj, n))
    C[:nj, L.q] = np.eye(nj)
    C[nj:, L.v] = np.eye(nj)
    names = plant.state_names
    outputs = [names[i] for i in range(L.q.start, L.q.stop)]
    outputs += [names[i] for i in range(L.v.start, L.v.stop)]
    lin = make_linear_model(A, B, C, np.zeros((2 * nj, nj)), C[:nj], names,
                            plant.input_port.signals, outputs, source="linearize")
    return Linearization(model=lin, plant=plant, q0=x0[L.q].copy(), x0=x0, u0=u0)


def rank_report(model: LinearModel, rtol: float = 1e-10) -> dict:
    """Controllability and observability of (A, B, C), three ways:

    - Kalman: rank of python-control's ctrb/obsv matrices, with numpy's default tolerance and
      with singular values below rtol * sigma_max counted as zero. Badly scaled models (the
      19:1 gear, tiny link inertias, poles from -0.005 to -200 rad/s) make A^(n-1) overflow
      the others, so this test under-reports;
    - scaled Kalman: the same after rescaling, which does not change the ranks mathematically:
      the states balanced (scipy's `matrix_balance`, a diagonal similarity), time by the
      spectral radius rho(A), and each input column and output row to unit norm;
    - PBH on the rescaled system: the smallest relative singular value of [A - lambda I, B]
      and [A - lambda I; C] over the eigenvalues lambda of A; full rank if above rtol.
    """
    n = model.n
    Ab, T = scipy.linalg.matrix_balance(model.A, permute=False)
    t = np.diag(T)
    A, B, C = model.A, model.B, model.C
    rho = float(np.max(np.abs(np.linalg.eigvals(A)))) or 1.0
    As = Ab / rho
    Bs = B / t[:, None]
    Bs /= np.linalg.norm(Bs, axis=0)
    Cs = C * t[None, :]
    Cs /= np.linalg.norm(Cs, axis=1)[:, None]
    eig = np.linalg.eigvals(As)
    with np.errstate(over="ignore", invalid="ignore"):  # unscaled powers of A may overflow
        tests = {
            "controllability": (control.ctrb(A, B), control.ctrb(As, Bs),
                                lambda lam: np.hstack([As - lam * np.eye(n), Bs])),
            "observability": (control.obsv(A, C), control.obsv(As, Cs),
                              lambda lam: np.vstack([As - lam * np.eye(n), Cs])),
        }
    out: dict = {"n": n, "rtol": rtol, "spectral_radius": rho}
    for key, (M, Ms, pbh) in tests.items():
        pbh_min = min(_relative_min_sv(pbh(lam)) for lam in eig)
        r = out[key] = {**_kalman(M, rtol, ""), **_kalman(Ms, rtol, "scaled_")}
        r["rank_numpy_default"] = int(np.linalg.matrix_rank(M)) if np.all(np.isfinite(M)) \
            else None
        r.update(pbh_min_relative_sigma=float(pbh_min), pbh_full_rank=bool(pbh_min > rtol))
    return out


def _kalman(M: np.ndarray, rtol: float, prefix: str) -> dict:
    """Rank with a relative tolerance and the singular-value range (None if A^k overflowed)."""
    if not np.all(np.isfinite(M)):
        return {f"{prefix}rank_rtol": None, f"{prefix}sigma_max": None,
                f"{prefix}sigma_min": None}
    s = np.linalg.svd(M, compute_uv=False)
    return {f"{prefix}rank_rtol": int(np.sum(s > rtol * s[0])),
            f"{prefix}sigma_max": float(s[0]), f"{prefix}sigma_min": float(s[-1])}


def _relative_min_sv(M: np.ndarray) -> float:
    s = np.linalg.svd(M, compute_uv=False)
    return float(s[min(M.shape) - 1] / s[0])


def _theta4_plant(hand: HandModel, posture: str) -> pl.PlantModel:
    """Table 3.1's model: finger III's theta4 with its drive, the other joints fixed at 0;
    rigid coupling, reduced armature (§3.1, Eq. 3.6-3.7)."""
    return pl.build_plant(hand, ("III",), joints=("III_theta4",), posture=posture,
                          coupling="rigid", armature="reduced")


def table_3_1(hand: HandModel | None = None) -> dict:
    """Table 3.1 from our parameters beside the thesis's: the two roots (slow, fast) of the
    linearized second-order theta4 model of finger III, hand vertical and horizontal."""
    hand = hand or load_hand()
    ours = {}
    for key, posture in TABLE_3_1_POSTURES.items():
        eig = np.linalg.eigvals(linearize(_theta4_plant(hand, posture)).model.A)
        if np.max(np.abs(eig.imag)) > 1e-9 * np.max(np.abs(eig)):
            raise AssertionError(f"Table 3.1 roots are complex: {eig}")
        ours[key] = sorted(eig.real.tolist(), key=abs)
    return {"table_3_1": ours, "thesis_table_3_1": THESIS_TABLE_3_1}


def table_3_1_analysis(hand: HandModel | None = None) -> dict:
    """Why our Table 3.1 roots differ from the thesis's. The model is D s^2 + B s + K = 0 at
    the joint: D = M44 + eta^2 eps Dm (link + reflected motor inertia), B = beta + eta^2 eps
    (Bm + Km Kb/Ra) (friction + electrical damping), K = dG4/dtheta4 (gravity stiffness).
    fast ~ -B/D, slow ~ -K/B. For each posture: our D, B, K and estimates, and the values
    that would reproduce the thesis's roots (its B/D = -(r1 + r2), K/D = r1 r2)."""
    hand = hand or load_hand()
    result: dict = {}
    for key, posture in TABLE_3_1_POSTURES.items():
        plant = _theta4_plant(hand, posture)
        lin = linearize(plant)
        d = plant.drive
        k_refl = d.ratio * d.transmission  # eta^2 eps
        pm = plant.pin_model
        D = float(pin.crba(pm, pm.createData(), lin.q0)[0, 0])  # includes the armature
        B = float(joint_linear_terms(plant)[0][0])
        K = float(-lin.model.A[1, 0] * D)
        link_inertia = D - k_refl * d.inertia
        r1, r2 = THESIS_TABLE_3_1[key]
        bd, kd = -(r1 + r2), r1 * r2
        result[key] = {
            "inertia_joint": D, "link_inertia_joint": link_inertia, "motor_inertia": d.inertia,
            "reflected_motor_inertia_joint": k_refl * d.inertia,
            "damping_joint": B, "electrical_damping_joint": k_refl * d.electrical_damping,
            "gravity_stiffness_joint": K,
            "fast_estimate": -B / D, "slow_estimate": -K / B if B else 0.0,
            "thesis_B_over_D": bd, "ours_B_over_D": B / D,
            "thesis_inertia_for_our_damping": B / bd,
            "thesis_motor_inertia_for_our_damping": (B / bd - link_inertia) / k_refl,
            "thesis_damping_for_our_inertia": bd * D,
            "thesis_gravity_stiffness_for_our_inertia": kd * D,
            "thesis_gravity_stiffness_for_our_damping": kd * B / bd,
        }
    v, h = THESIS_TABLE_3_1["vertical"], THESIS_TABLE_3_1["horizontal"]
    ratio = (h[0] * h[1]) / (v[0] * v[1])  # the thesis's horizontal/vertical stiffness
    result["thesis_horizontal_stiffness_ratio"] = ratio
    result["thesis_horizontal_equivalent_tilt_deg"] = float(np.degrees(np.arcsin(ratio)))
    return result
