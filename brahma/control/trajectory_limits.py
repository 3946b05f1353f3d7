"""The shortest smooth move that keeps the armature voltages within ±u_max (§4.7 design note).

§4.7: "the trajectory generator must be smooth enough that the control signal does not
saturate, or the controller must be redesigned with smaller eigenvalues". For a move of
per-joint amplitudes Δθ from the operating point (a minimum-jerk or sigmoid profile of
duration T, `brahma.control.references`), `fastest_duration` finds the smallest T whose
unsaturated linear closed loop (Eq. 4.8, exact matrix exponential, `linear_response`) keeps
max_t |u0 + u(t)| <= u_max, u0 being the holding voltage of the operating point.

Method: the peak voltage is evaluated by simulation; it decreases with T (checked by the tests
on the thesis's hand), so the search doubles T from `t_start` until the move is feasible and
then bisects between the last infeasible and the first feasible duration. A plain step (T -> 0)
is checked first: with integral action the reference enters through the integrators only, so u
stays continuous even for a step, and a small enough step is already feasible (duration 0).

Sampling: the reference is held over each interval of the grid dt at its value at the
interval's midpoint, a second-order (midpoint-rule) approximation of the continuous move; the
result is the peak of |u| on the grid. Both errors are O(dt^2).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from brahma.control.augmented import AugmentedSystem, closed_loop
from brahma.control.references import minimum_jerk, sigmoid
from brahma.control.response import linear_response

Profile = Literal["minimum_jerk", "sigmoid"]
PROFILES = ("minimum_jerk", "sigmoid")


@dataclass(frozen=True)
class DurationSearch:
    """Result of `fastest_duration`.

    duration: shortest feasible duration found (s); 0.0 when a step already respects the limit.
    peak_voltage: max |u| at `duration` (V). faster_duration / faster_peak_voltage: the
    longest duration found infeasible (the bracket's lower end; 0.0 = the step) and its peak,
    None when the step is feasible. step_peak_voltage: max |u| for the step.
    evaluations: simulations run.
    """

    duration: float
    peak_voltage: float
    faster_duration: float | None
    faster_peak_voltage: float | None
    step_peak_voltage: float
    u_max: float
    profile: str
    evaluations: int


def move_reference(t, move, duration: float, *, profile: Profile = "minimum_jerk",
                   t0: float = 0.0) -> np.ndarray:
    """θ_ref(t) (len(t) x m) of the move: from 0 to `move` over `duration` starting at t0;
    duration 0 gives the step at t0."""
    move = np.asarray(move, dtype=float)
    t = np.asarray(t, dtype=float)
    if duration == 0.0:
        return np.multiply.outer((t >= t0).astype(float), move)
    if profile == "minimum_jerk":
        return minimum_jerk(t, np.zeros_like(move), move, duration, t0).position
    if profile == "sigmoid":
        return sigmoid(t, np.zeros_like(move), move, duration, t0).position
    raise ValueError(f"profile must be one of {PROFILES}, got {profile!r}")


def _settle_horizon(aug: AugmentedSystem, K: np.ndarray) -> float:
    """10 time constants of the slowest closed-loop eigenvalue (e^-10 of it is left)."""
    slowest = float(np.min(np.abs(np.linalg.eigvals(closed_loop(aug, K)).real)))
    if slowest <= 0.0:
        raise ValueError("the closed loop A' + B'K is not asymptotically stable")
    return 10.0 / slowest


def simulate_move(aug: AugmentedSystem, K: np.ndarray, move, duration: float, *,
                  profile: Profile = "minimum_jerk", dt: float = 5e-4,
                  settle: float | None = None,
                  u_offset=None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(t, θ_ref, states [x; z], u0 + u) of the unsaturated linear closed loop for the move,
    over duration + settle (default `_settle_horizon`), on the grid dt (module docstring)."""
    if not (np.isfinite(duration) and duration >= 0.0):
        raise ValueError(f"duration must be >= 0 s, got {duration}")
    if not (np.isfinite(dt) and dt > 0.0):
        raise ValueError(f"dt must be positive, got {dt}")
    move = np.asarray(move, dtype=float)
    if move.shape != (aug.m,):
        raise ValueError(f"move must have one amplitude per tracked output ({aug.m}), "
                         f"got shape {move.shape}")
    settle = _settle_horizon(aug, K) if settle is None else float(settle)
    n = int(np.ceil((duration + settle) / dt))
    t = np.arange(n + 1) * dt
    # the step switches at t = 0 exactly; a smooth move is sampled at interval midpoints
    ref = move_reference(t if duration == 0.0 else t + dt / 2, move, duration, profile=profile)
    xa, u = linear_response(aug, K, t, ref)
    if u_offset is not None:
        u = u + np.asarray(u_offset, dtype=float)
    return t, move_reference(t, move, duration, profile=profile), xa, u


def peak_voltage(aug: AugmentedSystem, K: np.ndarray, move, duration: float, **kwargs) -> float:
    """max_t max_i |u0_i + u_i(t)| (V) of the move (`simulate_move` arguments)."""
    return float(np.max(np.abs(simulate_move(aug, K, move, duration, **kwargs)[3])))


def fastest_duration(move, aug: AugmentedSystem, K: np.ndarray, *, u_max: float = 10.0,
                     profile: Profile = "minimum_jerk", u_offset=None, dt: float = 5e-4,
                     settle: float | None = None, rel_tol: float = 1e-3, t_start: float = 0.05,
                     t_limit: float = 60.0) -> DurationSearch:
    """Shortest duration of the move (per-joint amplitudes, rad) with max |u0 + u| <= u_max.

    aug, K: the augmented system (Eq. 4.5) and gain (u = +K [x; z]). The bracket is refined
    until its width is below rel_tol times the returned duration. Raises ValueError when even
    t_limit seconds exceed the limit (e.g. the holding voltage u0 alone is beyond it).
    """
    if profile not in PROFILES:
        raise ValueError(f"profile must be one of {PROFILES}, got {profile!r}")
    if not (u_max > 0.0):
        raise ValueError(f"u_max must be positive, got {u_max}")
    if not (0.0 < rel_tol < 1.0) or not (0.0 < t_start <= t_limit):
        raise ValueError("need 0 < rel_tol < 1 and 0 < t_start <= t_limit")
    settle = _settle_horizon(aug, K) if settle is None else float(settle)
    evaluations = 0

    def peak(T: float) -> float:
        nonlocal evaluations
        evaluations += 1
        return peak_voltage(aug, K, move, T, profile=profile, dt=dt, settle=settle,
                            u_offset=u_offset)

    step_peak = peak(0.0)
    if step_peak <= u_max:
        return DurationSearch(0.0, step_peak, None, None, step_peak, u_max, profile, evaluations)
    lo, p_lo = 0.0, step_peak
    hi = t_start
    p_hi = peak(hi)
    while p_hi > u_max:
        lo, p_lo = hi, p_hi
        hi *= 2.0
        if hi > t_limit:
            raise ValueError(f"no duration up to {t_limit} s keeps |u| <= {u_max} V "
                             f"(peak {p_hi:.3g} V at {lo:.3g} s)")
        p_hi = peak(hi)
    while hi - lo > rel_tol * hi:
        mid = 0.5 * (lo + hi)
        p_mid = peak(mid)
        if p_mid <= u_max:
            hi, p_hi = mid, p_mid
        else:
            lo, p_lo = mid, p_mid
    return DurationSearch(hi, p_hi, lo, p_lo, step_peak, u_max, profile, evaluations)
