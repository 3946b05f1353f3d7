"""Fixed-step integrators for the real-time loop (spec §5): one interface, buffers allocated once.

Every integrator advances a state vector in place by one step h with the input held over the
step (a zero-order hold, as a sampled-data loop applies it): `integrator.step(t, x, u)`.

The system is anything with `n_states`, `n_inputs`, `n_positions` (x[:n_positions] are positions
whose rates are x[n_positions:2 n_positions]) and `derivatives(t, x, u, out)`; the plant in
`brahma.model.plant.PlantSystem` is one. The exact-hold methods also need the plant's affine drive
part (`linear_index`, `F`, `G`, `applied_input`) and, for "zoh_implicit", its
`implicit_derivatives(t, x, u, h, out)`; the imex methods its
`linearly_implicit_derivatives(t, x, u, k, out)`.

Methods (`METHODS`):
  euler                explicit Euler, x += h f(x)                        (the thesis's choice)
  semi_implicit_euler  rates first, then positions with the new rates (symplectic Euler)
  rk4                  classical 4th-order Runge-Kutta
  zoh                  the drive states (motor angle/rate, current) exactly over the step with the
                       matrix exponential, the joint states held; the joint states by
                       semi-implicit Euler with the drive states held
  zoh_implicit         zoh, with the joint step implicit in the joint's linear damping and
                       coupling stiffness (one ABA call with a modified mass-matrix diagonal)
  imex_euler           linearly implicit Euler: the plant's whole affine part (drives,
                       couplings, friction) implicit, the rigid-body terms explicit, one ABA
                       call (`PlantSystem.linearly_implicit_derivatives`, theta = 1; L-stable)
  imex_midpoint        the same with theta = 1/2 (the armature current keeps theta = 1): the
                       implicit midpoint (trapezoidal) rule in the affine part, second order
                       there (first order overall, from the rigid-body terms held at the
                       step's start, but with a much smaller error), A-stable, not L-stable (a
                       stiff mode decays by (1 - h|l|/2)/(1 + h|l|/2) per step: it rings)
and `substeps=n` runs any of them n times at h/n per control step.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numpy as np
import scipy.linalg

from brahma.errors import ConfigError
from brahma.sim.choices import METHODS


class FixedStep(ABC):
    """A fixed-step integrator bound to one system and one step h."""

    name: str = ""

    def __init__(self, system: Any, h: float) -> None:
        if not (np.isfinite(h) and h > 0):
            raise ConfigError(f"step: expected a positive step in seconds, got {h!r}")
        self.system = system
        self.h = float(h)
        self._f = np.zeros(system.n_states)

    @abstractmethod
    def step(self, t: float, x: np.ndarray, u: np.ndarray) -> None:
        """Advance x (in place) from t to t + h with u held."""


class ExplicitEuler(FixedStep):
    name = "euler"

    def step(self, t: float, x: np.ndarray, u: np.ndarray) -> None:
        f = self.system.derivatives(t, x, u, self._f)
        f *= self.h
        x += f


class SemiImplicitEuler(FixedStep):
    """v+ = v + h a(q, v); q+ = q + h v+ (and first-order states explicitly, with the rates)."""

    name = "semi_implicit_euler"

    def __init__(self, system: Any, h: float) -> None:
        super().__init__(system, h)
        self._npos = system.n_positions
        self._dq = np.zeros(self._npos)

    def step(self, t: float, x: np.ndarray, u: np.ndarray) -> None:
        f = self.system.derivatives(t, x, u, self._f)
        npos = self._npos
        f *= self.h
        x[npos:] += f[npos:]
        np.multiply(x[npos:2 * npos], self.h, out=self._dq)
        x[:npos] += self._dq


class RungeKutta4(FixedStep):
    name = "rk4"

    def __init__(self, system: Any, h: float) -> None:
        super().__init__(system, h)
        n = system.n_states
        self._k = [np.zeros(n) for _ in range(4)]
        self._xt = np.zeros(n)

    def step(self, t: float, x: np.ndarray, u: np.ndarray) -> None:
        h, f, xt = self.h, self.system.derivatives, self._xt
        k1, k2, k3, k4 = self._k
        f(t, x, u, k1)
        np.multiply(k1, 0.5 * h, out=xt)
        xt += x
        f(t + 0.5 * h, xt, u, k2)
        np.multiply(k2, 0.5 * h, out=xt)
        xt += x
        f(t + 0.5 * h, xt, u, k3)
        np.multiply(k3, h, out=xt)
        xt += x
        f(t + h, xt, u, k4)
        k2 += k3
        k2 *= 2.0
        k1 += k4
        k1 += k2
        k1 *= h / 6.0
        x += k1


def zoh_matrices(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact discretization of z' = A z + B w with w held over h: (Phi, Gamma) from one matrix
    exponential of [[A, B], [0, 0]] h."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A
    M[:n, n:] = B
    E = scipy.linalg.expm(M * h)
    return E[:n, :n].copy(), E[:n, n:].copy()


def _runs(index: np.ndarray) -> list[slice]:
    """Contiguous runs of a sorted index array, as slices (so updates need no gather/scatter)."""
    if len(index) == 0:
        return []
    cuts = np.flatnonzero(np.diff(index) != 1) + 1
    return [slice(int(r[0]), int(r[-1]) + 1) for r in np.split(index, cuts)]


class ZeroOrderHold(FixedStep):
    """Split step: joint states by semi-implicit Euler with the drive torque of the current
    drive state; then the drive states exactly (matrix exponential) with the new joint states
    and the input held. `implicit=True` makes the joint step implicit in its linear terms."""

    name = "zoh"

    def __init__(self, system: Any, h: float, implicit: bool = False) -> None:
        super().__init__(system, h)
        n, npos, m = system.n_states, system.n_positions, system.n_inputs
        lin = np.sort(np.asarray(system.linear_index, dtype=int))
        other = np.setdiff1d(np.arange(n), lin)
        opos = other[other < npos]  # joint positions; their rates are opos + npos
        self._rates = _runs(np.setdiff1d(other, opos))  # rates and other non-drive states
        self._pos = [(s, slice(s.start + npos, s.stop + npos)) for s in _runs(opos)]
        self._lin, k = [], 0
        for sl in _runs(lin):
            self._lin.append((sl, slice(k, k + sl.stop - sl.start)))
            k += sl.stop - sl.start
        F, G = np.asarray(system.F), np.asarray(system.G)
        phi, gamma = zoh_matrices(F[np.ix_(lin, lin)], np.hstack([F[np.ix_(lin, other)],
                                                                   G[lin]]), self.h)
        # z+ = P [x; u]: Phi on the drive columns, Gamma on the joint and input columns
        self._P = np.zeros((len(lin), n + m))
        self._P[:, lin] = phi
        self._P[:, other] = gamma[:, : len(other)]
        self._P[:, n:] = gamma[:, len(other):]
        self._xu = np.zeros(n + m)
        self._z = np.zeros(len(lin))
        self._tmp = np.zeros(n)
        self._n = n
        self._implicit = implicit
        if implicit:
            self.name = "zoh_implicit"

    def step(self, t: float, x: np.ndarray, u: np.ndarray) -> None:
        h, s, tmp = self.h, self.system, self._tmp
        if self._implicit:
            f = s.implicit_derivatives(t, x, u, h, self._f)
        else:
            f = s.derivatives(t, x, u, self._f)
        for r in self._rates:  # joint part: semi-implicit Euler
            np.multiply(f[r], h, out=tmp[r])
            x[r] += tmp[r]
        for p, r in self._pos:
            np.multiply(x[r], h, out=tmp[p])
            x[p] += tmp[p]
        if self._lin:  # drive part: exact, with the new joint states and the input held
            xu, n = self._xu, self._n
            xu[:n] = x
            s.applied_input(u, out=xu[n:])
            np.dot(self._P, xu, out=self._z)
            for sl, k in self._lin:
                x[sl] = self._z[k]


class LinearlyImplicit(FixedStep):
    """x+ = x + h d with d from the system's `linearly_implicit_derivatives` (theta)."""

    def __init__(self, system: Any, h: float, theta: float) -> None:
        super().__init__(system, h)
        self._theta = float(theta)
        self.name = "imex_euler" if theta == 1.0 else "imex_midpoint" if theta == 0.5 \
            else f"imex_theta{theta:g}"

    def step(self, t: float, x: np.ndarray, u: np.ndarray) -> None:
        d = self.system.linearly_implicit_derivatives(t, x, u, self.h, self._theta, self._f)
        d *= self.h
        x += d


