"""`brahma linearize`: the linear plant model of a set of fingers with their drives, to a .npz."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from brahma.errors import ConfigError, UsageError
from brahma.model.choices import ARMATURES, COUPLINGS

if TYPE_CHECKING:
    import numpy as np

_DESCRIPTION = """\
Linearize the nonlinear plant (Pinocchio rigid-body model + DC-motor drives) at rest at the joint
angles --q0, with the voltages u0 that hold gravity there (Eq. 4.1-4.2; analytic derivatives).

Writes --out (.npz): A, B, C, D, state_names, input_names, output_names, E (the format of
`brahma.control.linear_model`, read by `brahma design`), plus the operating point x0, u0, q0.
Outputs are the joint angles then the joint rates; E selects the joint angles."""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("linearize", help="linear plant model (A, B, C, D) to a .npz",
                       description=_DESCRIPTION,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--fingers", default="III,IV,V",
                   help="comma list of fingers I..V, or 'all' (default: III,IV,V as in §4)")
    p.add_argument("--out", required=True, type=Path, help="output .npz")
    p.add_argument("--coupling", default="rigid", help=f"{' | '.join(COUPLINGS)} (default rigid)")
    p.add_argument("--armature", default="reduced",
                   help=f"{' | '.join(ARMATURES)} (default reduced)")
    p.add_argument("--posture", default=None,
                   help="gravity posture of the hand parameter file (default: its default)")
    p.add_argument("--q0", default="0",
                   help="joint angles (rad): one value for all joints or a comma list")
    p.add_argument("--params", type=Path, default=None, help="hand parameter file (TOML)")
    p.set_defaults(func=run)


def _q0(text: str) -> np.ndarray:
    import numpy as np

    try:
        return np.array([float(v) for v in text.split(",")])
    except ValueError:
        raise UsageError(f"--q0: expected a number or a comma list of numbers, "
                         f"got {text!r}") from None


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from brahma.control.linear_model import save_linear_model
    from brahma.control.linearize import linearize, rank_report
    from brahma.model.params import load_hand
    from brahma.model.plant import build_plant

    q0 = _q0(args.q0)
    try:
        hand = load_hand(args.params)
        plant = build_plant(hand, args.fingers, coupling=args.coupling, armature=args.armature,
                            posture=args.posture)
        if q0.size not in (1, plant.n_inputs):
            raise UsageError(f"--q0: expected 1 or {plant.n_inputs} values "
                             f"({', '.join(plant.joint_names)}), got {q0.size}")
        lin = linearize(plant, q0[0] if q0.size == 1 else q0)
    except ConfigError as exc:
        raise UsageError(str(exc)) from None
    out = args.out if args.out.suffix == ".npz" else args.out.with_name(args.out.name + ".npz")
    save_linear_model(out, lin.model)
    with np.load(out) as z:  # add the operating point to the standard file
        arrays = {k: z[k] for k in z.files}
    np.savez(out, **arrays, x0=lin.x0, u0=lin.u0, q0=lin.q0)
    m = lin.model
    report = rank_report(m)
    eig = np.linalg.eigvals(m.A)
    print(f"plant: fingers {','.join(plant.fingers)}, {plant.coupling} coupling, "
          f"{plant.armature} armature, posture {plant.posture}")
    print(f"n={m.n} states, m={m.m} inputs, p={m.p} outputs; eigenvalues: real parts "
          f"{eig.real.min():.4g} .. {eig.real.max():.4g} rad/s")
    for key in ("controllability", "observability"):
        r = report[key]
        print(f"{key}: PBH {'full rank' if r['pbh_full_rank'] else 'RANK DEFICIENT'} (min rel. "
              f"sigma {r['pbh_min_relative_sigma']:.3g}); scaled Kalman rank "
              f"{r['scaled_rank_rtol']}/{m.n}; unscaled Kalman rank {r['rank_numpy_default']} "
              f"(numpy default tolerance; badly scaled; None = overflow)")
    print(f"wrote {out}")
    return 0
