"""Signal taps: named signals written from tasks into preallocated rings, read without blocking.

One writer (a task) and any number of readers (logging, the host link). The writer never waits
and never allocates: it fills the next slot, then publishes it by advancing a counter. A reader
copies the samples it has not seen (`read_since(cursor)`), checks afterwards which of them the
writer may have overwritten meanwhile, and reports those (and any older ones) as lost.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from brahma.rt.memory import prefaulted_zeros


@dataclass(frozen=True)
class TapRead:
    """Samples read from a tap: ticks (int64), times (s), values (n, *shape); `cursor` for the
    next call; `lost` samples that were overwritten before this reader got them."""

    ticks: np.ndarray
    times: np.ndarray
    values: np.ndarray
    cursor: int
    lost: int

    def __len__(self) -> int:
        return len(self.ticks)


class Tap:
    """A ring of the last `capacity` kept samples of one signal (scalar or fixed-size vector).

    decimation: keep every decimation-th write (the 1st, (1+d)-th, ...), drop the others.
    A cursor counts kept samples: 0 is the first sample ever kept.
    """

    def __init__(self, name: str, shape: tuple[int, ...] = (), decimation: int = 1,
                 capacity: int = 4096) -> None:
        if decimation < 1 or capacity < 1:
            raise ValueError(f"tap {name!r}: decimation and capacity must be >= 1, got "
                             f"{decimation} and {capacity}")
        if len(shape) > 1:
            raise ValueError(f"tap {name!r}: a scalar () or vector (n,) shape, got {shape}")
        self.name = name
        self.shape = tuple(shape)
        self.decimation = decimation
        self.capacity = capacity
        slots = capacity + 1  # one spare slot: the one the writer may be filling during a read
        self._slots = slots
        self._ticks = prefaulted_zeros(slots, dtype=np.int64)
        self._times = prefaulted_zeros(slots, dtype=np.float64)
        self._values = prefaulted_zeros((slots, *self.shape), dtype=np.float64)
        self._writes = 0  # calls to write, kept or not
        self._count = 0  # kept samples published

    def write(self, tick: int, t: float, value: float | np.ndarray) -> None:
        """Record `value` at (tick, t); every decimation-th call is kept."""
        n = self._writes
        self._writes = n + 1
        if n % self.decimation:
            return
        if self.shape and np.shape(value) != self.shape:
            raise ValueError(f"tap {self.name!r}: value of shape {np.shape(value)}, "
                             f"expected {self.shape}")
        c = self._count
        i = c % self._slots
        self._ticks[i] = tick
        self._times[i] = t
        self._values[i] = value
        self._count = c + 1  # publish after the slot is complete

    @property
    def count(self) -> int:
        """Samples kept so far (the cursor just after the newest)."""
        return self._count

    def read_since(self, cursor: int) -> TapRead:
        """Samples kept at cursor, cursor+1, ... up to now; never blocks the writer."""
        if cursor < 0:
            raise ValueError(f"tap {self.name!r}: cursor must be >= 0, got {cursor}")
        end = self._count
        if cursor > end:
            raise ValueError(f"tap {self.name!r}: cursor {cursor} is ahead of the tap ({end})")
        start = max(cursor, end - self.capacity)
        idx = np.arange(start, end) % self._slots
        ticks, times, values = self._ticks[idx], self._times[idx], self._values[idx]
        # the writer may have moved on while we copied: slots of samples older than
        # (count now - capacity) may hold newer data, so drop those samples
        valid = min(max(start, self._count - self.capacity), end)
        k = valid - start
        return TapRead(ticks=ticks[k:], times=times[k:], values=values[k:], cursor=end,
                       lost=max(0, valid - cursor))


class TapSet:
    """The named taps of a system."""

    def __init__(self) -> None:
        self._taps: dict[str, Tap] = {}

    def add(self, name: str, shape: tuple[int, ...] = (), decimation: int = 1,
            capacity: int = 4096) -> Tap:
        if name in self._taps:
            raise ValueError(f"a tap named {name!r} already exists")
        tap = Tap(name, shape, decimation, capacity)
        self._taps[name] = tap
        return tap

    def __getitem__(self, name: str) -> Tap:
        try:
            return self._taps[name]
        except KeyError:
            raise KeyError(f"no tap named {name!r}; known: {sorted(self._taps)}") from None

    def __contains__(self, name: str) -> bool:
        return name in self._taps

    def names(self) -> list[str]:
        return list(self._taps)
