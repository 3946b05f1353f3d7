"""Lag between two responses on one time grid, by cross-correlation (thesis §5.5, Fig. 5.27: the
phase lag of the hybrid HIL's theta5 and theta4 against the classical HIL's), and the small
analysis helpers the HIL experiments use to explain it.

    est = cross_correlation_lag(classical, hybrid, dt=1e-3)    # hybrid behind: est.lag_s > 0
    est.lag_s * 1e3                                            # ms, sub-sample

The lag is the shift d maximising the correlation coefficient r(d) of the overlapping parts of
the two signals, pairs (x[n], y[n + d]) (y delayed by d samples peaks at +d). Each overlap is
normalized by its own means and variances, computed from the cross-correlation sum
sum_n y[n + d] x[n] and running sums: so an offset between the signals, a gain, or a rest level
that the overlap cuts off does not bias the peak towards d = 0, as it does for the plain
correlation of globally mean-removed signals. The integer peak is refined by the vertex of the
parabola through r(d-1), r(d), r(d+1), which resolves fractions of a sample when the peak is
smooth (signals well oversampled, as closed-loop responses at 1 kHz are).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from scipy.signal import correlate


@dataclass(frozen=True)
class LagEstimate:
    """The lag of `delayed` behind `reference` (positive: `delayed` comes later).

    lag_s, lag_samples: the sub-sample estimate (parabolic vertex); peak_samples: the integer
    maximum of the correlation; coefficient: the normalized correlation there (1 = same shape);
    interpolated: False when the peak sat on the edge of the search window (lag_samples is then
    the integer peak, and the true lag may lie outside the window)."""

    lag_s: float
    lag_samples: float
    peak_samples: int
    coefficient: float
    interpolated: bool
    dt: float

    @property
    def lag_ms(self) -> float:
        return self.lag_s * 1e3


def parabolic_vertex(c_minus: float, c_0: float, c_plus: float) -> float:
    """Offset in (-0.5, 0.5) of the vertex of the parabola through (-1, c_minus), (0, c_0),
    (1, c_plus), where c_0 is the largest of the three (0 for a flat top)."""
    denom = c_minus - 2.0 * c_0 + c_plus
    if denom >= 0.0:  # not a strict maximum: no curvature to interpolate
        return 0.0
    return 0.5 * (c_minus - c_plus) / denom


def cross_correlation_lag(reference: np.ndarray, delayed: np.ndarray, dt: float, *,
                          max_lag_s: float | None = None) -> LagEstimate:
    """Lag of `delayed` behind `reference` (module docstring); both sampled every `dt` seconds
    on the same grid. `max_lag_s` bounds the search (default: a quarter of the window)."""
    x = np.asarray(reference, dtype=float)
    y = np.asarray(delayed, dtype=float)
    if x.ndim != 1 or x.shape != y.shape or x.size < 3:
        raise ValueError(f"cross_correlation_lag: expected two 1-D signals of the same length "
                         f">= 3, got shapes {x.shape} and {y.shape}")
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"cross_correlation_lag: dt must be a positive time step, got {dt!r}")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise ValueError("cross_correlation_lag: the signals must be finite")
    n = x.size
    x = x - x.mean()  # r(d) does not depend on it; it keeps the sums well conditioned
    y = y - y.mean()
    max_lag = n // 4 if max_lag_s is None else int(np.floor(max_lag_s / dt + 1e-9))
    max_lag = max(1, min(max_lag, n - 3))
    r = overlap_correlation(x, y, max_lag)  # r[i]: lag i - max_lag
    if not np.any(np.isfinite(r)):
        raise ValueError("cross_correlation_lag: a constant signal has no lag")
    i = int(np.nanargmax(r))
    interpolated = 0 < i < r.size - 1 and bool(np.isfinite(r[i - 1]) and np.isfinite(r[i + 1]))
    frac = parabolic_vertex(r[i - 1], r[i], r[i + 1]) if interpolated else 0.0
    lag = (i - max_lag) + frac
    return LagEstimate(lag_s=lag * dt, lag_samples=lag, peak_samples=i - max_lag,
                       coefficient=float(r[i]), interpolated=interpolated, dt=float(dt))


def overlap_correlation(x: np.ndarray, y: np.ndarray, max_lag: int) -> np.ndarray:
    """r(d) for d = -max_lag..max_lag: the correlation coefficient of x[n] and y[n + d] over the
    samples where both exist (NaN where either part is constant)."""
    n = x.size
    c = correlate(y, x, mode="full", method="auto")[n - 1 - max_lag:n + max_lag]
    d = np.arange(-max_lag, max_lag + 1)
    m = n - np.abs(d)
    # overlap of x: [max(0, -d), n - max(0, d)); of y: [max(0, d), n - max(0, -d))
    x_lo, x_hi = np.maximum(0, -d), n - np.maximum(0, d)
    y_lo, y_hi = np.maximum(0, d), n - np.maximum(0, -d)

    def sums(v: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s1 = np.concatenate(([0.0], np.cumsum(v)))
        s2 = np.concatenate(([0.0], np.cumsum(v * v)))
        return s1[hi] - s1[lo], s2[hi] - s2[lo]

    sx, sxx = sums(x, x_lo, x_hi)
    sy, syy = sums(y, y_lo, y_hi)
    cov = c - sx * sy / m
    var = (sxx - sx * sx / m) * (syy - sy * sy / m)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(var > 0, cov / np.sqrt(np.where(var > 0, var, 1.0)), np.nan)


def rms(a: np.ndarray) -> float:
    """Root mean square of `a`."""
    a = np.asarray(a, dtype=float)
    return float(np.sqrt(np.mean(a * a)))


def histogram_mean(histogram: Mapping[int, int]) -> float:
    """Mean of an integer histogram {value: count} (e.g. a Mailbox's lag in ticks)."""
    total = sum(histogram.values())
    if total == 0:
        raise ValueError("histogram_mean: empty histogram")
    return sum(k * v for k, v in histogram.items()) / total


def hold_delay_s(period_ticks: int, tick_s: float) -> float:
    """Mean age of a sample-and-hold value read every tick: a value refreshed every
    `period_ticks` ticks is (period_ticks - 1)/2 ticks old on average."""
    if period_ticks < 1:
        raise ValueError(f"hold_delay_s: period must be >= 1 tick, got {period_ticks}")
    return 0.5 * (period_ticks - 1) * tick_s
