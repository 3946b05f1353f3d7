"""Live execution-time and overrun figures of running tasks, for the External Mode monitor (the
thesis watched task execution with the RTOS tools, Fig. 5.20, spec §6).

The executive reports exact per-task timing when a run ends (`brahma.rt.RunResult`). While it
runs, `TimedTask` wraps a task and measures each step itself: execution time (start to end of the
step), wake-up latency and overruns against release times estimated from the steps (a release is
never after the start of its step, so the tick origin is taken as min(start - tick x period)),
and activations skipped (gaps in the ticks it is called with). Estimated releases can only be
late by the smallest latency seen, so overruns are, if anything, under-counted by that margin.
"""

from __future__ import annotations

from brahma.hil.external.protocol import TaskTiming
from brahma.rt.stats import TimingRecorder
from brahma.rt.task import Task
from brahma.rt.timing import now_ns


class TimedTask:
    """`task` with live timing; add it to the executive in its place, with the same divisor."""

    def __init__(self, task: Task, *, divisor: int, base_rate_hz: float,
                 name: str | None = None, window: int = 4096) -> None:
        if divisor < 1 or not base_rate_hz > 0:
            raise ValueError(f"divisor must be >= 1 and base_rate_hz > 0, got {divisor}, "
                             f"{base_rate_hz}")
        self.name = name or getattr(task, "name", None) or type(task).__name__
        self.divisor = divisor
        self.rate_hz = base_rate_hz / divisor
        self._task = task
        self._period_ns = round(1e9 / base_rate_hz)
        self._window = window
        self._new_run()

    def _new_run(self) -> None:
        self._rec = TimingRecorder(self._window)
        self._origin: int | None = None
        self._last_tick = -1

    def reset(self) -> None:
        """Forget the figures (call before a new run; a tick below the last one does it too)."""
        self._new_run()

    def step(self, tick: int, t: float) -> None:
        start = now_ns()
        self._task.step(tick, t)
        end = now_ns()
        if tick < self._last_tick:
            self._new_run()
        P, d, rec = self._period_ns, self.divisor, self._rec
        origin = start - tick * P
        if self._origin is None or origin < self._origin:
            self._origin = origin
        release = self._origin + tick * P
        rec.add(end - start, start - release)
        rec.deadline(end > release + d * P)
        if self._last_tick >= 0:
            rec.skipped += max(0, (tick - self._last_tick) // d - 1)
        self._last_tick = tick

    def timing(self) -> TaskTiming:
        """The figures so far (safe to call from another thread)."""
        rec = self._rec
        ex, lat = rec.exec_summary(), rec.latency_summary()
        return TaskTiming(self.name, self.rate_hz, runs=rec.count, overruns=rec.overruns,
                          skipped=rec.skipped,
                          exec_mean_s=ex.mean_s if ex else 0.0, exec_p99_s=ex.p99_s if ex else 0.0,
                          exec_max_s=ex.max_s if ex else 0.0,
                          latency_p99_s=lat.p99_s if lat else 0.0)
