"""Generated C against Python: one plant step and one servo sample, µs per call.

Plant rows: the loop's step (imex_midpoint, one substep of 1 ms, `PlantNode.step`) in Python
(Pinocchio's ABA inside) and in the generated C (closed form of Appendix A, called through
cffi: the call itself, ~0.9 µs timed here for a C function that only sets a flag, is
included), and one `pinocchio.aba` call on the same model.
Two plants per finger set: every joint free (theta3..theta6, the rigs' plant, the chain form
of the closed form): finger IV (4 joints), fingers III-V (12, the classical rig) and the
whole hand (20); and the flexion joints only (theta3 locked, `flexion_plant`): IV (3), III-V
(9), the hand (15). Servo rows:
`ServoNode.step` against the generated servo, 12 joints (the thesis's design).

    .venv/bin/python bench/bench_codegen.py [--steps 4000]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pinocchio as pin

from brahma.blocks.plant_node import PlantNode
from brahma.blocks.servo_node import ServoNode
from brahma.codegen.build import load
from brahma.codegen.plant_c import plant_unit
from brahma.codegen.plant_spec import flexion_plant, plant_spec
from brahma.codegen.runtime import Model
from brahma.codegen.servo_c import servo_params, servo_spec, servo_unit
from brahma.control.design import design_gain
from brahma.model import plant as pl
from brahma.model.params import load_hand

H = 1e-3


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


def cell(med_p99: tuple[float, float]) -> str:
    return f"{med_p99[0]:6.1f} / {med_p99[1]:6.1f}"


def aba_cell(model: pl.PlantModel, steps: int) -> tuple[float, float]:
    pm = model.pin_model
    data = pm.createData()
    rng = np.random.default_rng(1)
    q, v, tau = (rng.uniform(-0.3, 0.3, pm.nv) for _ in range(3))
    return timed(lambda: pin.aba(pm, data, q, v, tau), steps)


def plant_row(label: str, model: pl.PlantModel, steps: int, cache: Path) -> list[str]:
    node = PlantNode(model, H)
    st = node.create_state()
    u = np.linspace(-3.0, 3.0, model.n_inputs)
    py = timed(lambda: node.step(st, 0.0, u), steps)
    spec, params = plant_spec(model, H, node.method, node.substeps)
    c = Model(load(plant_unit(spec, params), cache), params)
    c["in_volts"][:] = u
    step, m = c.lib.brahma_plant_step, c.m
    cc = timed(lambda: step(m), steps)
    return [label, str(model.n_inputs), str(model.n_states), cell(py), cell(cc),
            f"{py[0] / cc[0]:5.0f}x", cell(aba_cell(model, steps))]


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
    with tempfile.TemporaryDirectory(prefix="bench-codegen-") as tmp:
        cache = Path(tmp)
        print(f"Plant step, µs per call: median / p99 of {args.steps} single calls "
              "(imex_midpoint, h = 1 ms, reduced armature)")
        rows = []
        sets = (("IV", "IV"), ("III,IV,V", "III-V"), ("all", "hand"))
        for fingers, label in sets:
            for coupling in ("rigid", "flexible"):
                model = pl.build_plant(hand, fingers, coupling=coupling)
                rows.append(plant_row(f"{label} all joints {coupling}", model, args.steps,
                                      cache))
        for fingers, label in sets:
            for coupling in ("rigid", "flexible"):
                model = flexion_plant(hand, fingers, coupling=coupling)
                rows.append(plant_row(f"{label} flexion {coupling}", model, args.steps, cache))
        print_table(["plant", "joints", "states", "Python step", "C step (cffi)", "speed-up",
                     "pinocchio.aba"], rows)

        print("Servo sample, µs per call: median / p99 (forward Euler, no anti-windup)")
        design = design_gain(hand, "III,IV,V")
        node = ServoNode(design.K, design.E, PlantNode(
            pl.build_plant(hand, "III,IV,V"), H).encoder, 4e-3)
        st = node.create_state()
        counts = np.arange(node.m, dtype=np.int64) * 10
        ref = np.full(node.m, 0.1)
        py = timed(lambda: node.step(st, counts, ref), args.steps)
        params = servo_params(node)
        c = Model(load(servo_unit(servo_spec(node), params), cache), params)
        c["in_counts"][:] = counts
        c["in_theta_ref"][:] = ref
        step, m = c.lib.brahma_servo_step, c.m
        cc = timed(lambda: step(m), args.steps)
        print_table(["servo", "joints", "Python step", "C step (cffi)", "speed-up"],
                    [["III-V nominal design", str(node.m), cell(py), cell(cc),
                      f"{py[0] / cc[0]:5.0f}x"]])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
