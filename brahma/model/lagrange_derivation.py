"""Symbolic derivation of one finger's planar flexion dynamics (thesis §3, Appendix A) and the
generator of its closed form, `brahma/model/lagrange_generated.py`.

Regenerate with ``python -m brahma.model.lagrange_derivation`` (a test checks that the
committed file matches what this module writes).

The model: theta4, theta5, theta6 rotate the proximal, middle and distal links about parallel
axes (z3 = z4 = z5 = z6, Eq. 2.2-2.4), theta3 and the palm are fixed, so the motion is planar in
the x3-y3 plane of frame 3 (3' for the thumb). Each link i has mass m_i, centre of mass
(cx_i, cy_i) in its own frame and moment of inertia Izz_i about the axis through its centre of
mass parallel to z; gravity enters through its in-plane components (gx, gy) in frame 3.
The out-of-plane parts (COM z, Ixx, Iyy and the products Ixz, Iyz) do not enter the flexion
dynamics: with every angular velocity along z they only load the locked theta3 axis.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

GENERATED = Path(__file__).with_name("lagrange_generated.py")

# Order of the flat parameter tuple `p` of the generated functions.
PARAM_NAMES = ("m4", "m5", "m6", "aB", "aC", "cx4", "cy4", "cx5", "cy5", "cx6", "cy6",
               "Izz4", "Izz5", "Izz6", "gx", "gy")


@dataclass(frozen=True)
class Derivation:
    """The symbolic results: generalized coordinates, parameters and the terms of Eq. 3.3."""

    q: tuple[sp.Symbol, ...]
    dq: tuple[sp.Symbol, ...]
    ddq: tuple[sp.Symbol, ...]
    p: dict[str, sp.Symbol]
    com: tuple[sp.Matrix, ...]  # centre of mass of links 4..6 in frame 3
    K: sp.Expr  # kinetic energy
    P: sp.Expr  # potential energy, zero when every centre of mass is at the MCP joint level
    D: sp.Matrix  # inertia matrix, Eq. A4
    C: sp.Matrix  # Coriolis/centripetal matrix from Christoffel symbols, Eq. A5/A8
    G: sp.Matrix  # gravity vector, Eq. A6
    Ddot: sp.Matrix  # dD/dt

    def lagrange_residual(self) -> sp.Matrix:
        """d/dt dL/d(dq) - dL/dq - (D ddq + C dq + G), Eq. 3.1 vs Eq. 3.3: zero when consistent."""
        L = self.K - self.P  # Eq. 3.2
        n = len(self.q)
        res = []
        for k in range(n):
            dL_ddq = sp.diff(L, self.dq[k])
            ddt = sum(sp.diff(dL_ddq, self.q[i]) * self.dq[i]
                      + sp.diff(dL_ddq, self.dq[i]) * self.ddq[i] for i in range(n))
            res.append(ddt - sp.diff(L, self.q[k]))
        lhs = self.D * sp.Matrix(self.ddq) + self.C * sp.Matrix(self.dq) + self.G
        return sp.Matrix(res) - lhs


def _rot(a: sp.Expr) -> sp.Matrix:
    return sp.Matrix([[sp.cos(a), -sp.sin(a)], [sp.sin(a), sp.cos(a)]])


# A planar vector as a sum of terms R(angle_l) v_l: a list of (l, v_l) with l the link index.
_Chain = list[tuple[int, sp.Matrix]]


def _dot(u: _Chain, w: _Chain, angles: tuple[sp.Expr, ...]) -> sp.Expr:
    """u . w using R(a)' R(b) = R(b - a), so that only relative joint angles appear."""
    return sp.expand(sum((vl.T * _rot(angles[m] - angles[l]) * wm)[0]
                         for l, vl in u for m, wm in w))


def derive() -> Derivation:
    """Lagrangian L = K - P (Eq. 3.2) of the planar three-link chain, and D, C, G of Eq. 3.3."""
    q = sp.symbols("q4 q5 q6", real=True)
    dq = sp.symbols("dq4 dq5 dq6", real=True)
    ddq = sp.symbols("ddq4 ddq5 ddq6", real=True)
    p = {name: sp.Symbol(name, real=True) for name in PARAM_NAMES}
    n = len(q)
    masses = (p["m4"], p["m5"], p["m6"])
    izz = (p["Izz4"], p["Izz5"], p["Izz6"])
    lengths = (sp.Matrix([p["aB"], 0]), sp.Matrix([p["aC"], 0]))
    coms = tuple(sp.Matrix([p[f"cx{i + 4}"], p[f"cy{i + 4}"]]) for i in range(n))
    # Link frames in frame 3 (Eq. 2.2-2.4): absolute angles of links 4, 5, 6.
    angles = (q[0], q[0] + q[1], q[0] + q[1] + q[2])

    def arm(k: int, i: int) -> _Chain:
        """From joint k's axis to link i's centre of mass (k <= i)."""
        return [(l, lengths[l]) for l in range(k, i)] + [(i, coms[i])]

    # D_kj = sum_i m_i (dr_i/dq_k . dr_i/dq_j) + Izz_i: with dr_i/dq_k = z x arm(k, i) the dot
    # product of the Jacobian columns is arm(k, i) . arm(j, i) (Eq. A4 for revolute joints;
    # Izz_i + m_i |c_i|^2 is the parallel-axis inertia about joint i).
    D = sp.zeros(n, n)
    for k in range(n):
        for j in range(k, n):
            D[k, j] = D[j, k] = sum(masses[i] * _dot(arm(k, i), arm(j, i), angles) + izz[i]
                                    for i in range(j, n))
    # Christoffel symbols of the first kind: C_kj = sum_i c_ijk dq_i (Eq. A5, A8).
    C = sp.zeros(n, n)
    for k in range(n):
        for j in range(n):
            C[k, j] = sp.expand(sum(
                (sp.diff(D[k, j], q[i]) + sp.diff(D[k, i], q[j]) - sp.diff(D[i, j], q[k]))
                * dq[i] for i in range(n)) / 2)
    com = []
    origin = sp.zeros(2, 1)
    for i in range(n):
        com.append(origin + _rot(angles[i]) * coms[i])
        if i < n - 1:
            origin = origin + _rot(angles[i]) * lengths[i]
    g = sp.Matrix([p["gx"], p["gy"]])
    P = sp.expand(-sum(masses[i] * (g.T * com[i])[0] for i in range(n)))
    G = sp.Matrix([sp.expand(sp.diff(P, qk)) for qk in q])
    Ddot = sp.zeros(n, n)
    for a in range(n):
        for b in range(n):
            Ddot[a, b] = sp.expand(sum(sp.diff(D[a, b], q[i]) * dq[i] for i in range(n)))
    dqv = sp.Matrix(dq)
    K = sp.expand((dqv.T * D * dqv)[0] / 2)
    return Derivation(q=q, dq=dq, ddq=ddq, p=p, com=tuple(com), K=K, P=P, D=D, C=C, G=G,
                      Ddot=Ddot)


