"""What an unauthenticated sender may cost the External Mode server (issue 14): token buckets
per client and shared, and a log that a flood cannot fill.

    budget = Budget(per_client=(50.0, 32), shared=(200.0, 128))
    if budget.take(node_id): ...           # within its budget: queue the request
    limiter = LogLimiter(log, per_window=20, window_s=10.0)
    limiter.warning("... from node %d rejected", node)   # logged, or counted as suppressed
    limiter.flush()                         # one line for what a window suppressed

A client is the node id its messages claim (the ext/ topics are not signed: docs/link.md), so
a flood that claims many ids is held by the shared bucket, and one that claims a victim's id
takes only that id's unauthenticated budget: requests with a valid token are never budgeted.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import OrderedDict
from collections.abc import Callable

Clock = Callable[[], float]


class _Bucket:
    __slots__ = ("level", "stamp")

    def __init__(self, level: float, stamp: float) -> None:
        self.level, self.stamp = level, stamp


class Budget:
    """Token buckets (rate per s, burst): one per client, one shared by all clients; a request
    costs one token of each. At most `max_clients` client buckets are kept (the least recently
    used forgotten: a forgotten client starts again with a full burst, and the shared bucket
    still holds)."""

    def __init__(self, per_client: tuple[float, int] = (50.0, 32),
                 shared: tuple[float, int] = (200.0, 128), *, max_clients: int = 1024,
                 clock: Clock = time.monotonic) -> None:
        for name, (rate, burst) in (("per_client", per_client), ("shared", shared)):
            if not (rate > 0 and burst >= 1):
                raise ValueError(f"{name} budget: rate {rate} /s and burst {burst} must be > 0")
        self._per, self._shared_spec = per_client, shared
        self._clock = clock
        self._max = max_clients
        self._clients: OrderedDict[int, _Bucket] = OrderedDict()
        self._shared = _Bucket(float(shared[1]), clock())
        self._lock = threading.Lock()

    @staticmethod
    def _refill(b: _Bucket, spec: tuple[float, int], now: float) -> None:
        b.level = min(float(spec[1]), b.level + (now - b.stamp) * spec[0])
        b.stamp = now

    def take(self, client: int) -> bool:
        """Whether `client` may send one more request now (and the token taken if so)."""
        now = self._clock()
        with self._lock:
            b = self._clients.get(client)
            if b is None:
                b = self._clients[client] = _Bucket(float(self._per[1]), now)
                if len(self._clients) > self._max:
                    self._clients.popitem(last=False)
            else:
                self._clients.move_to_end(client)
                self._refill(b, self._per, now)
            self._refill(self._shared, self._shared_spec, now)
            if b.level < 1.0 or self._shared.level < 1.0:
                return False
            b.level -= 1.0
            self._shared.level -= 1.0
            return True


class LogLimiter:
    """At most `per_window` lines per `window_s` through `log`; the rest counted, and reported
    in one line by `flush` (call it now and then) once their window is over."""

    def __init__(self, log: logging.Logger, per_window: int = 20, window_s: float = 10.0,
                 clock: Clock = time.monotonic) -> None:
        self._log, self._per, self._window_s, self._clock = log, per_window, window_s, clock
        self._start = clock()
        self._lines = 0
        self.suppressed = 0  # lines not logged in the current window
        self._lock = threading.Lock()

    def _roll(self, now: float) -> int:
        """Start a new window if the current one is over; the count it suppressed."""
        if now - self._start < self._window_s:
            return 0
        dropped, self.suppressed, self._lines, self._start = self.suppressed, 0, 0, now
        return dropped

    def warning(self, fmt: str, *args: object) -> bool:
        """Log one warning line if the window has room; whether it was logged."""
        with self._lock:
            dropped = self._roll(self._clock())
            ok = self._lines < self._per
            if ok:
                self._lines += 1
            else:
                self.suppressed += 1
        self._report(dropped)
        if ok:
            self._log.warning(fmt, *args)
        return ok

    def flush(self) -> None:
        with self._lock:
            dropped = self._roll(self._clock())
        self._report(dropped)

    def _report(self, dropped: int) -> None:
        if dropped:
            self._log.warning("External Mode: %d more refused or malformed request(s) in %g s "
                              "not logged one by one (a flood?); see the counters", dropped,
                              self._window_s)
