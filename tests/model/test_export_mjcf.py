"""The MJCF export loads in MuJoCo with the hand's tree, joints, limits, inertias and tips."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from brahma.errors import ConfigError
from brahma.model import kinematics as kin
from brahma.model.mjcf import hand_mjcf
from brahma.model.params import FINGERS, LINKS, load_hand

HAND = load_hand()


@pytest.fixture(scope="module")
def model():
    return mujoco.MjModel.from_xml_string(hand_mjcf(HAND))


def test_joints_names_ranges_and_damping(model):
    assert model.njnt == 20 and model.nq == 20
    names = [model.joint(i).name for i in range(model.njnt)]
    assert names == HAND.joint_names
    for f in FINGERS:
        for j in HAND.fingers[f].joints:
            jm = model.joint(j.name)
            assert jm.type[0] == mujoco.mjtJoint.mjJNT_HINGE
            assert bool(model.jnt_limited[jm.id])
            assert np.allclose(model.jnt_range[jm.id], [j.lower, j.upper], rtol=0, atol=1e-15)
            assert model.dof_damping[model.jnt_dofadr[jm.id]] == pytest.approx(j.damping)


def test_tree_masses_and_inertias(model):
    assert model.body("palm").parentid[0] == 0  # welded to the world
    for f in FINGERS:
        parent = "palm"
        for k, link in enumerate(HAND.fingers[f].links):
            b = model.body(f"{f}_{LINKS[k]}")
            assert model.body(int(b.parentid[0])).name == parent
            assert b.mass[0] == pytest.approx(link.mass, rel=1e-12)
            assert np.allclose(b.ipos, link.com, atol=1e-15)
            # MuJoCo stores principal moments and the principal frame
            assert np.allclose(np.sort(b.inertia), np.linalg.eigvalsh(link.inertia),
                               rtol=1e-9, atol=0)
            parent = b.name


def test_tip_sites_follow_the_kinematics(model):
    data = mujoco.MjData(model)
    rng = np.random.default_rng(4)
    lo, hi = model.jnt_range[:, 0], model.jnt_range[:, 1]
    for _ in range(50):
        data.qpos[:] = rng.uniform(lo, hi)
        mujoco.mj_kinematics(model, data)
        for i, f in enumerate(FINGERS):
            p, R = kin.forward_kinematics(HAND.fingers[f], data.qpos[4 * i:4 * i + 4])
            site = model.site(f"{f}_tip").id
            assert np.abs(data.site_xpos[site] - p).max() < 1e-12
            assert np.abs(data.site_xmat[site].reshape(3, 3) - R).max() < 1e-12


def test_gravity_follows_the_posture():
    for posture in ("vertical", "horizontal"):
        m = mujoco.MjModel.from_xml_string(hand_mjcf(HAND, posture=posture))
        assert np.allclose(m.opt.gravity, HAND.gravity_vector(posture), atol=1e-15)


def test_finger_subset():
    m = mujoco.MjModel.from_xml_string(hand_mjcf(HAND, ("V", "iii")))
    assert [m.joint(i).name for i in range(m.njnt)] == [
        f"{f}_theta{k}" for f in ("III", "V") for k in range(3, 7)]
    assert m.nsite == 2
    with pytest.raises(ConfigError, match="subset"):
        hand_mjcf(HAND, ("IV", "VI"))