# --- code generation -----------------------------------------------------------------------

_HEADER = '''"""GENERATED FILE, do not edit. Closed-form planar flexion dynamics of one finger
(thesis Appendix A, Eq. A4-A6, A9), written by `brahma.model.lagrange_derivation`.
Regenerate with: python -m brahma.model.lagrange_derivation

q = (theta4, theta5, theta6), dq their rates; p the flat parameter tuple
{params}
(SI units; COM and Izz in each link's frame, gravity components in frame 3).
Use the wrappers in `brahma.model.lagrange`.
"""
# ruff: noqa: E501

from math import cos, sin

import numpy as np
'''


class _Printer(PythonCodePrinter):
    """Plain-Python printer: `sin`/`cos` imported from math, no module prefix."""

    def _print_Function(self, expr: sp.Function) -> str:
        name = type(expr).__name__
        if name in ("sin", "cos"):
            return f"{name}({self._print(expr.args[0])})"
        return super()._print_Function(expr)

    _print_sin = _print_Function
    _print_cos = _print_Function


def _function(name: str, doc: str, args: str, exprs: list[sp.Expr], shape: tuple[int, ...],
              d: Derivation) -> str:
    printer = _Printer()
    subs, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("x"), optimizations="basic")
    lines = [f"def {name}({args}):", f'    """{doc}"""']
    used = set().union(*(e.free_symbols for e in reduced),
                       *(e.free_symbols for _, e in subs))
    inputs = [("p", [d.p[n] for n in PARAM_NAMES]), ("q", d.q), ("dq", d.dq)]
    for group, syms in inputs:
        lines += [f"    {s} = {group}[{i}]" for i, s in enumerate(syms) if s in used]
    for sym, e in subs:
        lines.append(f"    {sym} = {printer.doprint(e)}")
    body = [printer.doprint(e) for e in reduced]
    if shape == ():
        lines.append(f"    return {body[0]}")
    elif len(shape) == 1:
        lines.append(f"    return np.array([{', '.join(body)}])")
    else:
        rows = [", ".join(body[r * shape[1]:(r + 1) * shape[1]]) for r in range(shape[0])]
        lines.append("    return np.array([")
        lines += [f"        [{row}]," for row in rows]
        lines.append("    ])")
    return "\n".join(lines) + "\n"


def generate_source(d: Derivation | None = None) -> str:
    """The text of `lagrange_generated.py`."""
    d = d or derive()
    params = ", ".join(PARAM_NAMES)
    out = [_HEADER.format(params=f"({params})")]
    mat = lambda m: list(m)  # noqa: E731 (row-major)
    blocks = [
        ("mass_matrix", "D(q), Eq. A4.", "q, p", mat(d.D), (3, 3)),
        ("coriolis_matrix", "C(q, dq) from Christoffel symbols, Eq. A5/A8.", "q, dq, p",
         mat(d.C), (3, 3)),
        ("coriolis_torque", "C(q, dq) dq: centripetal and Coriolis torques, Eq. A3.", "q, dq, p",
         list(sp.expand(d.C * sp.Matrix(d.dq))), (3,)),
        ("gravity", "G(q), Eq. A6.", "q, p", list(d.G), (3,)),
        ("mass_matrix_dot", "dD/dt along (q, dq).", "q, dq, p", mat(d.Ddot), (3, 3)),
        ("kinetic_energy", "K = dq' D dq / 2.", "q, dq, p", [d.K], ()),
        ("potential_energy", "P = -sum m_i g . r_i (zero at the MCP joint level).", "q, p",
         [d.P], ()),
    ]
    for name, doc, args, exprs, shape in blocks:
        out.append("\n\n" + _function(name, doc, args, exprs, shape, d))
    return "".join(out)


def main(argv: list[str] | None = None) -> int:
    path = Path(argv[0]) if argv else GENERATED
    path.write_text(generate_source())
    print(f"wrote {path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