class Substepped(FixedStep):
    """n steps of an inner integrator of step h/n per call (the input held throughout)."""

    def __init__(self, inner: FixedStep, n: int) -> None:
        super().__init__(inner.system, inner.h * n)
        self.inner, self.n = inner, n
        self.name = f"{inner.name}x{n}"

    def step(self, t: float, x: np.ndarray, u: np.ndarray) -> None:
        hi = self.inner.h
        for k in range(self.n):
            self.inner.step(t + k * hi, x, u)


def make_integrator(system: Any, method: str, h: float, substeps: int = 1) -> FixedStep:
    """A fixed-step integrator of `method` (see `METHODS`) advancing `system` by h per step,
    with `substeps` inner steps of h/substeps each."""
    if method not in METHODS:
        raise ConfigError(f"integrator: expected one of {', '.join(METHODS)}, got {method!r}")
    if isinstance(substeps, bool) or not isinstance(substeps, int | np.integer) or substeps < 1:
        raise ConfigError(f"substeps: expected a positive integer, got {substeps!r}")
    hi = h / substeps
    if method == "euler":
        inner: FixedStep = ExplicitEuler(system, hi)
    elif method == "semi_implicit_euler":
        inner = SemiImplicitEuler(system, hi)
    elif method == "rk4":
        inner = RungeKutta4(system, hi)
    elif method in ("imex_euler", "imex_midpoint"):
        inner = LinearlyImplicit(system, hi, 1.0 if method == "imex_euler" else 0.5)
    else:
        inner = ZeroOrderHold(system, hi, implicit=method == "zoh_implicit")
    return inner if substeps == 1 else Substepped(inner, int(substeps))
