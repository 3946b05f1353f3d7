"""Forward kinematics, Jacobian and J̇θ̇ (Eq. 2.1-2.23) against closed forms, Pinocchio on the
exported URDF, and finite differences."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

from brahma.model import kinematics as kin
from brahma.model.multibody import build_model
from brahma.model.params import FINGERS, LINKS, load_hand

N = 1000
HAND = load_hand()


def _limits(finger):
    return (np.array([j.lower for j in finger.joints]), np.array([j.upper for j in finger.joints]))


@pytest.fixture(scope="module")
def samples():
    """N random hand configurations within limits and random joint rates / accelerations, with
    Pinocchio's tip placement, frame placements, Jacobian and classical accelerations."""
    model = build_model(HAND)
    data = model.createData()
    rng = np.random.default_rng(7)
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    q = rng.uniform(lo, hi, size=(N, model.nq))
    qd = rng.normal(size=(N, model.nv))
    qdd = rng.normal(size=(N, model.nv))
    tip = {f: model.getFrameId(f"{f}_tip") for f in FINGERS}
    links = {(f, k): model.getFrameId(f"{f}_{LINKS[k]}") for f in FINGERS for k in range(4)}
    out = {"q": q, "qd": qd, "qdd": qdd, "M": {f: [] for f in FINGERS},
           "links": {key: [] for key in links}, "J": {f: [] for f in FINGERS},
           "a0": {f: [] for f in FINGERS}, "a": {f: [] for f in FINGERS}}
    for n in range(N):
        pin.forwardKinematics(model, data, q[n], qd[n], np.zeros(model.nv))
        pin.updateFramePlacements(model, data)
        pin.computeJointJacobians(model, data, q[n])
        for f in FINGERS:
            out["M"][f].append(data.oMf[tip[f]].homogeneous.copy())
            out["J"][f].append(pin.getFrameJacobian(model, data, tip[f],
                                                    pin.LOCAL_WORLD_ALIGNED).copy())
            out["a0"][f].append(pin.getFrameClassicalAcceleration(
                model, data, tip[f], pin.LOCAL_WORLD_ALIGNED).vector.copy())
        for key, fid in links.items():
            out["links"][key].append(data.oMf[fid].homogeneous.copy())
        pin.forwardKinematics(model, data, q[n], qd[n], qdd[n])
        pin.updateFramePlacements(model, data)
        for f in FINGERS:
            out["a"][f].append(pin.getFrameClassicalAcceleration(
                model, data, tip[f], pin.LOCAL_WORLD_ALIGNED).vector.copy())
    for part in ("M", "J", "a0", "a", "links"):
        out[part] = {k: np.array(v) for k, v in out[part].items()}
    return out


def _cols(f: str) -> slice:
    i = FINGERS.index(f) * 4
    return slice(i, i + 4)


@pytest.mark.parametrize("f", FINGERS)
def test_fk_matches_pinocchio(samples, f):
    fr = kin.frames(HAND.fingers[f], samples["q"][:, _cols(f)])
    M = samples["M"][f]
    assert np.abs(fr.tip - M[:, :3, 3]).max() < 1e-10
    assert np.abs(fr.rotation - M[:, :3, :3]).max() < 1e-10
    # intermediate frames: link k of the URDF is the thesis's frame 3, 4, 5, 6
    for k, name in enumerate(("3", "4", "5", "6")):
        assert np.abs(fr[name] - samples["links"][(f, k)]).max() < 1e-10, name


@pytest.mark.parametrize("f", FINGERS)
def test_jacobian_matches_pinocchio(samples, f):
    J = kin.jacobian(HAND.fingers[f], samples["q"][:, _cols(f)])
    assert J.shape == (N, 6, 4)
    assert np.abs(J - samples["J"][f][:, :, _cols(f)]).max() < 1e-10
    # the other fingers' joints do not move this tip
    others = np.delete(samples["J"][f], np.arange(20)[_cols(f)], axis=2)
    assert np.abs(others).max() == 0.0


@pytest.mark.parametrize("f", FINGERS)
def test_jdot_qdot_matches_pinocchio(samples, f):
    finger, c = HAND.fingers[f], _cols(f)
    jd = kin.jacobian_dot_qdot(finger, samples["q"][:, c], samples["qd"][:, c])
    assert np.abs(jd - samples["a0"][f]).max() < 1e-10
    acc = kin.tip_acceleration(finger, samples["q"][:, c], samples["qd"][:, c],
                             samples["qdd"][:, c])
    assert np.abs(acc - samples["a"][f]).max() < 1e-10


def _closed_form_tip(finger, q):
    """Eq. 2.8 multiplied out by hand for one configuration."""
    aB, aC, aD = finger.lengths
    t4, t45, t456 = q[1], q[1] + q[2], q[1] + q[2] + q[3]
    planar = np.array([aB * np.cos(t4) + aC * np.cos(t45) + aD * np.cos(t456),
                       aB * np.sin(t4) + aC * np.sin(t45) + aD * np.sin(t456), 0.0])
    phi = q[0] + finger.phi_m
    Ry = np.array([[np.cos(phi), 0, np.sin(phi)], [0, 1, 0], [-np.sin(phi), 0, np.cos(phi)]])
    c, s = np.cos(finger.phi_p), np.sin(finger.phi_p)
    Rx = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    return np.array([finger.aA, 0.0, finger.dA]) + Ry @ Rx @ planar


