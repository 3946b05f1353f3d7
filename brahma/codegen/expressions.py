"""The closed-form finger terms of Appendix A as C functions, printed by sympy's C99 printer:
the planar flexion model (theta3 locked, 3 joints) or the whole chain (theta3..theta6).

The common subexpressions are found as `brahma.model.lagrange_derivation` finds them for its
Python file (same `sp.cse` call, same order of the parameter tuple), so each C function does the
same floating-point operations, in the same order, as its Python twin in
`brahma.model.lagrange_generated` (which is what makes a 0 ulp comparison possible).
"""

from __future__ import annotations

from functools import lru_cache

import sympy as sp
from sympy.printing.c import C99CodePrinter

from brahma.model.lagrange_derivation import (
    ChainDerivation,
    Derivation,
    derive,
    derive_chain,
)


@lru_cache(maxsize=1)
def derivation() -> Derivation:
    """The symbolic planar model (about 2 s of sympy, done once per process)."""
    return derive()


@lru_cache(maxsize=1)
def chain_derivation() -> ChainDerivation:
    """The symbolic model of theta3..theta6 (about 10 s of sympy, once per process)."""
    return derive_chain()


def _function(name: str, exprs: list[sp.Expr], with_dq: bool,
              d: Derivation | ChainDerivation) -> str:
    """void name(q, [dq,] p, out): out[i] = exprs[i]."""
    printer = C99CodePrinter()
    subs, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("x"), optimizations="basic")
    used = set().union(*(e.free_symbols for e in reduced), *(e.free_symbols for _, e in subs))
    groups = [("p", list(d.p.values())), ("q", d.q)] + ([("dq", d.dq)] if with_dq else [])
    lines = []
    for group, syms in groups:
        lines += [f"    const double {s} = {group}[{i}];" for i, s in enumerate(syms) if s in used]
    lines += [f"    const double {s} = {printer.doprint(e)};" for s, e in subs]
    lines += [f"    out[{i}] = {printer.doprint(e)};" for i, e in enumerate(reduced)]
    args = "const double *q, " + ("const double *dq, " if with_dq else "") + "const double *p"
    return f"void {name}({args}, double *out)\n{{\n" + "\n".join(lines) + "\n}\n"


FUNCTIONS = ("finger_mass_matrix", "finger_coriolis_torque", "finger_gravity")


def finger_prototypes(prefix: str) -> str:
    """The declarations of `finger_functions(prefix)`."""
    q, qd, p, o = "const double *q", "const double *dq", "const double *p", "double *out"
    return "\n".join([f"void {prefix}_finger_mass_matrix({q}, {p}, {o});",
                      f"void {prefix}_finger_coriolis_torque({q}, {qd}, {p}, {o});",
                      f"void {prefix}_finger_gravity({q}, {p}, {o});"])


@lru_cache(maxsize=8)
def finger_functions(prefix: str, chain: bool = False) -> str:
    """C of D(q) (Eq. A4, row-major), C(q, dq) dq (Eq. A3/A5) and G(q) (Eq. A6) of one finger:
    3x3 over theta4..6 with p in `PARAM_NAMES` order, or (`chain`) 4x4 over theta3..6 with p
    in `CHAIN_PARAM_NAMES` order (both of `brahma.model.lagrange_derivation`)."""
    if chain:
        d: Derivation | ChainDerivation = chain_derivation()
        cdq = list(d.Cv)  # as lagrange_derivation writes chain_coriolis_torque
    else:
        d = derivation()
        cdq = list(sp.expand(d.C * sp.Matrix(d.dq)))  # as lagrange_derivation writes it
    n = len(d.q)
    return "\n".join([
        f"/* D(q), Eq. A4 (row-major {n}x{n}) */",
        _function(f"{prefix}_finger_mass_matrix", list(d.D), False, d),
        "/* C(q, dq) dq, Eq. A3/A5/A8 */",
        _function(f"{prefix}_finger_coriolis_torque", cdq, True, d),
        "/* G(q), Eq. A6 */",
        _function(f"{prefix}_finger_gravity", list(d.G), False, d),
    ])
