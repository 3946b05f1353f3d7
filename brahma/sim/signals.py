"""Open-loop input signals for scenarios: piecewise-constant vectors with known breakpoints, so
that a sampled-and-held input and the continuous one coincide when the breakpoints lie on the
sampling grid (the offline solver restarts at each breakpoint)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from brahma.errors import ConfigError

TIME_TOL = 1e-9  # s


@dataclass(frozen=True)
class PiecewiseConstant:
    """u(t) = values[k] for times[k] <= t < times[k+1] (and the last value after times[-1])."""

    times: np.ndarray  # (k,), strictly increasing, times[0] == 0
    values: np.ndarray  # (k, m)

    def __post_init__(self) -> None:
        t = np.asarray(self.times, dtype=float)
        v = np.atleast_2d(np.asarray(self.values, dtype=float))
        if t.ndim != 1 or len(t) == 0 or t[0] != 0 or np.any(np.diff(t) <= 0):
            raise ConfigError("signal: times must be strictly increasing and start at 0")
        if v.shape[0] != len(t) or not np.all(np.isfinite(v)):
            raise ConfigError(f"signal: expected {len(t)} finite rows of values, got {v.shape}")
        t.setflags(write=False)
        v.setflags(write=False)
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "values", v)

    @property
    def size(self) -> int:
        return self.values.shape[1]

    def __call__(self, t: float) -> np.ndarray:
        # a time within TIME_TOL of a switching time counts as at it: k*h rarely equals the
        # decimal switching time in binary floating point
        k = int(np.searchsorted(self.times, t + TIME_TOL, side="right")) - 1
        return self.values[max(k, 0)]

    def breakpoints(self, t_final: float) -> np.ndarray:
        """The switching times strictly inside (0, t_final)."""
        return self.times[(self.times > TIME_TOL) & (self.times < t_final - TIME_TOL)]
