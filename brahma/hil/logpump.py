"""Moves tapped samples and parameter changes into the run log, off the real-time path.

The tasks write taps (never blocking); `LogPump.drain()` copies what is new in every tap and
every parameter change since the last call into the `RunLogWriter`, one `write_samples` block
per tap and drain (no Python work per sample). In a real-time run a background thread calls it
every `period_s` (and a status callback every `status_every_s`); in an as-fast-as-possible run
the executive calls it as a task, so nothing can be overwritten before it is read.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from brahma.hil.defaults import STATUS_EVERY_S
from brahma.logs import RunLogWriter
from brahma.rt.params import ParamServer
from brahma.rt.taps import TapSet
from brahma.rt.threads import NamedThread


class LogPump:
    """Drains `taps` and `params.change_log` into `writer` (None: drain and discard)."""

    def __init__(self, taps: TapSet, writer: RunLogWriter | None, params: ParamServer | None,
                 base_period_s: float, fields: dict[str, tuple[str, ...]] | None = None) -> None:
        self.taps = taps
        self.writer = writer
        self.params = params
        self.base_period_s = base_period_s
        self._cursors = dict.fromkeys(taps.names(), 0)
        self._handles = {}
        if writer is not None:
            for name in taps.names():
                n = taps[name].shape[0] if taps[name].shape else 1
                self._handles[name] = writer.add_signal(
                    name, (fields or {}).get(name) or n)
        self._param_cursor = 0
        self.samples = dict.fromkeys(taps.names(), 0)
        self.lost = dict.fromkeys(taps.names(), 0)
        self.dropped = 0  # refused by the writer (it fell behind)
        self.param_changes = 0
        self.param_changes_lost = 0  # fell out of the change log before they were drained
        self._lock = threading.Lock()  # one drain at a time (thread, task, final drain)
        self.error: BaseException | None = None  # what stopped the thread, if anything
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()

    def drain(self, tick: int | None = None, t: float | None = None, *,
              yield_gil: bool = False) -> int:
        """Copy everything new into the log; returns the samples handed to the writer (kept or
        dropped). `yield_gil`: release the GIL after each tap's block (the pump thread).
        (`tick`, `t` let the executive call it as a task's step.)"""
        with self._lock:
            n = self._drain_params()
            for name in self._cursors:
                r = self.taps[name].read_since(self._cursors[name])
                self._cursors[name] = r.cursor
                self.lost[name] += r.lost
                self.samples[name] += len(r)
                if self.writer is None or not len(r):
                    continue
                kept = self.writer.write_samples(self._handles[name], r.ticks, r.times,
                                                 r.values.reshape(len(r), -1))
                self.dropped += len(r) - kept
                n += len(r)
                if yield_gil:  # let the loop thread in between two taps' blocks
                    time.sleep(0)
            return n

    step = drain  # the executive's task interface: step(tick, t)

    def _drain_params(self) -> int:
        if self.params is None:
            return 0
        log = self.params.change_log
        end = len(log)
        if self._param_cursor < log.first:  # fell behind the kept changes (never, normally)
            self.param_changes_lost += log.first - self._param_cursor
        for rec in log[self._param_cursor:end]:
            if self.writer is not None:
                self.writer.write_param(rec.name, rec.version, rec.tick, rec.value,
                                        t=rec.tick * self.base_period_s)
            self.param_changes += 1
        self._param_cursor = end
        return 0

    # the background thread of a real-time run
    def start(self, period_s: float = 0.02, status: Callable[[], None] | None = None,
              status_every_s: float = STATUS_EVERY_S, drain: bool = True) -> None:
        """Start the thread: drain every `period_s` (unless `drain` is False: then the
        executive drains) and call `status` every `status_every_s` (0: never)."""
        if self._thread is not None:
            raise RuntimeError("the log pump is already running")
        self._stop.clear()
        self._thread = NamedThread(target=self._run, name="log pump", daemon=True,
                                        args=(period_s, status, status_every_s, drain))
        self._thread.start()

    def stop(self) -> None:
        """Stop the thread (if any) and drain what is left."""
        if self._thread is not None:
            self._stop.set()
            self._thread.join()
            self._thread = None
        self.drain()

    def _run(self, period_s: float, status: Callable[[], None] | None,
             status_every_s: float, drain: bool) -> None:
        next_status = time.monotonic() + status_every_s
        try:
            while not self._stop.wait(period_s):
                if drain:
                    self.drain(yield_gil=True)
                if status is not None and status_every_s > 0 and \
                        time.monotonic() >= next_status:
                    status()
                    next_status += status_every_s
        except Exception as exc:  # the target's boundary hook faults the run on it
            self.error = exc
