"""Locking joints of the project's Pinocchio model (`build_plant(..., joints=...)`, which uses
`pinocchio.buildReducedModel`) for finger sets whose URDF order differs from the hand's: the
reordered model must list each frame after its parent joint (regression: "II,III" and the
whole hand raised "The index of the parent joint is not valid")."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from brahma.model.multibody import build_model
from brahma.model.params import JOINTS, load_hand
from brahma.model.plant import build_plant, resolve_fingers
from brahma.model.urdf import hand_urdf


@pytest.fixture(scope="module")
def hand():
    return load_hand()


@pytest.mark.parametrize("fingers", ["II,III", "I,II", "all", "III,IV,V"])
def test_locking_theta3_builds_the_flexion_model(hand, fingers: str) -> None:
    selected = resolve_fingers(fingers)
    flexion = [f"{f}_{j}" for f in selected for j in JOINTS[1:]]
    model = build_plant(hand, fingers, coupling="flexible", joints=flexion)  # no armature
    assert model.joint_names == tuple(flexion)
    # its mass matrix is the flexion block of the whole model's at theta3 = 0
    full = build_model(hand, selected)
    rng = np.random.default_rng(3)
    q = np.zeros(full.nq)
    keep = [full.getJointId(j) - 1 for j in flexion]
    q[keep] = rng.uniform(-1.0, 1.0, len(keep))
    M_full = pin.crba(full, full.createData(), q)
    pm = model.pin_model
    M = pin.crba(pm, pm.createData(), q[keep])
    np.testing.assert_allclose(np.triu(M), np.triu(M_full[np.ix_(keep, keep)]), rtol=0,
                               atol=1e-15 * np.max(np.abs(M_full)))


def test_frames_follow_their_parent_joints(hand) -> None:
    model = build_model(hand, resolve_fingers("all"))
    parents = [f.parentJoint for f in model.frames]
    assert parents == sorted(parents)
    parsed = pin.buildModelFromXML(hand_urdf(hand))
    assert sorted(f.name for f in model.frames) == sorted(f.name for f in parsed.frames)
