"""The multivariable servo (tracking) controller with integral action, Eq. 4.4-4.7.

Ports (Drake-like): inputs x (n, measured plant state) and theta_ref (m); state z (m, the
integrators of θ_ref − E x); output u (m) = sat(K1 x + K2 z), saturated at ±u_max (default
±10 V, §4.7). The controller holds only parameters; the per-run state lives in a `ServoState`
from `create_state()` (Pinocchio-like Model/Data), so one controller can serve several runs.

Continuous form (for an ODE solver): `derivative` gives dz/dt = θ_ref − E x (Eq. 4.4), `output`
gives u. Discrete form at Ts (4 ms in the thesis's generated code, 5 ms in its text): `step`.
  forward_euler (default, as Simulink's Discrete-Time Integrator in the generated code):
      u_k = sat(K1 x_k + K2 z_k);  z_{k+1} = z_k + Ts e_k
  trapezoidal (direct feedthrough, as the Appendix C servo's ∫e):
      z_k = z_{k−1} + Ts (e_k + e_{k−1})/2;  u_k = sat(K1 x_k + K2 z_k);  e_{−1} = 0 after reset
Anti-windup (OFF by default, as in the thesis, whose controller was designed without saturation):
  conditional: integrator i holds while |v_i| > u_max and its increment, through K2[i, i],
      pushes v_i further out (v = K1 x + K2 z before the update). Exact for decoupled loops.
  back_calculation: dz/dt = e + K2⁺ (u − v)/T_t, which pulls the integral part of u toward
      the saturated value with time constant T_t (`tracking_time`).
Gains can be swapped live with `set_gains(K)`: validated, then replaced in one reference
assignment, so a step sees either the old or the new gains, and the state survives (as in the
thesis: u jumps by (K_new − K_old) [x; z]). `set_gains(K, bumpless=True, state=..., x=...)`
instead re-initializes z so that the command is continuous at the switch:
    K2_new z_new = K1_old x + K2_old z − K1_new x   (least squares, z_new = K2_new⁺ (...)).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Literal

import numpy as np

from brahma.errors import ConfigError

AntiWindup = Literal["none", "conditional", "back_calculation"]
Integrator = Literal["forward_euler", "trapezoidal"]
_ANTI_WINDUP = ("none", "conditional", "back_calculation")
_INTEGRATORS = ("forward_euler", "trapezoidal")


@dataclass(frozen=True)
class ServoGains:
    """K = [K1, K2] (Eq. 4.7), read-only, with the pseudo-inverse of K2 for back-calculation."""

    K: np.ndarray
    K1: np.ndarray
    K2: np.ndarray
    K2_diag: np.ndarray
    K2_pinv: np.ndarray


def make_gains(K, n: int, m: int) -> ServoGains:
    """Validate K (m x (n + m), finite) and split it (Eq. 4.7)."""
    try:
        K = np.array(K, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"gain K is not numeric ({exc})") from None
    if K.shape != (m, n + m):
        raise ConfigError(f"gain K must have shape (m, n + m) = {(m, n + m)}, got {K.shape}")
    if not np.all(np.isfinite(K)):
        raise ConfigError("gain K has non-finite entries")
    parts = [K, np.ascontiguousarray(K[:, :n]), np.ascontiguousarray(K[:, n:])]
    parts += [np.diag(parts[2]).copy(), np.linalg.pinv(parts[2])]
    for a in parts:
        a.setflags(write=False)
    return ServoGains(*parts)


@dataclass
class ServoState:
    """Per-run state: z (integrators), e_prev (last error, trapezoidal), and work buffers."""

    z: np.ndarray
    e_prev: np.ndarray
    u: np.ndarray
    e: np.ndarray = field(repr=False)
    v: np.ndarray = field(repr=False)
    tmp: np.ndarray = field(repr=False)
    inc: np.ndarray = field(repr=False)
    work: np.ndarray = field(repr=False)
    over: np.ndarray = field(repr=False)
    mask: np.ndarray = field(repr=False)

    @classmethod
    def zeros(cls, m: int) -> ServoState:
        return cls(*(np.zeros(m) for _ in range(8)), np.zeros(m, bool), np.zeros(m, bool))


class ServoController:
    """u = sat(K1 x + K2 z), z' = θ_ref − E x (Eq. 4.4-4.7); see the module docstring."""

    def __init__(self, K, E, *, u_max: float = 10.0, anti_windup: AntiWindup = "none",
                 tracking_time: float = 0.01, Ts: float | None = None,
                 integrator: Integrator = "forward_euler") -> None:
        E = np.array(E, dtype=float)
        if E.ndim != 2 or not np.all(np.isfinite(E)):
            raise ConfigError(f"E must be a finite m x n matrix, got shape {E.shape}")
        if not (u_max > 0):
            raise ConfigError(f"u_max must be positive (np.inf for no saturation), got {u_max}")
        if anti_windup not in _ANTI_WINDUP:
            raise ConfigError(f"anti_windup must be one of {_ANTI_WINDUP}, got {anti_windup!r}")
        if integrator not in _INTEGRATORS:
            raise ConfigError(f"integrator must be one of {_INTEGRATORS}, got {integrator!r}")
        if Ts is not None and not (np.isfinite(Ts) and Ts > 0):
            raise ConfigError(f"Ts must be a positive sample time in s, got {Ts}")
        if not (np.isfinite(tracking_time) and tracking_time > 0):
            raise ConfigError(f"tracking_time must be positive, got {tracking_time}")
        E.setflags(write=False)
        self.m, self.n = E.shape
        self.E = E
        self.u_max = float(u_max)
        self.anti_windup = anti_windup
        self.tracking_time = float(tracking_time)
        self.Ts = None if Ts is None else float(Ts)
        self.integrator = integrator
        self._gains = make_gains(K, self.n, self.m)

    # ports and state (Drake-like declarations)
    @property
    def input_ports(self) -> MappingProxyType:
        return MappingProxyType({"x": self.n, "theta_ref": self.m})

    @property
    def output_ports(self) -> MappingProxyType:
        return MappingProxyType({"u": self.m})

    @property
    def state_sizes(self) -> MappingProxyType:
        return MappingProxyType({"z": self.m})

    @property
    def gains(self) -> ServoGains:
        return self._gains

    def set_gains(self, K, *, bumpless: bool = False, state: ServoState | None = None,
                  x: np.ndarray | None = None) -> None:
        """Validate and swap K atomically (module docstring).

        bumpless False (default): the integrator state is kept. bumpless True: `state.z` is
        re-initialized so that K1 x + K2 z at the measured plant state `x` (n,) is the same
        with the new gains as with the old, in least squares if K2_new is singular; call it
        between steps, from the thread that steps. A rejected K changes nothing."""
        new = make_gains(K, self.n, self.m)
        if bumpless:
            if state is None or x is None:
                raise ConfigError("set_gains(bumpless=True) needs the run's state and the "
                                  "measured plant state x")
            x = np.asarray(x, dtype=float)
            if x.shape != (self.n,) or not np.all(np.isfinite(x)):
                raise ConfigError(f"set_gains(bumpless=True): x must be {self.n} finite "
                                  f"values, got shape {x.shape}")
            old = self._gains
            v = old.K1 @ x + old.K2 @ state.z  # the command with the old gains
            state.z[:] = new.K2_pinv @ (v - new.K1 @ x)
        self._gains = new

    def create_state(self) -> ServoState:
        return ServoState.zeros(self.m)

    def reset(self, state: ServoState) -> None:
        state.z[:] = 0.0
        state.e_prev[:] = 0.0
        state.u[:] = 0.0

    # continuous form
    def _command(self, g: ServoGains, x: np.ndarray, z: np.ndarray, v: np.ndarray,
                 tmp: np.ndarray) -> np.ndarray:
        np.matmul(g.K1, x, out=v)
        np.matmul(g.K2, z, out=tmp)
        return np.add(v, tmp, out=v)

    def _saturate(self, v: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Clamp to ±u_max; a NaN command (an overflowing K1 x + K2 z) becomes 0 V, the safe
        state, instead of passing the clamp."""
        np.minimum(v, self.u_max, out=out)
        np.maximum(out, -self.u_max, out=out)
        return np.nan_to_num(out, copy=False, nan=0.0)

    def output(self, x: np.ndarray, z: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """u = sat(K1 x + K2 z) (Eq. 4.6)."""
        g = self._gains
        v = self._command(g, x, z, np.empty(self.m) if out is None else out, np.empty(self.m))
        return self._saturate(v, v)

    def derivative(self, x: np.ndarray, theta_ref: np.ndarray, z: np.ndarray,
                   out: np.ndarray | None = None, work: ServoState | None = None) -> np.ndarray:
        """dz/dt = θ_ref − E x (Eq. 4.4), with the anti-windup correction if enabled.

        `work`: a `create_state()` whose buffers the anti-windup may use (else allocated).
        """
        dz = np.empty(self.m) if out is None else out
        np.matmul(self.E, x, out=dz)
        np.subtract(theta_ref, dz, out=dz)
        if self.anti_windup != "none":
            g = self._gains
            w = ServoState.zeros(self.m) if work is None else work
            self._command(g, x, z, w.v, w.tmp)
            self._correct(g, w.v, dz, 1.0, w)
        return dz

    def _correct(self, g: ServoGains, v: np.ndarray, inc: np.ndarray, dt: float,
                 w: ServoState) -> None:
        """Anti-windup on a pending integrator increment `inc` (per unit dt), in place;
        uses the work buffers of `w`."""
        np.abs(v, out=w.work)
        np.greater(w.work, self.u_max, out=w.over)
        if not w.over.any():
            return
        if self.anti_windup == "conditional":  # hold where K2_ii·inc_i·v_i > 0
            np.multiply(g.K2_diag, inc, out=w.work)
            np.multiply(w.work, v, out=w.work)
            np.greater(w.work, 0.0, out=w.mask)
            np.logical_and(w.mask, w.over, out=w.mask)
            np.copyto(inc, 0.0, where=w.mask)
        else:  # back_calculation: u − v is nonzero only where saturated
            self._saturate(v, w.work)
            np.subtract(w.work, v, out=w.work)
            np.matmul(g.K2_pinv, w.work, out=w.tmp)
            w.tmp *= dt / self.tracking_time
            inc += w.tmp

    # discrete form
    def step(self, state: ServoState, x: np.ndarray, theta_ref: np.ndarray) -> np.ndarray:
        """One sample at Ts: returns u_k (state.u, overwritten next step) and advances z."""
        if self.Ts is None:
            raise ConfigError("step() needs the controller built with a sample time Ts")
        g = self._gains
        Ts = self.Ts
        e, v, inc = state.e, state.v, state.inc
        np.matmul(self.E, x, out=e)
        np.subtract(theta_ref, e, out=e)
        if self.integrator == "forward_euler":
            self._command(g, x, state.z, v, state.tmp)
            np.multiply(e, Ts, out=inc)
            if self.anti_windup != "none":
                self._correct(g, v, inc, Ts, state)
            state.z += inc
        else:
            np.add(e, state.e_prev, out=inc)
            inc *= 0.5 * Ts
            if self.anti_windup == "conditional":
                self._command(g, x, state.z, v, state.tmp)
                self._correct(g, v, inc, Ts, state)
            state.z += inc
            self._command(g, x, state.z, v, state.tmp)
            if self.anti_windup == "back_calculation":
                inc[:] = 0.0
                self._correct(g, v, inc, Ts, state)  # acts from the next sample on
                state.z += inc
            state.e_prev[:] = e
        return self._saturate(v, state.u)
