"""Cost of one finger's dynamics terms: the closed form (Appendix A) vs Pinocchio.

The closed form covers θ4..θ6 (θ3 locked); Pinocchio runs on the finger's 4-joint model from the
exported URDF (θ3 at rest, zero rate). Each row: µs per call, median of --repeat batches of
--number calls, states drawn at random beforehand. "raw" rows call the generated functions
without the wrappers' input checks.

    .venv/bin/python bench/bench_lagrange.py
"""

from __future__ import annotations

import argparse
import timeit
from collections.abc import Callable

import numpy as np
import pinocchio as pin

from brahma.model import lagrange as lg
from brahma.model import lagrange_generated as gen
from brahma.model.multibody import build_model
from brahma.model.params import load_hand


def per_call_us(fn: Callable[[], object], number: int, repeat: int) -> float:
    times = timeit.repeat(fn, number=number, repeat=repeat)
    return float(np.median(times)) / number * 1e6


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--number", type=int, default=20000, help="calls per batch")
    parser.add_argument("--repeat", type=int, default=7, help="batches")
    args = parser.parse_args(argv)

    hand = load_hand()
    closed = lg.finger_dynamics(hand, "IV")
    model = build_model(hand, ("IV",))
    data = model.createData()
    rng = np.random.default_rng(0)
    q3, dq3, ddq3 = rng.uniform(-1, 1, 3), rng.uniform(-2, 2, 3), rng.uniform(-10, 10, 3)
    tau3 = lg.inverse_dynamics(closed, q3, dq3, ddq3)
    q, v, a = (np.concatenate([[0.0], x]) for x in (q3, dq3, ddq3))
    tau = np.concatenate([[0.0], tau3])
    p = closed.params
    rows: list[tuple[str, Callable[[], object], str, Callable[[], object]]] = [
        ("D (mass matrix)", lambda: lg.mass_matrix(closed, q3),
         "crba", lambda: pin.crba(model, data, q)),
        ("C*dq (centripetal/Coriolis)", lambda: lg.coriolis_torque(closed, q3, dq3),
         "rnea(q, v, 0) - g", lambda: pin.rnea(model, data, q, v, 0 * v)
         - pin.computeGeneralizedGravity(model, data, q)),
        ("C matrix", lambda: lg.coriolis_matrix(closed, q3, dq3),
         "computeCoriolisMatrix", lambda: pin.computeCoriolisMatrix(model, data, q, v)),
        ("G (gravity)", lambda: lg.gravity_torque(closed, q3),
         "computeGeneralizedGravity", lambda: pin.computeGeneralizedGravity(model, data, q)),
        ("tau = D*ddq + C*dq + G + beta*dq", lambda: lg.inverse_dynamics(closed, q3, dq3, ddq3),
         "rnea", lambda: pin.rnea(model, data, q, v, a)),
        ("ddq = forward dynamics", lambda: lg.forward_dynamics(closed, q3, dq3, tau3),
         "aba", lambda: pin.aba(model, data, q, v, tau)),
        ("D raw", lambda: gen.mass_matrix(q3, p), "", None),
        ("C*dq raw", lambda: gen.coriolis_torque(q3, dq3, p), "", None),
        ("G raw", lambda: gen.gravity(q3, p), "", None),
    ]
    print(f"index finger, µs per call (median of {args.repeat} x {args.number})")
    print(f"{'closed form':34s} {'µs':>7s}   {'Pinocchio (4-DOF finger)':28s} {'µs':>7s}")
    for name, fn, pin_name, pin_fn in rows:
        ours = per_call_us(fn, args.number, args.repeat)
        theirs = f"{per_call_us(pin_fn, args.number, args.repeat):7.2f}" if pin_fn else ""
        print(f"{name:34s} {ours:7.2f}   {pin_name:28s} {theirs:>7s}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
