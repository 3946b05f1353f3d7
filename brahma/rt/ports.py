"""Mailboxes: the explicit, thread-safe data ports between tasks (latest value, tick written).

Between tasks in separate threads the reader sees whatever was written last. The tick stamped on
each value makes the resulting lag visible: `read_at(tick)` records reader tick minus written
tick (in base ticks) in the mailbox's lag statistics.
"""

from __future__ import annotations

import itertools
import threading
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

import numpy as np

T = TypeVar("T")


@dataclass(frozen=True, slots=True)
class Sample(Generic[T]):
    """A value as written: the value, the tick it was written at, and the write count (1, 2...)."""

    value: T
    tick: int
    seq: int


@dataclass(frozen=True)
class LagSummary:
    """Reader tick minus written tick over all `read_at` calls, in base ticks."""

    count: int
    min_ticks: int
    max_ticks: int
    mean_ticks: float
    histogram: dict[int, int]


def _frozen(value: Any) -> Any:
    """Arrays are copied and made read-only, so neither side can change the other's data."""
    if isinstance(value, np.ndarray):
        a = value.copy()
        a.flags.writeable = False
        return a
    return value


class Mailbox(Generic[T]):
    """Latest-value port. Writes swap one reference (atomic); readers never block the writer."""

    def __init__(self, name: str, initial: T | None = None, initial_tick: int = -1) -> None:
        self.name = name
        self._seq = itertools.count(1)
        self._latest: Sample[T] | None = (
            None if initial is None else Sample(_frozen(initial), initial_tick, 0))
        self._lag_lock = threading.Lock()
        self._lags: dict[int, int] = {}

    def write(self, value: T, tick: int) -> None:
        """Publish `value` as written at base tick `tick`."""
        self._latest = Sample(_frozen(value), tick, next(self._seq))

    def read(self) -> Sample[T] | None:
        """The latest sample, or None if nothing was written and there is no initial value."""
        return self._latest

    def read_at(self, tick: int) -> Sample[T]:
        """The latest sample, read at base tick `tick`; records the lag. Raises if empty."""
        s = self._latest
        if s is None:
            raise LookupError(f"mailbox {self.name!r} is empty (no write and no initial value)")
        lag = tick - s.tick
        with self._lag_lock:
            self._lags[lag] = self._lags.get(lag, 0) + 1
        return s

    def lag_summary(self) -> LagSummary | None:
        """Lag statistics of the `read_at` calls so far, or None if there were none."""
        with self._lag_lock:
            hist = dict(sorted(self._lags.items()))
        if not hist:
            return None
        n = sum(hist.values())
        return LagSummary(count=n, min_ticks=min(hist), max_ticks=max(hist),
                          mean_ticks=sum(k * c for k, c in hist.items()) / n, histogram=hist)
