"""Symbolic derivation of one finger's dynamics (thesis §3, Appendix A) and the generator of its
closed form, `brahma/model/lagrange_generated.py`: the planar flexion model (`derive`, theta3
locked) and the whole finger chain theta3..theta6 (`derive_chain`).

Regenerate with ``python -m brahma.model.lagrange_derivation`` (a test checks that the
committed file matches what this module writes).

The model: theta4, theta5, theta6 rotate the proximal, middle and distal links about parallel
axes (z3 = z4 = z5 = z6, Eq. 2.2-2.4), theta3 and the palm are fixed, so the motion is planar in
the x3-y3 plane of frame 3 (3' for the thumb). Each link i has mass m_i, centre of mass
(cx_i, cy_i) in its own frame and moment of inertia Izz_i about the axis through its centre of
mass parallel to z; gravity enters through its in-plane components (gx, gy) in frame 3.
The out-of-plane parts (COM z, Ixx, Iyy and the products Ixz, Iyz) do not enter the flexion
dynamics: with every angular velocity along z they only load the locked theta3 axis.

The chain (`derive_chain`): theta3 turns frame 3 about its y axis (Eq. 2.5), the fixed
Rot_x(phi_p) (Eq. 2.6, the thumb) leads to frame 3', about whose z axis the planar chain above
turns. Every link property enters (mass, COM and the full inertia tensor of links 4..6; mass,
COM and Iyy of the abduction link 3), as in the project's URDF (`brahma.model.urdf`).
"""

from __future__ import annotations

import sys
import textwrap
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import sympy as sp
from sympy.printing.precedence import precedence
from sympy.printing.pycode import PythonCodePrinter

from brahma.model.kinematics import frames
from brahma.model.params import HandModel

GENERATED = Path(__file__).with_name("lagrange_generated.py")

# Order of the flat parameter tuple `p` of the generated functions.
PARAM_NAMES = ("m4", "m5", "m6", "aB", "aC", "cx4", "cy4", "cx5", "cy5", "cx6", "cy6",
               "Izz4", "Izz5", "Izz6", "gx", "gy")
# Order of the flat tuple of the `chain_` functions (theta3..theta6 free): link 3 (abduction),
# links 4..6 (inertia about the COM in the link frame), the lengths, phi_p, and gravity in the
# frame of theta3 at theta3 = 0 (Rot_y(phi_m) of the palm, Eq. 2.5).
_LINK_KEYS = ("m", "cx", "cy", "cz", "Ixx", "Iyy", "Izz", "Ixy", "Ixz", "Iyz")
CHAIN_PARAM_NAMES = ("m3", "cx3", "cy3", "cz3", "Iyy3",
                     *(f"{k}{i}" for i in (4, 5, 6) for k in _LINK_KEYS),
                     "aB", "aC", "phi_p", "gx", "gy", "gz")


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


@dataclass(frozen=True)
class ChainDerivation:
    """D, C dq and G of Eq. 3.3 for the finger's four joints theta3..theta6."""

    q: tuple[sp.Symbol, ...]
    dq: tuple[sp.Symbol, ...]
    p: dict[str, sp.Symbol]  # in CHAIN_PARAM_NAMES order
    D: sp.Matrix  # 4x4 inertia matrix, Eq. A4
    Cv: sp.Matrix  # C(q, dq) dq, Christoffel symbols of D (Eq. A5/A8)
    G: sp.Matrix  # dP/dq, Eq. A6
    K: sp.Expr
    P: sp.Expr  # -sum m_i g . r_i, r_i from frame 3's origin


def _rz(a: sp.Expr) -> sp.Matrix:
    return sp.Matrix([[sp.cos(a), -sp.sin(a), 0], [sp.sin(a), sp.cos(a), 0], [0, 0, 1]])


def _ry(a: sp.Expr) -> sp.Matrix:
    return sp.Matrix([[sp.cos(a), 0, sp.sin(a)], [0, 1, 0], [-sp.sin(a), 0, sp.cos(a)]])


def _rx(a: sp.Expr) -> sp.Matrix:
    return sp.Matrix([[1, 0, 0], [0, sp.cos(a), -sp.sin(a)], [0, sp.sin(a), sp.cos(a)]])


def _inertia(p: dict[str, sp.Symbol], i: int) -> sp.Matrix:
    e = lambda a, b: p[f"I{a}{b}{i}"]  # noqa: E731
    return sp.Matrix([[e("x", "x"), e("x", "y"), e("x", "z")],
                      [e("x", "y"), e("y", "y"), e("y", "z")],
                      [e("x", "z"), e("y", "z"), e("z", "z")]])