@pytest.mark.parametrize("f", FINGERS)
def test_fk_matches_closed_form(f):
    finger = HAND.fingers[f]
    rng = np.random.default_rng(1)
    for q in rng.uniform(*_limits(finger), size=(20, 4)):
        p, R = kin.forward_kinematics(finger, q)
        assert np.allclose(p, _closed_form_tip(finger, q), atol=1e-14, rtol=0)
        assert np.allclose(R @ R.T, np.eye(3), atol=1e-14)


def test_straight_index_finger_points_along_its_metacarpal():
    f = HAND.fingers["IV"]
    p, _ = kin.forward_kinematics(f, np.zeros(4))
    L = sum(f.lengths)
    expected = [f.aA + L * np.cos(f.phi_m), 0.0, f.dA - L * np.sin(f.phi_m)]
    assert np.allclose(p, expected, atol=1e-15)
    # positive flexion turns x towards +y (Eq. 2.4): the tip moves towards +y
    p_flexed, _ = kin.forward_kinematics(f, [0, 0.1, 0, 0])
    assert p_flexed[1] > 0


def test_wrist_rotates_the_whole_finger():
    f = HAND.fingers["V"]
    q = np.array([0.2, 0.3, 0.4, 0.5])
    t1, t2 = 0.3, -0.4
    p0, R0 = kin.forward_kinematics(f, q)
    p, R = kin.forward_kinematics(f, q, theta1=t1, theta2=t2)
    W = Rotation.from_euler("YZ", [t1, t2]).as_matrix()  # intrinsic: Rot_y(t1) @ Rot_z(t2)
    assert np.allclose(p, W @ p0, atol=1e-15)
    assert np.allclose(R, W @ R0, atol=1e-15)


def test_batched_equals_looped():
    f = HAND.fingers["II"]
    rng = np.random.default_rng(3)
    q = rng.uniform(*_limits(f), size=(3, 5, 4))
    t1 = rng.normal(size=(3, 5))
    fr = kin.frames(f, q, theta1=t1, theta2=0.1)
    J = kin.jacobian(f, q, theta1=t1, theta2=0.1, wrist=True)
    for i in range(3):
        for j in range(5):
            one = kin.frames(f, q[i, j], theta1=t1[i, j], theta2=0.1)
            assert np.array_equal(one.T, fr.T[i, j])
            assert np.allclose(kin.jacobian(f, q[i, j], t1[i, j], 0.1, wrist=True), J[i, j],
                               atol=1e-16)


def _fd_jacobian(finger, q6, h=1e-6):
    """Central differences of the tip position and of the orientation over theta1..theta6."""
    J = np.zeros((6, 6))
    for k in range(6):
        dq = np.zeros(6)
        dq[k] = h
        p1, R1 = kin.forward_kinematics(finger, q6[2:] + dq[2:], q6[0] + dq[0], q6[1] + dq[1])
        p0, R0 = kin.forward_kinematics(finger, q6[2:] - dq[2:], q6[0] - dq[0], q6[1] - dq[1])
        J[:3, k] = (p1 - p0) / (2 * h)
        J[3:, k] = Rotation.from_matrix(R1 @ R0.T).as_rotvec() / (2 * h)
    return J


@pytest.mark.parametrize("f", FINGERS)
def test_jacobian_matches_finite_differences(f):
    finger = HAND.fingers[f]
    rng = np.random.default_rng(11)
    lo, hi = _limits(finger)
    for _ in range(10):
        q6 = np.concatenate([rng.uniform(-0.5, 0.5, 2), rng.uniform(lo, hi)])
        J = kin.jacobian(finger, q6[2:], q6[0], q6[1], wrist=True)
        assert J.shape == (6, 6)
        assert np.abs(J - _fd_jacobian(finger, q6)).max() < 1e-8
        assert np.array_equal(J[:, 2:], kin.jacobian(finger, q6[2:], q6[0], q6[1]))


@pytest.mark.parametrize("f", FINGERS)
def test_jdot_qdot_matches_finite_differences(f):
    finger = HAND.fingers[f]
    rng = np.random.default_rng(12)
    h = 1e-6
    for _ in range(10):
        q = rng.uniform(*_limits(finger))
        qd = rng.normal(size=4)
        t1 = rng.uniform(-0.5, 0.5)
        fd = (kin.jacobian(finger, q + h * qd, t1) - kin.jacobian(finger, q - h * qd, t1)) @ qd
        assert np.abs(kin.jacobian_dot_qdot(finger, q, qd, t1) - fd / (2 * h)).max() < 1e-7


def test_zero_rates_give_zero_jdot_qdot():
    f = HAND.fingers["IV"]
    assert np.array_equal(kin.jacobian_dot_qdot(f, [0.1, 0.2, 0.3, 0.4], np.zeros(4)), np.zeros(6))


def test_bad_shapes_are_rejected():
    f = HAND.fingers["IV"]
    with pytest.raises(ValueError, match=r"\(\.\.\., 4\)"):
        kin.frames(f, np.zeros(3))
    with pytest.raises(ValueError, match=r"\(\.\.\., 4\)"):
        kin.jacobian_dot_qdot(f, np.zeros(4), np.zeros(6))
    with pytest.raises(KeyError, match="unknown frame"):
        kin.frames(f, np.zeros(4))["7"]
