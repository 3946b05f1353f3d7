"""`brahma design`: a servo gain K for a linear model file (eigenstructure assignment or LQR)."""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from brahma.control.choices import THESIS_EIGENVALUE_SETS
from brahma.errors import UsageError

if TYPE_CHECKING:
    import numpy as np

_DESCRIPTION = """\
Design the gain K of the servo u = K1 x + K2 z = K [x; z] (Eq. 4.5-4.7) for the plant in a
linear model file (.npz with A, B, C, D, state_names, input_names, output_names and optional E;
without E the first m outputs are the tracked angles, E = C[:m]).

--method eig (default): eigenstructure assignment (Eq. 4.12-4.15) of the n+m eigenvalues in
--eigs, comma-separated entries VALUE[xCOUNT]:
  -40x12            -40 twelve times
  -10+5j            the conjugate pair -10 +/- 5j (a complex entry stands for its pair;
                    do not list the conjugate too)
  -10+5jx2          that pair twice (four eigenvalues)
  or a thesis set name: {sets}.
A list that starts with '-' is taken as a value (--eigs "-40x12,-50x12,-60x12");
--eigs=... works too.

--method lqr: LQR with --q and --r weights (scalar, or diagonal entries in the same
VALUE[xCOUNT] syntax, e.g. --q=100x24,1e4x12), K = -K_lqr.

Writes --out (.npz): A_aug, B_aug, Br_aug, E, K, eigs_requested (empty for lqr),
eigs_achieved (eig(A_aug + B_aug K), in the order of eigs_requested for eig), method.
An impossible request exits with code 2 and names the problem."""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("design", help="design a servo gain K (eigenstructure or LQR)",
                       description=_DESCRIPTION.format(sets=", ".join(THESIS_EIGENVALUE_SETS)),
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    # argparse takes "-40x12,..." for an option; let any "-<digit>" word be a value (this
    # parser has no options that look like negative numbers)
    p._negative_number_matcher = re.compile(r"^-\.?\d")
    p.add_argument("--model", required=True, type=Path, help="linear model .npz")
    p.add_argument("--out", required=True, type=Path, help="output .npz for K")
    p.add_argument("--method", choices=("eig", "lqr"), default="eig")
    p.add_argument("--eigs", help="closed-loop eigenvalues (method eig), see above")
    p.add_argument("--q", default="1", help="LQR state weight (default 1: Q = I)")
    p.add_argument("--r", default="1", help="LQR input weight (default 1: R = I)")
    p.add_argument("--cond-max", type=float, default=1e12,
                   help="largest accepted condition number of V (method eig)")
    p.set_defaults(func=run)


def _weights(text: str, name: str) -> np.ndarray:
    from brahma.control.eigsets import parse_weights

    try:
        w = parse_weights(text)
    except ValueError as exc:
        raise UsageError(f"--{name}: {exc}") from None
    return w[0] if w.size == 1 else w


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from brahma.control.augmented import augment_model, closed_loop
    from brahma.control.eigenstructure import match_eigenvalues
    from brahma.control.eigsets import parse_eigenvalues
    from brahma.control.linear_model import load_linear_model
    from brahma.control.lqr import design_lqr
    from brahma.control.servo_design import servo_gain

    if args.method == "eig" and not args.eigs:
        raise UsageError("--method eig needs --eigs (e.g. --eigs=-40x12,-50x12,-60x12)")
    if args.method == "lqr" and args.eigs:
        raise UsageError("--eigs is for --method eig; --method lqr takes --q and --r")
    model = load_linear_model(args.model)
    if args.method == "eig":
        try:
            requested = parse_eigenvalues(args.eigs)
        except ValueError as exc:
            raise UsageError(f"--eigs: {exc}") from None
        aug, design = servo_gain(model, requested, cond_max=args.cond_max)
        K, requested = design.K, np.asarray(design.eigenvalues)
        achieved = match_eigenvalues(requested, np.linalg.eigvals(closed_loop(aug, K)))
        note = f"cond(V) = {design.cond_V:.3g}, residual = {design.residual:.2g}, "
        note += f"max |achieved - requested| = {np.max(np.abs(achieved - requested)):.2g}"
    else:
        aug = augment_model(model)
        design = design_lqr(aug.A, aug.B, _weights(args.q, "q"), _weights(args.r, "r"))
        K, requested = design.K, np.zeros(0, dtype=complex)
        achieved = np.sort_complex(np.linalg.eigvals(closed_loop(aug, K)))
        note = f"slowest closed-loop eigenvalue real part {np.max(achieved.real):.4g}"
    np.savez(args.out, A_aug=aug.A, B_aug=aug.B, Br_aug=aug.Br, E=aug.E, K=K,
             eigs_requested=requested, eigs_achieved=achieved, method=np.array(args.method))
    print(f"brahma design: {args.method}, n = {aug.n}, m = {aug.m}, N = {aug.N}; {note}; "
          f"wrote {args.out}", file=sys.stderr)
    return 0
