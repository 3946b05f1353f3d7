"""Bench of the control layer: design time for the 36-state augmented hand, controller step cost.

Run: .venv/bin/python bench/bench_control.py   (prints a table; no assertions)
The plant is thesis-shaped: 12 motor-driven joints with inertia coupling, 24 states, 12 inputs.
"""

from __future__ import annotations

import time

import numpy as np

from brahma.control.appendix_c import AppendixCServo
from brahma.control.augmented import augment
from brahma.control.eigenstructure import assign_eigenstructure
from brahma.control.eigsets import parse_eigenvalues
from brahma.control.lqr import design_lqr
from brahma.control.servo import ServoController


def hand_plant(seed: int = 7) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    j = 12
    k, d, b = rng.uniform(0.5, 10, j), rng.uniform(80, 100, j), rng.uniform(300, 600, j)
    R = rng.normal(size=(j, j))
    Mi = np.linalg.inv(np.eye(j) + 0.05 * R @ R.T)
    A = np.block([[np.zeros((j, j)), np.eye(j)], [-Mi @ np.diag(k), -Mi @ np.diag(d)]])
    B = np.vstack([np.zeros((j, j)), Mi @ np.diag(b)])
    return A, B, np.hstack([np.eye(j), np.zeros((j, j))])


def timeit(fn, repeat: int) -> tuple[float, float, float]:
    """(median, 99th percentile, max) seconds per call over `repeat` calls, after a warm-up."""
    fn()
    times = np.empty(repeat)
    for i in range(repeat):
        t0 = time.perf_counter()
        fn()
        times[i] = time.perf_counter() - t0
    return float(np.median(times)), float(np.percentile(times, 99)), float(np.max(times))


def main() -> None:
    A, B, E = hand_plant()
    aug = augment(A, B, E)
    rows: list[tuple[str, float, float, float, str]] = []

    def add(name: str, fn, repeat: int, unit: str, note: str = "") -> None:
        scale = {"ms": 1e3, "us": 1e6}[unit]
        rows.append((name, *(v * scale for v in timeit(fn, repeat)), f"{unit}  {note}"))

    for name, text in [("eig nominal {-40,-50,-60}x12", "nominal"),
                       ("eig set3 {-60,-70,-80}x12", "set3"),
                       ("eig 6 complex pairs + 24 real", "-40+10jx6,-50x12,-60x4,-70x4,-80x4"),
                       ("eig 36 distinct real", ",".join(str(-20 - 2 * i) for i in range(36)))]:
        lam = parse_eigenvalues(text)
        d = assign_eigenstructure(aug.A, aug.B, lam)
        add(f"design: {name}", lambda lam=lam: assign_eigenstructure(aug.A, aug.B, lam), 10,
            "ms", f"cond(V)={d.cond_V:.2g}")
    q = np.concatenate([np.full(12, 1e2), np.full(12, 1e-2), np.full(12, 1e5)])
    add("design: lqr (slycot)", lambda: design_lqr(aug.A, aug.B, q, 1.0), 10, "ms")

    K = assign_eigenstructure(aug.A, aug.B, parse_eigenvalues("nominal")).K
    x, z = np.full(24, 0.01), np.zeros(12)
    dz, u = np.empty(12), np.empty(12)
    big = np.full(12, 50.0)  # with z = 0 this saturates: the anti-windup branches do their work
    n_calls = 20000
    for aw in ("none", "conditional", "back_calculation"):
        c = ServoController(K, E, anti_windup=aw)
        w = c.create_state()
        add(f"servo derivative dz/dt, anti_windup={aw}",
            lambda c=c, w=w: c.derivative(x, big, z, dz, w), n_calls, "us")
    add("servo output u", lambda: c.output(x, z, out=u), n_calls, "us")
    for integ in ("forward_euler", "trapezoidal"):
        for aw in ("none", "conditional", "back_calculation"):
            c = ServoController(K, E, Ts=0.004, integrator=integ, anti_windup=aw)
            s = c.create_state()
            add(f"servo step {integ}, {aw} (saturated)", lambda c=c, s=s: c.step(s, x, big),
                n_calls, "us")
    servo = AppendixCServo()
    st = servo.create_state()
    add("Appendix C servo step", lambda: servo.step(st, 0.1, 1.0), n_calls, "us")

    width = max(len(r[0]) for r in rows)
    print(f"{'case':<{width}}  {'median':>9}  {'p99':>9}  {'max':>9}  unit")
    for name, med, p99, worst, unit in rows:
        print(f"{name:<{width}}  {med:9.3f}  {p99:9.3f}  {worst:9.3f}  {unit}")


if __name__ == "__main__":
    main()
