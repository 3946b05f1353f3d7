"""The exported URDF: names, limits, masses, and the Pinocchio model in the hand's joint order."""

import numpy as np
import pinocchio as pin
import pytest

from brahma.errors import ConfigError
from brahma.model.multibody import build_model
from brahma.model.params import load_hand
from brahma.model.urdf import hand_urdf, select_fingers


@pytest.fixture(scope="module")
def hand():
    return load_hand()


def test_urdf_loads_in_pinocchio_with_20_named_revolute_joints(hand):
    model = pin.buildModelFromXML(hand_urdf(hand))
    names = sorted(model.names[1:])
    assert names == sorted(hand.joint_names)
    assert model.nq == model.nv == 20
    total = sum(link.mass for f in hand.fingers.values() for link in f.links)
    assert pin.computeTotalMass(model) == pytest.approx(total, rel=1e-12)


def test_build_model_orders_joints_like_the_hand(hand):
    model = build_model(hand)
    assert list(model.names[1:]) == hand.joint_names
    for j in hand.fingers["V"].joints:
        jid = model.getJointId(j.name)
        assert model.lowerPositionLimit[jid - 1] == j.lower
        assert model.upperPositionLimit[jid - 1] == j.upper
        assert model.damping[jid - 1] == j.damping


def test_reordered_model_matches_the_parsed_one(hand):
    """Reordering is a permutation: same dynamics and tip placements at random states."""
    model, raw = build_model(hand), pin.buildModelFromXML(hand_urdf(hand))
    raw.gravity = model.gravity
    perm = [raw.getJointId(n) - 1 for n in hand.joint_names]
    d, dr = model.createData(), raw.createData()
    rng = np.random.default_rng(1)
    for _ in range(20):
        q, v, a = (rng.uniform(-1, 1, 20) for _ in range(3))
        qr, vr, ar = np.empty(20), np.empty(20), np.empty(20)
        qr[perm], vr[perm], ar[perm] = q, v, a
        np.testing.assert_allclose(pin.rnea(model, d, q, v, a), pin.rnea(raw, dr, qr, vr, ar)[perm],
                                   rtol=1e-12, atol=1e-15)
        pin.framesForwardKinematics(model, d, q)
        pin.framesForwardKinematics(raw, dr, qr)
        for f in ("I_tip", "III_tip", "V_tip"):
            np.testing.assert_allclose(d.oMf[model.getFrameId(f)].homogeneous,
                                       dr.oMf[raw.getFrameId(f)].homogeneous, atol=1e-15)


def test_link_inertia_in_the_model_is_the_parameter_file(hand):
    model = build_model(hand, ["IV"])
    link = hand.fingers["IV"].links[2]
    inertia = model.inertias[model.getJointId("IV_theta5")]
    assert inertia.mass == link.mass
    np.testing.assert_allclose(inertia.lever, link.com)
    np.testing.assert_allclose(inertia.inertia, link.inertia, rtol=1e-12)


def test_zero_posture_tip_is_on_the_finger_axis(hand):
    """At q = 0 the index tip lies at aA + aB + aC + aD along the rotated x3 (Eq. 2.5-2.8)."""
    f = hand.fingers["IV"]
    model = build_model(hand, ["IV"])
    data = model.createData()
    pin.framesForwardKinematics(model, data, np.zeros(model.nq))
    L = sum(f.lengths)
    expected = np.array([f.aA + L * np.cos(f.phi_m), 0.0, f.dA - L * np.sin(f.phi_m)])
    np.testing.assert_allclose(data.oMf[model.getFrameId("IV_tip")].translation, expected,
                               atol=1e-15)


def test_gravity_follows_the_posture(hand):
    assert build_model(hand, ["I"]).gravity.linear == pytest.approx([hand.gravity, 0, 0])
    assert build_model(hand, ["I"], "horizontal").gravity.linear == pytest.approx(
        [0, -hand.gravity, 0])


def test_finger_subsets(hand):
    assert select_fingers(["v", "III", "iv"]) == ("III", "IV", "V")
    for bad in (["VI"], [], ["I", "I"]):
        with pytest.raises(ConfigError, match="fingers"):
            select_fingers(bad)
    model = build_model(hand, ["III", "IV", "V"])
    assert model.nq == 12 and model.names[1] == "III_theta3"
