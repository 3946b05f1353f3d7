"""Kinematics timing: this project's FK + Jacobian (and J̇θ̇) for the five fingers vs Pinocchio on
the same URDF, and the IK of experiment K2 (per sample and total).

Run: .venv/bin/python bench/bench_kinematics.py [--repeat N]
Prints the median over repeats of the mean time per call (µs). Not a test: numbers depend on the
machine and its load.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np
import pinocchio as pin

from brahma.experiments import kinematics as k_exp
from brahma.model import ik
from brahma.model import kinematics as kin
from brahma.model.multibody import build_model
from brahma.model.params import FINGERS, load_hand


def _time_us(fn: Callable[[], object], number: int, repeat: int) -> float:
    runs = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        runs.append((time.perf_counter() - t0) / number * 1e6)
    return float(np.median(runs))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    hand = load_hand()
    fingers = [hand.fingers[f] for f in FINGERS]
    rng = np.random.default_rng(0)
    model = build_model(hand)
    data = model.createData()
    q = rng.uniform(model.lowerPositionLimit, model.upperPositionLimit)
    qd = rng.normal(size=model.nv)
    qs = [q[4 * i:4 * i + 4] for i in range(5)]
    qds = [qd[4 * i:4 * i + 4] for i in range(5)]
    tips = [model.getFrameId(f"{f}_tip") for f in FINGERS]
    batch = rng.uniform(model.lowerPositionLimit, model.upperPositionLimit, size=(1000, 20))
    batches = [batch[:, 4 * i:4 * i + 4] for i in range(5)]

    def ours_fk_jac():
        for f, qi in zip(fingers, qs, strict=True):
            fr = kin.frames(f, qi)
            kin.frames_jacobian(fr)

    def ours_fk_jac_jdot():
        for f, qi, qdi in zip(fingers, qs, qds, strict=True):
            fr = kin.frames(f, qi)
            kin.frames_jacobian(fr)
            kin.frames_jacobian_dot_qdot(fr, qdi)

    def ours_batch():
        for f, qi in zip(fingers, batches, strict=True):
            kin.frames_jacobian(kin.frames(f, qi))

    def pin_fk_jac():
        pin.computeJointJacobians(model, data, q)  # includes forwardKinematics
        pin.updateFramePlacements(model, data)
        for fid in tips:
            pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)

    def pin_fk_jac_jdot():
        pin.forwardKinematics(model, data, q, qd, np.zeros(model.nv))
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        for fid in tips:
            pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
            pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED)

    rows = [
        ("FK + Jacobian, 5 fingers, one configuration", _time_us(ours_fk_jac, 200, args.repeat),
         _time_us(pin_fk_jac, 2000, args.repeat)),
        ("FK + Jacobian + J̇θ̇, 5 fingers", _time_us(ours_fk_jac_jdot, 100, args.repeat),
         _time_us(pin_fk_jac_jdot, 2000, args.repeat)),
        ("FK + Jacobian, 5 fingers, per configuration of a 1000 batch",
         _time_us(ours_batch, 3, args.repeat) / 1000, float("nan")),
    ]
    print(f"{'kinematics (µs per call)':<62} {'brahma':>10} {'pinocchio':>10}")
    for name, ours, theirs in rows:
        print(f"{name:<62} {ours:>10.1f} {theirs:>10.1f}")

    finger = hand.fingers[k_exp.FINGER]
    _, _, q0 = k_exp.k2_start(finger)
    _, _, targets = k_exp.k2_targets(finger, q0)
    totals, traj = [], None
    for _ in range(max(1, args.repeat // 2)):
        t0 = time.perf_counter()
        traj = ik.solve_trajectory(finger, targets, q0, active=k_exp.PLANAR)
        totals.append(time.perf_counter() - t0)
    total = float(np.median(totals))
    n = len(targets)
    print(f"\nK2 IK, {n} samples (warm-started): total {total * 1e3:.1f} ms, "
          f"{total / n * 1e6:.0f} µs per sample, {traj.iterations.mean():.2f} iterations "
          f"per sample, {total / traj.iterations.sum() * 1e6:.0f} µs per iteration; "
          f"converged at all samples: {bool(traj.converged.all())}")


if __name__ == "__main__":
    main()
