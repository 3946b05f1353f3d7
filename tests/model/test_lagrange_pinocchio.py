"""The closed form against Pinocchio on the same model (the exported URDF): CRBA, RNEA, gravity.

θ3 is locked by giving it zero rate and acceleration; the other fingers' joints likewise.
Relative errors are per state: ‖ours − pinocchio‖ / ‖pinocchio‖ (Frobenius for D).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from brahma.model import lagrange as lg
from brahma.model.multibody import build_model
from brahma.model.params import FINGERS, load_hand

TOL = 1e-9


@pytest.fixture(scope="module")
def hand():
    return load_hand()


def rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def compare(hand, fingers: tuple[str, ...], finger: str, posture: str, n: int,
            seed: int) -> dict[str, float]:
    """Worst relative errors of D, C θ̇, G and the full inverse dynamics over n random states."""
    model = build_model(hand, fingers, posture)
    data = model.createData()
    first = 4 * fingers.index(finger)  # theta3 of `finger`; theta4..6 follow
    flex = slice(first + 1, first + 4)
    rng = np.random.default_rng(seed)
    f = hand.fingers[finger]
    worst = dict.fromkeys(("D", "Cv", "G", "rnea"), 0.0)
    for _ in range(n):
        q = rng.uniform(model.lowerPositionLimit, model.upperPositionLimit)
        theta3 = q[first]
        flexion = rng.uniform(-1.0, 1.0, 3) * np.pi  # any angles, not only inside the limits
        q[flex] = flexion
        v = np.zeros(model.nv)
        a = np.zeros(model.nv)
        v[flex] = rng.uniform(0.2, 5.0, 3) * rng.choice((-1, 1), 3)
        a[flex] = rng.uniform(-50.0, 50.0, 3)
        closed = lg.finger_dynamics(hand, finger, theta3=theta3, posture=posture)
        D = pin.crba(model, data, q)[flex, flex]
        g = pin.computeGeneralizedGravity(model, data, q)[flex]
        cv = pin.rnea(model, data, q, v, np.zeros(model.nv))[flex] - g
        tau = pin.rnea(model, data, q, v, a)[flex]
        qf, vf, af = q[flex], v[flex], a[flex]
        worst["D"] = max(worst["D"], rel(lg.mass_matrix(closed, qf), D))
        worst["Cv"] = max(worst["Cv"], rel(lg.coriolis_matrix(closed, qf, vf) @ vf, cv))
        worst["G"] = max(worst["G"], rel(lg.gravity_torque(closed, qf), g))
        rigid = lg.inverse_dynamics(closed, qf, vf, af) - closed.damping * vf
        worst["rnea"] = max(worst["rnea"], rel(rigid, tau))
    assert f.joints[1].name == model.names[first + 2]  # joint 0 is the universe
    return worst


@pytest.mark.parametrize("posture", ["vertical", "horizontal"])
def test_index_finger_matches_pinocchio_at_1000_states(hand, posture):
    worst = compare(hand, ("IV",), "IV", posture, 1000, seed=11)
    assert max(worst.values()) <= TOL, worst


@pytest.mark.parametrize("finger", FINGERS)
def test_every_finger_matches_pinocchio(hand, finger):
    worst = compare(hand, (finger,), finger, "vertical", 200, seed=12)
    assert max(worst.values()) <= TOL, worst


def test_index_block_of_the_whole_hand_matches(hand):
    # the whole hand, the other fingers locked at random postures: their joints do not couple
    worst = compare(hand, FINGERS, "IV", "horizontal", 100, seed=13)
    assert max(worst.values()) <= TOL, worst


def test_thumb_in_a_tilted_gravity_matches(hand):
    worst = compare(hand, ("V",), "V", "horizontal", 200, seed=14)
    assert max(worst.values()) <= TOL, worst
