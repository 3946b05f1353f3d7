"""Cost of the plant: one fixed step per method, the offline BDF real-time factor, and
linearization (analytic vs finite differences).

Step rows: µs per call of f(x, u) and per fixed step (median, and the 99th percentile of
single calls timed one by one; each step starts from the same state, a 0.3 µs copy included),
for fingers III-V and the full hand, rigid and flexible coupling, reduced and full armature.
Baselines in plain numpy, same state layout and drive matrix W: "decoupled" replaces
Pinocchio's ABA by a per-joint constant inertia and gravity stiffness (the floor of the
Python/numpy overhead), and "closed form" is finger IV's three flexion joints with the
sympy-generated Lagrange terms (`brahma.model.lagrange_generated`) and a 3x3 solve.

    .venv/bin/python bench/bench_plant.py [--steps 4000]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np
import pinocchio as pin

from brahma.control.linearize import linearize
from brahma.experiments.integrators import test_signal
from brahma.model import lagrange as lg
from brahma.model import lagrange_generated as gen
from brahma.model import plant as pl
from brahma.model.params import load_hand
from brahma.sim.integrators import make_integrator
from brahma.sim.scenario import run_bdf

METHODS = ("semi_implicit_euler", "rk4", "zoh", "imex_midpoint")


class DecoupledBaseline:
    """The plant's drive part (W) with each joint a constant inertia m_j and gravity stiffness
    k_j (a = (tau - k q)/m, no coupling between joints): plain numpy, same ports and layout."""

    def __init__(self, model: pl.PlantModel) -> None:
        self.model = model
        self.n_states, self.n_inputs = model.n_states, model.n_inputs
        self.n_positions = model.layout.n_positions
        pm = model.pin_model
        data = pm.createData()
        q0 = np.zeros(pm.nq)
        self.m = np.diag(pin.crba(pm, data, q0)).copy()
        self.k = np.diag(pin.computeGeneralizedGravityDerivatives(pm, data, q0)).copy()
        self.xu = np.zeros(self.n_states + self.n_inputs)
        self.r = np.zeros(self.n_states + self.n_inputs)
        self.a = np.zeros(self.n_inputs)

    def derivatives(self, t, x, u, out=None):
        L, n = self.model.layout, self.n_states
        self.xu[:n] = x
        pl.applied_input(self.model, u, out=self.xu[n:])
        np.dot(self.model.W, self.xu, out=self.r)
        out = np.empty(n) if out is None else out
        out[:] = self.r[:n]
        np.multiply(self.k, x[L.q], out=self.a)
        np.subtract(self.r[n:], self.a, out=self.a)
        self.a /= self.m
        out[L.v] = self.a
        return out


class ClosedFormFinger:
    """Finger IV's theta4..theta6 (theta3 locked) with rigid, reduced drives: Eq. 3.3 from the
    generated Lagrange terms plus the reflected motor (Eq. 3.6-3.7), solved with numpy."""

    def __init__(self, hand) -> None:
        self.model = pl.build_plant(hand, "IV", joints=["IV_theta4", "IV_theta5", "IV_theta6"])
        self.fd = lg.finger_dynamics(hand, "IV")
        self.n_states, self.n_inputs, self.n_positions = 6, 3, 3
        self.arm = self.model.pin_model.armature.copy()
        self.xu = np.zeros(9)
        self.r = np.zeros(9)

    def derivatives(self, t, x, u, out=None):
        self.xu[:6] = x
        pl.applied_input(self.model, u, out=self.xu[6:])
        np.dot(self.model.W, self.xu, out=self.r)
        out = np.empty(6) if out is None else out
        out[:] = self.r[:6]
        q, v, p = x[:3], x[3:], self.fd.params
        D = gen.mass_matrix(q, p)
        D[np.diag_indices(3)] += self.arm
        out[3:] = np.linalg.solve(D, self.r[6:] - gen.coriolis_torque(q, v, p) - gen.gravity(q, p))
        return out


def timed(fn: Callable[[], object], n: int) -> tuple[float, float]:
    """(median, p99) in µs of n single calls, after a warm-up."""
    for _ in range(min(200, n)):
        fn()
    t = np.empty(n)
    clock = time.perf_counter_ns
    for i in range(n):
        t0 = clock()
        fn()
        t[i] = clock() - t0
    return float(np.median(t)) / 1e3, float(np.percentile(t, 99)) / 1e3


def step_rows(name: str, system, methods, steps: int) -> list[str]:
    rng = np.random.default_rng(0)
    x0 = rng.uniform(-0.2, 0.2, system.n_states)
    u = rng.uniform(-3, 3, system.n_inputs)
    out = np.zeros(system.n_states)
    cells = [name, str(system.n_states)]
    med, p99 = timed(lambda: system.derivatives(0.0, x0, u, out), steps)
    cells.append(f"{med:6.1f} / {p99:6.1f}")
    for m in METHODS:
        if m not in methods:
            cells.append("")
            continue
        integ = make_integrator(system, m, 1e-3)
        x = x0.copy()

        def one_step(integ=integ, x=x) -> None:  # from the same state each time: an
            np.copyto(x, x0)  # unstable method must not time overflowing arithmetic
            integ.step(0.0, x, u)

        med, p99 = timed(one_step, steps)
        cells.append(f"{med:6.1f} / {p99:6.1f}")
    return cells


def print_table(header: list[str], rows: list[list[str]]) -> None:
    widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(len(header))]
    for r in [header, ["-" * w for w in widths], *rows]:
        print("  ".join(str(c).ljust(w) for c, w in zip(r, widths, strict=True)))
    print()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=4000, help="timed calls per cell")
    args = parser.parse_args(argv)
    hand = load_hand()

    print(f"Plant step cost, µs per call: median / p99 of {args.steps} single calls "
          "(h = 1 ms; every method is one call)")
    rows = []
    for fingers, label in (("III,IV,V", "III-V"), ("all", "hand")):
        for coupling in pl.COUPLINGS:
            for armature in pl.ARMATURES:
                model = pl.build_plant(hand, fingers, coupling=coupling, armature=armature)
                rows.append(step_rows(f"{label} {coupling}/{armature}", pl.PlantSystem(model),
                                      METHODS, args.steps))
            base = DecoupledBaseline(pl.build_plant(hand, fingers, coupling=coupling))
            rows.append(step_rows(f"{label} {coupling}/reduced decoupled numpy", base,
                                  METHODS[:2], args.steps))
    finger = pl.build_plant(hand, "IV", joints=["IV_theta4", "IV_theta5", "IV_theta6"])
    rows.append(step_rows("IV flexion rigid/reduced Pinocchio", pl.PlantSystem(finger), METHODS,
                          args.steps))
    rows.append(step_rows("IV flexion rigid/reduced closed form", ClosedFormFinger(hand),
                          METHODS[:2], args.steps))
    print_table(["plant", "states", "f(x,u)", *METHODS], rows)

    print("Offline BDF (rtol 1e-8, atol 1e-10, analytic Jacobian), 1 s open-loop test signal of "
          "the integrator study")
    rows = []
    for fingers, label in (("III,IV,V", "III-V"), ("all", "hand")):
        for coupling in pl.COUPLINGS:
            for armature in pl.ARMATURES:
                s = pl.PlantSystem(pl.build_plant(hand, fingers, coupling=coupling,
                                                  armature=armature))
                t0 = time.perf_counter()
                tr = run_bdf(s, s.rest_state(), test_signal(s.n_inputs), 1.0,
                             np.arange(1001) * 1e-3)
                wall = time.perf_counter() - t0
                rows.append([f"{label} {coupling}/{armature}", str(s.n_states),
                             str(tr.stats["nfev"]), str(tr.stats["njev"]), f"{wall:.2f}",
                             f"{wall:.2f}x"])
    print_table(["plant", "states", "f evals", "jacobians", "wall (s)", "real-time factor"],
                rows)

    print("Linearization at rest (ms per call, median of 20)")
    rows = []
    for fingers, coupling, armature in (("III,IV,V", "rigid", "reduced"),
                                        ("all", "rigid", "reduced"),
                                        ("all", "flexible", "full")):
        p = pl.build_plant(hand, fingers, coupling=coupling, armature=armature)
        a = np.median([_ms(lambda p=p: linearize(p)) for _ in range(20)])
        f = np.median([_ms(lambda p=p: linearize(p, method="finite_difference"))
                       for _ in range(20)])
        rows.append([f"{fingers} {coupling}/{armature}", str(p.n_states), f"{a:.2f}",
                     f"{f:.2f}", f"{f / a:.1f}"])
    print_table(["plant", "states", "analytic (ms)", "finite diff. (ms)", "ratio"], rows)
    return 0


def _ms(fn: Callable[[], object]) -> float:
    t0 = time.perf_counter()
    fn()
    return (time.perf_counter() - t0) * 1e3


if __name__ == "__main__":
    raise SystemExit(main())
