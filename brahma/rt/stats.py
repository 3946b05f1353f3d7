"""Per-task timing records: preallocated sample rings, exact aggregates, and their summaries."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from brahma.rt.memory import prefaulted_zeros


@dataclass(frozen=True)
class ExecSummary:
    """Execution time of one task's steps, seconds. Percentiles are over the kept samples."""

    count: int
    min_s: float
    mean_s: float
    p99_s: float
    max_s: float


# Bin edges of a latency histogram (s): the 8 ms edge is the rig's watchdog (2 controller
# periods); the last bin holds everything from 100 ms on.
LATENCY_EDGES_S = (0.0, 50e-6, 100e-6, 200e-6, 500e-6, 1e-3, 2e-3, 4e-3, 8e-3, 16e-3, 32e-3,
                   100e-3)


def latency_histogram(samples_ns: np.ndarray) -> tuple[int, ...]:
    """Counts per bin of LATENCY_EDGES_S ([e_i, e_i+1), the last one open); negative samples
    (a step that started before its release) count in the first bin."""
    edges = np.asarray(LATENCY_EDGES_S) * 1e9
    idx = np.searchsorted(edges, np.asarray(samples_ns, dtype=np.float64), side="right") - 1
    return tuple(int(c) for c in np.bincount(np.clip(idx, 0, None), minlength=len(edges)))


@dataclass(frozen=True)
class LatencySummary:
    """Wake-up latency (start of the step minus its release time), seconds; `histogram`: counts
    per bin of LATENCY_EDGES_S over the kept samples."""

    count: int
    p50_s: float
    p99_s: float
    p999_s: float
    max_s: float
    histogram: tuple[int, ...] = ()


class TimingRecorder:
    """Execution times and latencies of one task, written by one thread in the loop.

    The last `capacity` samples are kept for percentiles; count, min, max and sum are exact over
    the whole run. Nothing is allocated per sample.
    """

    def __init__(self, capacity: int) -> None:
        if capacity < 1:
            raise ValueError(f"stats capacity must be >= 1, got {capacity}")
        self._capacity = capacity
        self._exec = prefaulted_zeros(capacity, dtype=np.int64)
        self._lat = prefaulted_zeros(capacity, dtype=np.int64)
        self.count = 0
        self.latency_count = 0
        self.exec_min_ns = 0
        self.exec_max_ns = 0
        self.exec_sum_ns = 0
        self.lat_max_ns = 0
        self.overruns = 0
        self.consecutive_overruns = 0
        self.max_consecutive_overruns = 0
        self.skipped = 0

    def add(self, exec_ns: int, latency_ns: int | None) -> None:
        """Record one step; `latency_ns` is None where there is no release time (as fast as
        possible)."""
        i = self.count % self._capacity
        self._exec[i] = exec_ns
        if self.count == 0 or exec_ns < self.exec_min_ns:
            self.exec_min_ns = exec_ns
        if exec_ns > self.exec_max_ns:
            self.exec_max_ns = exec_ns
        self.exec_sum_ns += exec_ns
        self.count += 1
        if latency_ns is not None:
            self._lat[self.latency_count % self._capacity] = latency_ns
            if latency_ns > self.lat_max_ns or self.latency_count == 0:
                self.lat_max_ns = latency_ns
            self.latency_count += 1

    def deadline(self, missed: bool) -> None:
        """Record whether the step just recorded missed its deadline."""
        if missed:
            self.overruns += 1
            self.consecutive_overruns += 1
            self.max_consecutive_overruns = max(self.max_consecutive_overruns,
                                                self.consecutive_overruns)
        else:
            self.consecutive_overruns = 0

    def exec_summary(self) -> ExecSummary | None:
        if self.count == 0:
            return None
        kept = self._exec[: min(self.count, self._capacity)]
        return ExecSummary(count=self.count, min_s=self.exec_min_ns * 1e-9,
                           mean_s=self.exec_sum_ns / self.count * 1e-9,
                           p99_s=float(np.percentile(kept, 99)) * 1e-9,
                           max_s=self.exec_max_ns * 1e-9)

    def latency_summary(self) -> LatencySummary | None:
        if self.latency_count == 0:
            return None
        kept = self._lat[: min(self.latency_count, self._capacity)]
        p50, p99, p999 = np.percentile(kept, [50, 99, 99.9])
        return LatencySummary(count=self.latency_count, p50_s=float(p50) * 1e-9,
                              p99_s=float(p99) * 1e-9, p999_s=float(p999) * 1e-9,
                              max_s=self.lat_max_ns * 1e-9, histogram=latency_histogram(kept))
