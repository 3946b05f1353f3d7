"""Statistics of one received stream (one topic from one sender): loss, duplicates, reordering,
one-way latency; and the latency recorder that the link's round trips use too.

Clock: `time.monotonic_ns`, CLOCK_MONOTONIC on Linux (the executive's clock too). It is
system-wide and never stepped, so a send stamp taken in one process can be subtracted from an
arrival time taken in another process on the same host. CLOCK_REALTIME is not used: NTP or an
operator may step it, which would show up as fake latency. Between hosts the one-way latency has
no meaning with this clock; the ping/pong round trip (one clock) is the measure there.
"""

from __future__ import annotations

import enum
import threading
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from brahma.rt.stats import latency_histogram

DEFAULT_WINDOW = 1024
DEFAULT_CAPACITY = 8192


class Arrival(enum.Enum):
    """How a message's sequence number relates to what the stream delivered before."""

    FIRST = "first"  # the first message seen from this sender
    IN_ORDER = "in_order"  # highest seq + 1
    AFTER_GAP = "after_gap"  # above highest + 1: the seqs in between are counted lost
    LATE = "late"  # a seq counted lost that arrived after all: reordered, no longer lost
    DUPLICATE = "duplicate"  # a seq already delivered
    STALE = "stale"  # older than the window: cannot tell late from duplicate; dropped
    RESTART = "restart"  # seq not above the highest, stamp newer: the sender started over

    @property
    def deliver(self) -> bool:
        """Whether the message should reach the application at all."""
        return self not in (Arrival.DUPLICATE, Arrival.STALE)

    @property
    def newest(self) -> bool:
        """Whether the message is now the stream's latest value."""
        return self in (Arrival.FIRST, Arrival.IN_ORDER, Arrival.AFTER_GAP, Arrival.RESTART)


class LatencyRecorder:
    """Latencies in ns: exact count/min/max/mean over all samples, percentiles over the last
    `capacity` (a preallocated ring; nothing is allocated per sample)."""

    def __init__(self, capacity: int = DEFAULT_CAPACITY) -> None:
        if capacity < 1:
            raise ValueError(f"latency capacity must be >= 1, got {capacity}")
        self._ring = np.zeros(capacity, dtype=np.int64)
        self.count = 0
        self._min = 0
        self._max = 0
        self._sum = 0

    def add(self, ns: int) -> None:
        self._ring[self.count % len(self._ring)] = ns
        if self.count == 0 or ns < self._min:
            self._min = ns
        if self.count == 0 or ns > self._max:
            self._max = ns
        self._sum += ns
        self.count += 1

    @property
    def capacity(self) -> int:
        return len(self._ring)

    def samples_ns(self) -> np.ndarray:
        """The kept samples (a copy), oldest first."""
        n, cap = self.count, len(self._ring)
        if n <= cap:
            return self._ring[:n].copy()
        i = n % cap
        return np.concatenate((self._ring[i:], self._ring[:i]))

    def summary(self) -> dict[str, Any]:
        """count, and min/mean/p50/p90/p99/p99.9/max in seconds (None without samples)."""
        return self.frozen().summary()

    def histogram(self) -> tuple[int, ...]:
        """Counts per bin of `brahma.rt.stats.LATENCY_EDGES_S` over the kept samples."""
        return latency_histogram(self.samples_ns())

    def frozen(self) -> _LatencySnapshot:
        """The figures as of now (a copy: cheap, for under a writer's lock; `summary` of it
        does the sorting outside the lock)."""
        return _LatencySnapshot(self.count, self._min, self._max, self._sum, self.samples_ns())


