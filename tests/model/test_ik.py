"""Damped least-squares IK: convergence, joint limits, masks, failure reporting, multiple
solutions and warm-started trajectories."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from brahma.errors import BrahmaError
from brahma.model import ik
from brahma.model import kinematics as kin
from brahma.model.params import FINGERS, load_hand

HAND = load_hand()
INDEX = HAND.fingers["IV"]
PLANAR = [False, True, True, True]  # theta3 locked: the flexion plane


def _within(finger, q):
    lo, hi = ik.limits(finger)
    return bool(np.all(q >= lo) and np.all(q <= hi))


@pytest.mark.parametrize("f", FINGERS)
def test_reaches_poses_of_random_configurations(f):
    """Full 6-D pose targets taken from FK of random in-limit configurations."""
    finger = HAND.fingers[f]
    rng = np.random.default_rng(5)
    lo, hi = ik.limits(finger)
    converged = 0
    for _ in range(20):
        q_true = rng.uniform(lo, hi)
        p, R = kin.forward_kinematics(finger, q_true)
        r = ik.solve(finger, ik.Target(position=p, rotation=R), q_true + rng.normal(0, 0.2, 4))
        assert _within(finger, r.q)
        if r.converged:
            converged += 1
            p_r, R_r = kin.forward_kinematics(finger, r.q)
            assert np.linalg.norm(p_r - p) < 1e-9 and r.position_error < 1e-9
            assert np.linalg.norm(Rotation.from_matrix(R_r @ R.T).as_rotvec()) < 1e-9
            assert r.residual < ik.IKOptions().tolerance
        else:
            assert r.message and r.residual >= ik.IKOptions().tolerance
    assert converged >= 18  # near starts: the odd limit-bound local minimum at most


def test_position_only_target_with_mask():
    """Z masked out: X and Y are met, Z is whatever the solution gives."""
    p, _ = kin.forward_kinematics(INDEX, [0.2, 0.6, 0.5, 0.3])
    target = ik.Target(position=p + np.array([0.0, 0.0, 0.01]), weights=[1, 1, 0, 0, 0, 0])
    r = ik.solve(INDEX, target, np.zeros(4))
    assert r.converged
    p_r, _ = kin.forward_kinematics(INDEX, r.q)
    assert np.abs(p_r[:2] - p[:2]).max() < 1e-9
    assert r.position_error > 1e-4  # the unweighted error still reports the masked Z part


def test_inactive_joints_keep_their_start_value():
    q0 = np.array([0.1, 0.3, 0.4, 0.2])
    p, _ = kin.forward_kinematics(INDEX, [0.1, 0.8, 0.6, 0.5])
    r = ik.solve(INDEX, ik.Target(position=p, weights=[1, 1, 0, 0, 0, 0]), q0, active=PLANAR)
    assert r.converged and r.q[0] == q0[0]


def test_planar_orientation_is_the_flexion_angle():
    """theta3 locked: weighting the rotation about z0 alone fixes theta4+theta5+theta6, because
    the orientation error then lies along the flexion axis."""
    q_true = np.array([0.0, 0.5, 0.7, 0.4])
    p, R = kin.forward_kinematics(INDEX, q_true)
    target = ik.Target(position=p, rotation=R, weights=[1, 1, 0, 0, 0, 0.05])
    r = ik.solve(INDEX, target, [0.0, 0.2, 0.2, 0.2], active=PLANAR)
    assert r.converged
    assert np.allclose(r.q, q_true, atol=1e-8)  # unique in the limits (theta5 >= 0)
    assert r.orientation_error < 1e-9


def test_limits_are_respected_and_failure_is_reported():
    """A tip pose that needs theta5 beyond its upper limit: no convergence, q stays inside."""
    q_out = np.array([0.0, 0.2, 2.2, 0.3])  # theta5 upper limit is 1.75
    p, R = kin.forward_kinematics(INDEX, q_out)
    target = ik.Target(position=p, rotation=R)
    r = ik.solve(INDEX, target, [0.0, 0.2, 1.0, 0.3])
    assert not r.converged
    assert _within(INDEX, r.q)
    assert r.q[2] == pytest.approx(INDEX.joints[2].upper)  # pressed against the bound
    assert r.position_error > 1e-4
    with pytest.raises(ik.IKError, match="did not converge") as exc:
        ik.solve(INDEX, target, [0.0, 0.2, 1.0, 0.3], raise_on_failure=True)
    assert isinstance(exc.value, BrahmaError)
    assert np.array_equal(exc.value.result.q, r.q)


def test_unreachable_target_stalls_clearly():
    far = ik.Target(position=[0.5, 0.0, 0.0])  # 0.33 m beyond the straight finger
    r = ik.solve(INDEX, far, np.zeros(4))
    assert not r.converged
    assert "stalled" in r.message or "no convergence" in r.message
    assert r.iterations <= ik.IKOptions().max_iterations
    # the closest reachable point: the straight finger pointing at the target
    p, _ = kin.forward_kinematics(INDEX, r.q)
    L = np.linalg.norm(p - np.array([INDEX.aA, 0.0, INDEX.dA]))
    assert L == pytest.approx(sum(INDEX.lengths), rel=1e-6)
    assert r.position_error == pytest.approx(np.linalg.norm(far.position - p))


def test_max_iterations_is_reported():
    p, R = kin.forward_kinematics(INDEX, [0.1, 1.0, 1.0, 1.0])
    r = ik.solve(INDEX, ik.Target(p, R), np.zeros(4), options=ik.IKOptions(max_iterations=2))
    assert not r.converged and r.iterations == 2 and "2 iterations" in r.message


def test_results_stay_within_limits_for_random_targets():
    rng = np.random.default_rng(9)
    for f in FINGERS:
        finger = HAND.fingers[f]
        for _ in range(10):
            target = ik.Target(position=rng.normal([0.1, 0.0, 0.0], 0.08))
            r = ik.solve(finger, target, rng.uniform(*ik.limits(finger)))
            assert _within(finger, r.q)


def test_solve_many_finds_distinct_redundant_solutions():
    """Position only with 4 joints: a continuum of solutions; different seeds land apart."""
    p, _ = kin.forward_kinematics(INDEX, [0.1, 0.7, 0.8, 0.6])
    sols = ik.solve_many(INDEX, ik.Target(position=p), seeds=12, rng=1)
    assert len(sols) >= 3
    for i, a in enumerate(sols):
        assert a.converged and _within(INDEX, a.q)
        assert np.linalg.norm(kin.forward_kinematics(INDEX, a.q)[0] - p) < 1e-9
        for b in sols[i + 1:]:
            assert np.abs(a.q - b.q).max() > 1e-3


def test_solve_many_finds_both_elbow_branches():
    """Planar pose (x, y, flexion angle) with 3 joints has two solutions, theta5 of either sign;
    with theta5's limits widened to allow both, solve_many returns exactly those two."""
    wide = dataclasses.replace(INDEX.joints[2], lower=-1.75)
    finger = dataclasses.replace(INDEX, joints=(*INDEX.joints[:2], wide, INDEX.joints[3]))
    q_true = np.array([0.0, 0.3, 0.9, 0.1])  # its mirror (theta5 = -0.9) is inside the limits
    p, R = kin.forward_kinematics(finger, q_true)
    target = ik.Target(position=p, rotation=R, weights=[1, 1, 0, 0, 0, 0.05])
    sols = ik.solve_many(finger, target, np.zeros(4), seeds=24, rng=2, active=PLANAR)
    assert len(sols) == 2
    t5 = sorted(s.q[2] for s in sols)
    assert t5[0] == pytest.approx(-0.9, abs=1e-8) and t5[1] == pytest.approx(0.9, abs=1e-8)
    for s in sols:
        assert np.linalg.norm(kin.forward_kinematics(finger, s.q)[0] - p) < 1e-9
    # the index's own limits (theta5 >= 0) leave only one
    only = ik.solve_many(INDEX, target, np.zeros(4), seeds=24, rng=2, active=PLANAR)
    assert len(only) == 1 and np.allclose(only[0].q, q_true, atol=1e-8)


