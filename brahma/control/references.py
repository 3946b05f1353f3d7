"""Reference trajectories θ_ref(t): vectorized functions of t (SI: s, rad).

Each function takes t (scalar or array) and returns an array of shape t.shape + amplitude.shape,
so a vector amplitude (one entry per joint, e.g. Eq. 4.17) gives one column per joint. Smooth
motions return a `Motion` (position, rate, acceleration) with analytic derivatives.

- step: amplitude·[t ≥ t0]
- pulse: a pulse generator (amplitude, period, duty fraction), as the Appendix C model's source
- half_wave_sine: max(0, A sin(ω (t − t0))), the §5 test signal (15 rad, 5 rad/s)
- minimum_jerk: θ0 + (θ1 − θ0)·(10τ³ − 15τ⁴ + 6τ⁵), τ = (t − t0)/duration clipped to [0, 1]
- sigmoid: the smooth S of Fig. A3. The thesis gives no formula; its motions came from ADAMS,
  whose STEP function is the cubic 3τ² − 2τ³ (kind="cubic", default); kind="quintic" is
  ADAMS STEP5, the same polynomial as the minimum-jerk move.
"""

from __future__ import annotations

from typing import Literal, NamedTuple

import numpy as np

from brahma.control.choices import REFERENCE_KINDS
from brahma.errors import ConfigError


class Motion(NamedTuple):
    position: np.ndarray
    rate: np.ndarray
    acceleration: np.ndarray


EDGE_TOL = 1e-9  # of a period: a pulse edge this close to a sample falls on it

def _outer(profile: np.ndarray, amplitude) -> np.ndarray:
    a = np.asarray(amplitude, dtype=float)
    return np.multiply.outer(profile, a) if a.ndim else profile * float(a)


def _check_positive(**values: float) -> None:
    for name, v in values.items():
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be positive and finite, got {v}")


def step(t, amplitude, t0: float = 0.0) -> np.ndarray:
    """amplitude for t >= t0, else 0."""
    t = np.asarray(t, dtype=float)
    return _outer((t >= t0).astype(float), amplitude)


def pulse(t, amplitude, period: float, duty: float = 0.5, t0: float = 0.0) -> np.ndarray:
    """amplitude during the first `duty`·period of each period from t0, else 0."""
    _check_positive(period=period)
    if not 0.0 < duty <= 1.0:
        raise ValueError(f"duty must be a fraction in (0, 1], got {duty}")
    t = np.asarray(t, dtype=float)
    # in periods; values within EDGE_TOL of an edge are on it, so that sampled edges (t = k Ts,
    # rounded) switch at their own sample, not one late
    x = (t - t0) / period
    cycles = np.floor(x + EDGE_TOL)
    on = (t >= t0 - EDGE_TOL * period) & (x - cycles < duty - EDGE_TOL)
    return _outer(on.astype(float), amplitude)


def half_wave_sine(t, amplitude, omega: float, t0: float = 0.0) -> Motion:
    """max(0, A sin(ω (t − t0))) for t >= t0 (A > 0), with its one-sided derivatives."""
    _check_positive(omega=omega)
    t = np.asarray(t, dtype=float)
    phase = omega * (t - t0)
    s = np.sin(phase)
    on = (t >= t0) & (s > 0)
    return Motion(_outer(np.where(on, s, 0.0), amplitude),
                  _outer(np.where(on, omega * np.cos(phase), 0.0), amplitude),
                  _outer(np.where(on, -omega**2 * s, 0.0), amplitude))


def _polynomial_move(t, theta0, theta1, duration: float, t0: float,
                     coeffs: tuple[float, ...]) -> Motion:
    """θ0 + Δθ·s(τ), s(τ) = Σ c_k τ^k, τ = (t − t0)/T in [0, 1]; held outside."""
    _check_positive(duration=duration)
    t = np.asarray(t, dtype=float)
    tau = np.clip((t - t0) / duration, 0.0, 1.0)
    inside = (t > t0) & (t < t0 + duration)
    s = np.polynomial.polynomial.Polynomial(coeffs)
    ds, dds = s.deriv(1), s.deriv(2)
    d = np.asarray(theta1, dtype=float) - np.asarray(theta0, dtype=float)
    pos = _outer(s(tau), d) + np.asarray(theta0, dtype=float)
    rate = _outer(np.where(inside, ds(tau) / duration, 0.0), d)
    acc = _outer(np.where(inside, dds(tau) / duration**2, 0.0), d)
    return Motion(pos, rate, acc)


_QUINTIC = (0.0, 0.0, 0.0, 10.0, -15.0, 6.0)
_CUBIC = (0.0, 0.0, 3.0, -2.0)


def minimum_jerk(t, theta0, theta1, duration: float, t0: float = 0.0) -> Motion:
    """Minimum-jerk move from θ0 to θ1 over `duration` starting at t0 (zero rate and
    acceleration at both ends)."""
    return _polynomial_move(t, theta0, theta1, duration, t0, _QUINTIC)


def sigmoid(t, theta0, theta1, duration: float, t0: float = 0.0,
            kind: Literal["cubic", "quintic"] = "cubic") -> Motion:
    """The S-shaped joint motion of Fig. A3 from θ0 to θ1 over `duration` (see module doc)."""
    if kind not in ("cubic", "quintic"):
        raise ValueError(f"kind must be 'cubic' or 'quintic', got {kind!r}")
    return _polynomial_move(t, theta0, theta1, duration, t0,
                            _CUBIC if kind == "cubic" else _QUINTIC)


def reference_value(kind: str, amplitude: np.ndarray, t: float, *, t0: float, period: float,
                    duty: float, omega: float) -> np.ndarray:
    """theta_ref(t) (rad, one per joint):
    step   amplitude for t >= t0 (Eq. 4.17);
    pulse  amplitude during the first duty*period of each period from t0 (the Appendix C
           pulse generator);
    sine   the half-wave sine max(0, amplitude sin(omega (t - t0))) of §4.7/§5;
    zero   0 (hold the rest position)."""
    if kind == "step":
        return step(t, amplitude, t0)
    if kind == "pulse":
        return pulse(t, amplitude, period, duty, t0)
    if kind == "sine":
        return half_wave_sine(t, amplitude, omega, t0).position
    if kind == "zero":
        return np.zeros(np.shape(amplitude))
    raise ConfigError(f"reference: expected one of {', '.join(REFERENCE_KINDS)}, got {kind!r}")
