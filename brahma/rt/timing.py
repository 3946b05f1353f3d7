"""Absolute-deadline waiting: sleep until shortly before the deadline, then a short spin."""

from __future__ import annotations

import threading
import time

now_ns = time.perf_counter_ns
"""The executive's clock (CLOCK_MONOTONIC on Linux), in integer nanoseconds."""

_MAX_SLEEP_NS = 20_000_000  # sleep in slices of at most 20 ms so a stop request is seen promptly


def wait_until(deadline_ns: int, spin_ns: int, stop: threading.Event) -> int:
    """Wait until `deadline_ns` (absolute, `now_ns` clock); return the time of wake-up.

    Sleeps until `spin_ns` before the deadline, then spins on the clock for the rest, so the
    CPU is busy for at most about `spin_ns` per wait (never a 100 % spin). Returns early, before
    the deadline, if `stop` is set while sleeping.
    """
    while True:
        now = now_ns()
        remaining = deadline_ns - now - spin_ns
        if remaining <= 0:
            break
        if stop.is_set():
            return now
        time.sleep(min(remaining, _MAX_SLEEP_NS) * 1e-9)
    while now < deadline_ns:
        now = now_ns()
    return now
