"""Fixed-step integrators for the real-time loop (spec §5): one interface, buffers allocated once.

Every integrator advances a state vector in place by one step h with the input held over the
step (a zero-order hold, as a sampled-data loop applies it): `integrator.step(t, x, u)`.

The system is anything with `n_states`, `n_inputs`, `n_positions` (x[:n_positions] are positions
whose rates are x[n_positions:2 n_positions]) and `derivatives(t, x, u, out)`; the plant in
`brahma.model.plant.PlantSystem` is one. The exact-hold methods also need the plant's affine drive
part (`linear_index`, `F`, `G`, `applied_input`) and, for "zoh_implicit", its
`implicit_derivatives(t, x, u, h, out)`.

Methods (`METHODS`):
  euler                explicit Euler, x += h f(x)                        (the thesis's choice)
  semi_implicit_euler  rates first, then positions with the new rates (symplectic Euler)
  rk4                  classical 4th-order Runge-Kutta
  zoh                  the drive states (motor angle/rate, current) exactly over the step with the
                       matrix exponential, the joint states held; the joint states by
                       semi-implicit Euler with the drive states held
  zoh_implicit         zoh, with the joint step implicit in the joint's linear damping and
                       coupling stiffness (one ABA call with a modified mass-matrix diagonal)
and `substeps=n` runs any of them n times at h/n per control step.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numpy as np
import scipy.linalg

from brahma.errors import ConfigError

METHODS = ("euler", "semi_implicit_euler", "rk4", "zoh", "zoh_implicit")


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


class ZeroOrderHold(FixedStep):
    """Split step: joint states by semi-implicit Euler with the drive torque of the current
    drive state; then the drive states exactly (matrix exponential) with the new joint states
    and the input held. `implicit=True` makes the joint step implicit in its linear terms."""

    name = "zoh"

    def __init__(self, system: Any, h: float, implicit: bool = False) -> None:
        super().__init__(system, h)
        n, npos = system.n_states, system.n_positions
        lin = np.asarray(system.linear_index, dtype=int)
        other = np.setdiff1d(np.arange(n), lin)
        self._lin, self._other = lin, other
        self._opos = other[other < npos]  # joint positions
        self._orate = self._opos + npos  # their rates
        self._orest = np.setdiff1d(other, self._opos)  # rates and other non-drive states
        F, G = np.asarray(system.F), np.asarray(system.G)
        B = np.hstack([F[np.ix_(lin, other)], G[lin]])
        self._phi, self._gamma = zoh_matrices(F[np.ix_(lin, lin)], B, self.h)
        self._z = np.zeros(len(lin))
        self._z1 = np.zeros(len(lin))
        self._tmp = np.zeros(len(lin))
        self._w = np.zeros(len(other) + system.n_inputs)
        self._ua = np.zeros(system.n_inputs)
        self._a, self._b = np.zeros(len(self._orest)), np.zeros(len(self._orest))
        self._dq, self._p = np.zeros(len(self._opos)), np.zeros(len(self._opos))
        self._implicit = implicit
        if implicit:
            self.name = "zoh_implicit"

    def step(self, t: float, x: np.ndarray, u: np.ndarray) -> None:
        h, s = self.h, self.system
        if self._implicit:
            f = s.implicit_derivatives(t, x, u, h, self._f)
        else:
            f = s.derivatives(t, x, u, self._f)
        np.take(x, self._lin, out=self._z)
        a, b, dq, p = self._a, self._b, self._dq, self._p
        np.take(f, self._orest, out=a)  # joint part: semi-implicit Euler
        a *= h
        np.take(x, self._orest, out=b)
        a += b
        np.put(x, self._orest, a)
        np.take(x, self._orate, out=dq)
        dq *= h
        np.take(x, self._opos, out=p)
        dq += p
        np.put(x, self._opos, dq)
        no = len(self._other)  # drive part: exact with the new joint states held
        np.take(x, self._other, out=self._w[:no])
        s.applied_input(u, out=self._w[no:])
        np.dot(self._phi, self._z, out=self._z1)
        np.dot(self._gamma, self._w, out=self._tmp)
        self._z1 += self._tmp
        np.put(x, self._lin, self._z1)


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
    else:
        inner = ZeroOrderHold(system, hi, implicit=method == "zoh_implicit")
    return inner if substeps == 1 else Substepped(inner, int(substeps))
