"""The whole-finger closed form (theta3..theta6 free, `lagrange_derivation.derive_chain`) against
Pinocchio on the project's URDF model: D against CRBA, C dq + G against RNEA at zero
acceleration, G against the generalized gravity (Eq. 3.3, A4-A6).

Relative errors per state: ||ours - pinocchio|| / ||pinocchio|| (Frobenius for D).
Bound 1e-12; measured (5 fingers x 400 states, two postures): D <= 8.1e-16,
C dq + G <= 1.1e-14, G <= 1.1e-14 (C dq alone, relative to its own norm, <= 3.0e-13: it is a
sum of terms that partly cancel, and is small where the rates are).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from brahma.model import lagrange as lg
from brahma.model import lagrange_generated as gen
from brahma.model.lagrange_derivation import CHAIN_PARAM_NAMES, chain_params
from brahma.model.multibody import build_model
from brahma.model.params import FINGERS, load_hand

TOL = 1e-12


@pytest.fixture(scope="module")
def hand():
    return load_hand()


def rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def mass_matrix(model: pin.Model, data: pin.Data, q: np.ndarray) -> np.ndarray:
    M = pin.crba(model, data, q)
    return np.triu(M) + np.triu(M, 1).T  # CRBA fills the upper triangle


def worst_errors(hand, posture: str, n: int, seed: int) -> dict[str, float]:
    """The whole hand at n random states (any angles, rates up to 8 rad/s): each finger's
    4x4 block against the closed form of that finger."""
    model = build_model(hand, None, posture)
    data = model.createData()
    params = {f: chain_params(hand, f, posture) for f in FINGERS}
    rng = np.random.default_rng(seed)
    worst = dict.fromkeys(("D", "Cv+G", "G", "off-finger D"), 0.0)
    for _ in range(n):
        q = rng.uniform(-np.pi, np.pi, model.nq)
        v = rng.uniform(-8.0, 8.0, model.nv)
        M = mass_matrix(model, data, q)
        bias = pin.rnea(model, data, q, v, np.zeros(model.nv))  # C v + G
        grav = pin.computeGeneralizedGravity(model, data, q)
        for k, f in enumerate(FINGERS):
            b = slice(4 * k, 4 * k + 4)
            p = params[f]
            worst["D"] = max(worst["D"], rel(gen.chain_mass_matrix(q[b], p), M[b, b]))
            ours = gen.chain_coriolis_torque(q[b], v[b], p) + gen.chain_gravity(q[b], p)
            worst["Cv+G"] = max(worst["Cv+G"], rel(ours, bias[b]))
            worst["G"] = max(worst["G"], rel(gen.chain_gravity(q[b], p), grav[b]))
        off = M.copy()
        for k in range(len(FINGERS)):
            off[4 * k:4 * k + 4, 4 * k:4 * k + 4] = 0.0
        worst["off-finger D"] = max(worst["off-finger D"], float(np.max(np.abs(off))))
    return worst


def test_joint_order_is_the_chain_order(hand):
    model = build_model(hand, None)
    assert list(model.names[1:]) == hand.joint_names  # finger-major, theta3..theta6
    assert len(chain_params(hand, "IV")) == len(CHAIN_PARAM_NAMES)


@pytest.mark.parametrize(("posture", "seed"), [("vertical", 21), ("horizontal", 22)])
def test_every_finger_matches_pinocchio(hand, posture, seed):
    worst = worst_errors(hand, posture, 400, seed)
    assert worst.pop("off-finger D") == 0.0  # the palm is fixed: fingers do not couple
    assert max(worst.values()) <= TOL, worst


def test_the_comparison_sees_a_wrong_abduction_inertia(hand):
    # Iyy of the index's proximal link enters only through theta3's row (D[0, 0]):
    # changing it by 1 % must break the agreement, or the test could not see it
    model = build_model(hand, ("IV",))
    data = model.createData()
    p = list(chain_params(hand, "IV"))
    p[CHAIN_PARAM_NAMES.index("Iyy4")] *= 1.01
    q = np.array([0.3, 0.5, -0.4, 0.7])
    assert rel(gen.chain_mass_matrix(q, p), mass_matrix(model, data, q)) > 1e3 * TOL


def test_locked_theta3_reduces_to_the_planar_form(hand):
    # with theta3 = 0 and no theta3 rate, the flexion rows are the planar model of Appendix A
    rng = np.random.default_rng(23)
    for f in FINGERS:
        planar = lg.finger_dynamics(hand, f, 0.0)
        p = chain_params(hand, f)
        for _ in range(50):
            qf, vf = rng.uniform(-np.pi, np.pi, 3), rng.uniform(-8.0, 8.0, 3)
            q, v = np.r_[0.0, qf], np.r_[0.0, vf]
            assert rel(gen.chain_mass_matrix(q, p)[1:, 1:], lg.mass_matrix(planar, qf)) <= TOL
            cg = gen.chain_coriolis_torque(q, v, p)[1:] + gen.chain_gravity(q, p)[1:]
            ref = lg.coriolis_torque(planar, qf, vf) + lg.gravity_torque(planar, qf)
            assert rel(cg, ref) <= TOL