def derive_chain() -> ChainDerivation:
    """Eq. 3.3 of the chain theta3..theta6, worked in frame 3' (flexion axes along z).

    D_kj = sum_i m_i Jv_ik . Jv_ij + Jw_ik' I_i Jw_ij (Eq. A4, the trace form of the thesis
    written with the link Jacobians): Jw = z (flexion) or the theta3 axis a = Rot_x(phi_p)' y3;
    Jv = Jw x (arm from the axis to the COM). The flexion block is `derive`'s D; a x r terms use
    |a x r|^2 = |r|^2 - (a . r)^2 and the Binet-Cauchy identity, so that the in-plane parts keep
    relative angles only. C dq from the Christoffel symbols of D (Eq. A5, A8); G = dP/dq (A6).
    """
    q = sp.symbols("q3 q4 q5 q6", real=True)
    dq = sp.symbols("dq3 dq4 dq5 dq6", real=True)
    p = {name: sp.Symbol(name, real=True) for name in CHAIN_PARAM_NAMES}
    angles = (q[1], q[1] + q[2], q[1] + q[2] + q[3])  # links 4, 5, 6 about z of frame 3'
    lengths = (sp.Matrix([p["aB"], 0, 0]), sp.Matrix([p["aC"], 0, 0]))
    coms = [sp.Matrix([p[f"cx{i}"], p[f"cy{i}"], p[f"cz{i}"]]) for i in (4, 5, 6)]
    masses = [p[f"m{i}"] for i in (4, 5, 6)]
    inertias = [_inertia(p, i) for i in (4, 5, 6)]
    cph, sph = sp.cos(p["phi_p"]), sp.sin(p["phi_p"])
    a = sp.Matrix([0, cph, -sph])  # theta3's axis y3 in frame 3' (Eq. 2.6)
    ez = sp.Matrix([0, 0, 1])

    def arm(k: int, i: int) -> list[tuple[int, sp.Matrix]]:
        """From flexion joint k's axis (k = 0 also: theta3's axis passes through frame 3's
        origin) to link i's COM, as terms Rot_z(angle_l) v_l."""
        return [(l, lengths[l]) for l in range(k, i)] + [(i, coms[i])]

    def dot(u: list, w: list) -> sp.Expr:
        return sp.expand(sum((vl.T * _rz(angles[m] - angles[l]) * wm)[0]
                             for l, vl in u for m, wm in w))

    def along(b: sp.Matrix, u: list) -> sp.Expr:
        return sp.expand(sum((b.T * _rz(angles[l]) * vl)[0] for l, vl in u))

    def z(u: list) -> sp.Expr:
        return sum(vl[2] for _, vl in u)

    D = sp.zeros(4, 4)
    for k in range(3):  # flexion block: (z x u) . (z x w) = u . w - u_z w_z
        for j in range(k, 3):
            D[k + 1, j + 1] = D[j + 1, k + 1] = sum(
                masses[i] * (dot(arm(k, i), arm(j, i)) - z(arm(k, i)) * z(arm(j, i)))
                + inertias[i][2, 2] for i in range(j, 3))
    for k in range(3):  # (a x r) . (z x w) = (a . z)(r . w) - (a . w)(r . z)
        s = sp.S.Zero
        for i in range(k, 3):
            r, w, ai = arm(0, i), arm(k, i), _rz(-angles[i]) * a
            s += (masses[i] * (-sph * dot(r, w) - along(a, w) * z(r))
                  + (ai.T * inertias[i] * ez)[0])
        D[0, k + 1] = D[k + 1, 0] = sp.expand(s)
    s = p["m3"] * (p["cx3"] ** 2 + p["cz3"] ** 2) + p["Iyy3"]  # link 3 about its own y axis
    for i in range(3):
        r, ai = arm(0, i), _rz(-angles[i]) * a
        s += masses[i] * (dot(r, r) - along(a, r) ** 2) + (ai.T * inertias[i] * ai)[0]
    D[0, 0] = sp.expand(s)
    # C dq = sum_ij c_ijk dq_i dq_j, c_ijk = (dD_kj/dq_i + dD_ki/dq_j - dD_ij/dq_k)/2 (Eq. A5,
    # A8), summed as Ddot dq - dq' (dD/dq_k) dq / 2 and left factored (a third of the
    # operations of the expanded sum)
    dqv = sp.Matrix(dq)
    Ddot = D.applyfunc(lambda e: sum(sp.diff(e, qi) * dqi for qi, dqi in zip(q, dq, strict=True)))
    Cv = Ddot * dqv - sp.Matrix([(dqv.T * D.diff(qk) * dqv)[0] for qk in q]) / 2
    g3 = _ry(q[0]).T * sp.Matrix([p["gx"], p["gy"], p["gz"]])  # gravity in frame 3
    g3p = _rx(p["phi_p"]).T * g3  # ... and in frame 3'
    c3 = sp.Matrix([p["cx3"], p["cy3"], p["cz3"]])
    P = sp.expand(-p["m3"] * (g3.T * c3)[0]
                  - sum(masses[i] * along(g3p, arm(0, i)) for i in range(3)))
    G = sp.Matrix([sp.expand(sp.diff(P, qk)) for qk in q])
    K = sp.expand((dqv.T * D * dqv)[0] / 2)
    return ChainDerivation(q=q, dq=dq, p=p, D=D, Cv=Cv, G=G, K=K, P=P)