def test_trajectory_warm_starts_from_the_previous_sample():
    s = np.linspace(0, 1, 51)
    qs = np.array([0.0, 0.2, 0.3, 0.1]) + np.outer(s, [0.0, 0.6, 0.5, 0.4])
    targets = [ik.Target(*kin.forward_kinematics(INDEX, q)) for q in qs]
    traj = ik.solve_trajectory(INDEX, targets, qs[0])
    assert traj.q.shape == (51, 4) and traj.converged.all()
    p, _ = kin.forward_kinematics(INDEX, traj.q)
    assert np.abs(p - kin.forward_kinematics(INDEX, qs)[0]).max() < 1e-10
    assert np.abs(traj.q - qs).max() < 1e-6  # residual / smallest singular value of J
    cold = [ik.solve(INDEX, t, np.zeros(4)).iterations for t in targets[1:]]
    assert traj.iterations[1:].sum() < sum(cold)
    assert traj.iterations[0] == 0  # the start already is the first target


def test_bad_targets_are_rejected():
    with pytest.raises(ValueError, match="position, a rotation or both"):
        ik.Target()
    with pytest.raises(ValueError, match="3 finite numbers"):
        ik.Target(position=[0.0, 1.0])
    with pytest.raises(ValueError, match="rotation matrix"):
        ik.Target(rotation=2 * np.eye(3))
    with pytest.raises(ValueError, match="no target"):
        ik.Target(position=[0, 0, 0], weights=[1, 1, 1, 1, 0, 0])
    with pytest.raises(ValueError, match="all zero"):
        ik.Target(position=[0, 0, 0], weights=np.zeros(6))
    with pytest.raises(ValueError, match="4 entries"):
        ik.solve(INDEX, ik.Target(position=[0.1, 0, 0]), np.zeros(3))