@dataclass(frozen=True)
class _LatencySnapshot:
    count: int
    min_ns: int
    max_ns: int
    sum_ns: int
    samples: np.ndarray

    def summary(self) -> dict[str, Any]:
        out: dict[str, Any] = {"count": self.count}
        keys = ("min_s", "mean_s", "p50_s", "p90_s", "p99_s", "p999_s", "max_s")
        if self.count == 0:
            return out | dict.fromkeys(keys)
        p50, p90, p99, p999 = np.percentile(self.samples, [50, 90, 99, 99.9])
        values = (self.min_ns, self.sum_ns / self.count, p50, p90, p99, p999, self.max_ns)
        return out | {k: float(v) * 1e-9 for k, v in zip(keys, values, strict=True)}


class LinkStats:
    """Receive-side statistics of one stream: one topic from one sending node.

    `window` bounds the memory of missing sequence numbers: a seq more than `window` below the
    highest one seen is `STALE`. Written by the thread that delivers messages; read by any
    (`snapshot`). A short lock keeps the two consistent.
    """

    def __init__(self, window: int = DEFAULT_WINDOW, capacity: int = DEFAULT_CAPACITY) -> None:
        if window < 1:
            raise ValueError(f"sequence window must be >= 1, got {window}")
        self.window = window
        self.latency = LatencyRecorder(capacity)
        self.received = 0  # every decoded message of the stream, duplicates included
        self.delivered = 0
        self.lost = 0  # sequence numbers skipped and (so far) never seen
        self.duplicates = 0
        self.reordered = 0  # arrived after a higher seq (each was counted lost until then)
        self.stale = 0
        self.restarts = 0
        self.last_seq: int | None = None  # highest seq of the current run of the sender
        self._top_stamp = 0
        self._missing_order: deque[int] = deque()
        self._missing: set[int] = set()
        self._lock = threading.Lock()

    def record(self, seq: int, stamp_ns: int, recv_ns: int) -> Arrival:
        """Account one arrival; `recv_ns - stamp_ns` is its one-way latency."""
        with self._lock:
            self.received += 1
            arrival = self._classify(seq, stamp_ns)
            if arrival.deliver:
                self.delivered += 1
                self.latency.add(recv_ns - stamp_ns)
            return arrival

    def _classify(self, seq: int, stamp_ns: int) -> Arrival:
        top = self.last_seq
        if top is None or (seq <= top and seq not in self._missing and stamp_ns > self._top_stamp):
            if top is not None:
                self.restarts += 1
                self._missing.clear()
                self._missing_order.clear()
            self._advance(seq, stamp_ns)
            return Arrival.FIRST if top is None else Arrival.RESTART
        if seq > top:
            gap = seq - top - 1
            if gap:
                self.lost += gap
                for s in range(max(top + 1, seq - self.window), seq):
                    self._missing.add(s)
                    self._missing_order.append(s)
            self._advance(seq, stamp_ns)
            return Arrival.AFTER_GAP if gap else Arrival.IN_ORDER
        if seq in self._missing:
            self._missing.discard(seq)
            self.lost -= 1
            self.reordered += 1
            return Arrival.LATE
        if top - seq < self.window:
            self.duplicates += 1
            return Arrival.DUPLICATE
        self.stale += 1
        return Arrival.STALE

    def _advance(self, seq: int, stamp_ns: int) -> None:
        self.last_seq, self._top_stamp = seq, stamp_ns
        floor = seq - self.window
        while self._missing_order and self._missing_order[0] < floor:
            self._missing.discard(self._missing_order.popleft())  # stays counted as lost

    def snapshot(self) -> dict[str, Any]:
        """Counters and the one-way latency summary, JSON-ready. The lock is held only to
        copy: the percentiles are computed outside it, so the delivering thread (a real-time
        servo's) never waits for them (it waited 12-26 ms once: numpy's first percentile call
        imports numpy.ma, the controller node's start-up watchdog trip)."""
        with self._lock:
            out = {"received": self.received, "delivered": self.delivered, "lost": self.lost,
                   "duplicates": self.duplicates, "reordered": self.reordered,
                   "stale": self.stale, "restarts": self.restarts, "last_seq": self.last_seq}
            latency = self.latency.frozen()
        return out | {"latency": latency.summary()}