def chain_params(hand: HandModel, finger: str, posture: str | None = None) -> tuple[float, ...]:
    """The flat tuple (CHAIN_PARAM_NAMES order) of `finger` with the gravity of `posture`."""
    f = hand.fingers[finger]
    abd = f.links[0]
    values = [abd.mass, *abd.com, abd.inertia[1, 1]]
    for link in f.links[1:]:
        i = link.inertia
        values += [link.mass, *link.com, i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]]
    r3 = frames(f, np.zeros(4))["3"][:3, :3]  # Rot_y(phi_m): frame 3 at theta3 = 0 (Eq. 2.5)
    values += [*f.lengths[:2], f.phi_p, *(r3.T @ hand.gravity_vector(posture))]
    return tuple(float(v) for v in values)


# --- code generation -----------------------------------------------------------------------

_HEADER = '''"""GENERATED FILE, do not edit. Closed-form planar flexion dynamics of one finger
(thesis Appendix A, Eq. A4-A6, A9), written by `brahma.model.lagrange_derivation`.
Regenerate with: python -m brahma.model.lagrange_derivation

q = (theta4, theta5, theta6), dq their rates; p the flat parameter tuple
{params}
(SI units; COM and Izz in each link's frame, gravity components in frame 3).
Use the wrappers in `brahma.model.lagrange`.

The `chain_` functions: the whole finger, q = (theta3, theta4, theta5, theta6), p the tuple
{chain_params}
(`lagrange_derivation.chain_params` builds it from a hand).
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

    def _print_Pow(self, expr: sp.Pow, rational: bool = False) -> str:
        """x**2 as (x*x): the C compiler turns the C printer's pow(x, 2) into x*x, and libm's
        pow(x, 2.0), which Python's ** calls, is not always the correctly rounded x*x."""
        if expr.exp == 2:
            base = self.parenthesize(expr.base, precedence(expr))
            return f"({base}*{base})"
        return super()._print_Pow(expr, rational)


def _inputs(d: Derivation | ChainDerivation) -> list[tuple[str, Sequence[sp.Symbol]]]:
    """The argument groups of a generated function: p (flat tuple), q, dq."""
    return [("p", list(d.p.values())), ("q", d.q), ("dq", d.dq)]


def _function(name: str, doc: str, args: str, exprs: list[sp.Expr], shape: tuple[int, ...],
              d: Derivation | ChainDerivation) -> str:
    printer = _Printer()
    subs, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("x"), optimizations="basic")
    lines = [f"def {name}({args}):", f'    """{doc}"""']
    used = set().union(*(e.free_symbols for e in reduced),
                       *(e.free_symbols for _, e in subs))
    for group, syms in _inputs(d):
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


def generate_source(d: Derivation | None = None, chain: ChainDerivation | None = None) -> str:
    """The text of `lagrange_generated.py`: the planar functions, then the `chain_` ones."""
    d = d or derive()
    chain = chain or derive_chain()
    out = [_HEADER.format(params=f"({', '.join(PARAM_NAMES)})",
                          chain_params=textwrap.fill(f"({', '.join(CHAIN_PARAM_NAMES)})",
                                                     width=92))]
    mat = lambda m: list(m)  # noqa: E731 (row-major)
    blocks = [
        ("mass_matrix", "D(q), Eq. A4.", "q, p", mat(d.D), (3, 3), d),
        ("coriolis_matrix", "C(q, dq) from Christoffel symbols, Eq. A5/A8.", "q, dq, p",
         mat(d.C), (3, 3), d),
        ("coriolis_torque", "C(q, dq) dq: centripetal and Coriolis torques, Eq. A3.", "q, dq, p",
         list(sp.expand(d.C * sp.Matrix(d.dq))), (3,), d),
        ("gravity", "G(q), Eq. A6.", "q, p", list(d.G), (3,), d),
        ("mass_matrix_dot", "dD/dt along (q, dq).", "q, dq, p", mat(d.Ddot), (3, 3), d),
        ("kinetic_energy", "K = dq' D dq / 2.", "q, dq, p", [d.K], (), d),
        ("potential_energy", "P = -sum m_i g . r_i (zero at the MCP joint level).", "q, p",
         [d.P], (), d),
        ("chain_mass_matrix", "D(q) of theta3..theta6, Eq. A4.", "q, p", mat(chain.D), (4, 4),
         chain),
        ("chain_coriolis_torque", "C(q, dq) dq of theta3..theta6 (Christoffel, Eq. A5/A8).",
         "q, dq, p", list(chain.Cv), (4,), chain),
        ("chain_gravity", "G(q) of theta3..theta6, Eq. A6.", "q, p", list(chain.G), (4,), chain),
        ("chain_kinetic_energy", "K = dq' D dq / 2 of theta3..theta6.", "q, dq, p", [chain.K],
         (), chain),
        ("chain_potential_energy", "P = -sum m_i g . r_i (zero at frame 3's origin).", "q, p",
         [chain.P], (), chain),
    ]
    for name, doc, args, exprs, shape, deriv in blocks:
        out.append("\n\n" + _function(name, doc, args, exprs, shape, deriv))
    return "".join(out)


def main(argv: list[str] | None = None) -> int:
    path = Path(argv[0]) if argv else GENERATED
    path.write_text(generate_source())
    print(f"wrote {path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
