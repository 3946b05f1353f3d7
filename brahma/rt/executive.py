"""The periodic multi-rate executive (spec §6: periodic tasks at fixed rates on an RTOS).

Tasks run at integer divisors of a base tick (default 1 kHz). Two modes: "synchronous" (one
thread, deterministic order) and "multitask" (one thread per task, each with its own period and
absolute deadlines: the thesis's split of simulation and encoder-read/control into separate tasks,
§6). `realtime=False` runs synchronous mode as fast as possible with the same order and the same
tick/time values, so its outputs are identical to a real-time run.

    ex = Executive(ExecutiveConfig(base_rate_hz=1000), params=server)
    ex.add_task(plant)                       # every tick
    ex.add_task(controller, divisor=4)       # 250 Hz
    ex.add_safe_state(lambda status: dac.zero())
    result = ex.run(duration_s=4.0)
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Literal

from brahma.rates import BASE_RATE_HZ
from brahma.rt.loops import BoundaryHook, LoopConfig, RunState, sync_loop, task_loop
from brahma.rt.params import ParamServer
from brahma.rt.result import FaultInfo, RunResult, RunStatus, TaskReport
from brahma.rt.rtsetup import (
    Applied,
    RtReport,
    RtSettings,
    apply_process,
    apply_thread,
    restore_process,
    restore_thread,
)
from brahma.rt.stats import TimingRecorder
from brahma.rt.task import OverrunPolicy, Task, TaskSpec
from brahma.rt.threads import NamedThread
from brahma.rt.timing import now_ns
from brahma.rt.trace import TaskTrace

Mode = Literal["synchronous", "multitask"]
SafeStateHook = Callable[[RunStatus], None]


@dataclass(frozen=True)
class ExecutiveConfig:
    """How the executive runs.

    base_rate_hz: the base tick rate; task rates are base_rate_hz / divisor.
    realtime: False = as fast as possible (synchronous mode only): no sleeping, no deadlines.
    spin_s: the wait sleeps until this long before a release, then spins.
    start_delay_s: time from the start of the run to tick 0 (threads get ready meanwhile).
    stats_capacity: samples kept per task for percentiles (aggregates are exact regardless).
    trace_capacity: steps kept per task in the trace ring; 0 = no trace.
    join_timeout_s: how long to wait for task threads to stop before reporting a fault.
    """

    base_rate_hz: float = BASE_RATE_HZ
    mode: Mode = "synchronous"
    realtime: bool = True
    overrun: OverrunPolicy = field(default_factory=OverrunPolicy)
    rt: RtSettings = field(default_factory=RtSettings)
    spin_s: float = 150e-6
    start_delay_s: float = 0.01
    stats_capacity: int = 1 << 18
    trace_capacity: int = 0
    join_timeout_s: float = 2.0

    def __post_init__(self) -> None:
        if not self.base_rate_hz > 0:
            raise ValueError(f"base_rate_hz must be > 0, got {self.base_rate_hz}")
        if self.mode not in ("synchronous", "multitask"):
            raise ValueError(f"mode must be 'synchronous' or 'multitask', got {self.mode!r}")
        if not self.realtime and self.mode != "synchronous":
            raise ValueError("as fast as possible (realtime=False) needs mode='synchronous': "
                             "separate threads without a clock have no defined order")
        if self.spin_s < 0 or self.start_delay_s < 0:
            raise ValueError("spin_s and start_delay_s must be >= 0")
        if self.stats_capacity < 1 or self.trace_capacity < 0:
            raise ValueError("stats_capacity must be >= 1 and trace_capacity >= 0")

    @property
    def base_period_ns(self) -> int:
        return round(1e9 / self.base_rate_hz)

    @property
    def base_period_s(self) -> float:
        return self.base_period_ns * 1e-9


class Executive:
    """Holds the tasks and hooks; `run` makes a fresh per-run state each time."""

    def __init__(self, config: ExecutiveConfig | None = None,
                 params: ParamServer | None = None) -> None:
        self.config = config or ExecutiveConfig()
        self.params = params
        self._specs: list[TaskSpec] = []
        self._tasks: list[Task] = []
        self._hooks: list[BoundaryHook] = [] if params is None else [params.apply_pending]
        self._safe: list[SafeStateHook] = []
        self._stop = threading.Event()
        self._running = threading.Lock()

    # ---- building
    def add_task(self, task: Task, divisor: int = 1, offset: int = 0, name: str | None = None,
                 priority: int | None = None) -> TaskSpec:
        """Run `task.step(tick, t)` at base ticks k >= offset with (k - offset) % divisor == 0.

        In synchronous mode tasks due at the same tick run in the order they were added.
        """
        if not callable(getattr(task, "step", None)):
            raise TypeError(f"a task needs a step(tick, t) method, got {type(task).__name__}")
        spec = TaskSpec(name=name or getattr(task, "name", None) or type(task).__name__,
                        divisor=divisor, offset=offset, priority=priority)
        if any(s.name == spec.name for s in self._specs):
            raise ValueError(f"a task named {spec.name!r} was already added")
        self._specs.append(spec)
        self._tasks.append(task)
        return spec

    def add_boundary_hook(self, hook: BoundaryHook) -> None:
        """`hook(tick)` runs at every tick boundary before the tasks (synchronous mode), or
        before each step of the fastest task, in its thread (multi-task mode)."""
        self._hooks.append(hook)

    def add_safe_state(self, hook: SafeStateHook) -> None:
        """`hook(status)` runs once at the end of every run, whatever the status, after all task
        steps have ended (e.g. drive the outputs to 0 V)."""
        self._safe.append(hook)

    @property
    def tasks(self) -> tuple[TaskSpec, ...]:
        return tuple(self._specs)

    # ---- running
    def request_stop(self) -> None:
        """Thread-safe: end the run after the current tick (a run not yet started ends at
        once). Cleared when the run returns."""
        self._stop.set()

    @property
    def running(self) -> bool:
        return self._running.locked()

    def run(self, ticks: int | None = None, duration_s: float | None = None) -> RunResult:
        """Run for `ticks` base ticks (0..ticks-1), or `duration_s` seconds of ticks, or until
        `request_stop()` if both are None. Returns the run's result; never raises for a fault
        in a task (see `RunResult.status` and `.fault`)."""
        if not self._specs:
            raise ValueError("the executive has no tasks")
        if ticks is not None and duration_s is not None:
            raise ValueError("give ticks or duration_s, not both")
        if ticks is None and duration_s is not None:
            if duration_s < 0:
                raise ValueError(f"duration_s must be >= 0, got {duration_s}")
            ticks = round(duration_s * self.config.base_rate_hz)
        if ticks is not None and ticks < 0:
            raise ValueError(f"ticks must be >= 0, got {ticks}")
        if not self._running.acquire(blocking=False):
            raise RuntimeError("the executive is already running")
        try:
            return self._run(ticks)
        finally:
            self._stop.clear()
            self._running.release()

    def _state(self, n_ticks: int | None) -> RunState:
        cfg = self.config
        cap = cfg.stats_capacity
        if n_ticks is not None:
            cap = max(1, min(cap, n_ticks))
        trace = None
        if cfg.trace_capacity > 0:
            trace = TaskTrace([s.name for s in self._specs], cfg.trace_capacity,
                              f"brahma rt executive ({cfg.mode})")
        loop_cfg = LoopConfig(base_period_ns=cfg.base_period_ns, realtime=cfg.realtime,
                              spin_ns=round(cfg.spin_s * 1e9), overrun=cfg.overrun, rt=cfg.rt)
        return RunState(cfg=loop_cfg, specs=tuple(self._specs), tasks=tuple(self._tasks),
                        hooks=tuple(self._hooks), stop=self._stop,
                        recorders=[TimingRecorder(cap) for _ in self._specs],
                        tick_recorder=TimingRecorder(cap) if cfg.mode == "synchronous" else None,
                        trace=trace, n_ticks=n_ticks)

    def _run(self, n_ticks: int | None) -> RunResult:
        cfg = self.config
        state = self._state(n_ticks)
        lock, freeze, proc_restore = apply_process(cfg.rt)
        times0, wall0 = os.times(), time.perf_counter()
        thread_restore = None
        try:
            if cfg.mode == "synchronous":
                prio = cfg.rt.fifo_priority if cfg.realtime else None
                thread_rt, thread_restore = apply_thread(cfg.rt, prio)
                if prio is None and cfg.rt.fifo_priority is not None:
                    thread_rt = replace(thread_rt, sched_fifo=Applied(
                        True, False, "not applied: as fast as possible runs at normal priority"))
                state.threads_rt["executive"] = thread_rt
                self._set_origin(state)
                sync_loop(state)
            else:
                self._run_threads(state)
        except BaseException:  # KeyboardInterrupt, SystemExit: an outside stop
            self._stop.set()
            raise
        finally:
            status = self._status(state)
            safe_errors = self._safe_state(status)
            if thread_restore is not None:
                restore_thread(thread_restore)
            restore_process(proc_restore)
        times1, wall1 = os.times(), time.perf_counter()
        cpu = (times1.user - times0.user) + (times1.system - times0.system)
        return RunResult(
            status=status, mode=cfg.mode, realtime=cfg.realtime,
            base_period_s=cfg.base_period_s, ticks=max(state.last_tick) + 1,
            tasks={s.name: _report(s, state.recorders[i], state.cpu_ns[i])
                   for i, s in enumerate(self._specs)},
            tick=(None if state.tick_recorder is None
                  else _report(TaskSpec("<tick>"), state.tick_recorder, None)),
            fault=state.fault,
            rt=RtReport(threads=dict(state.threads_rt), mlockall=lock, gc_freeze=freeze),
            wall_s=wall1 - wall0, cpu_s=cpu, safe_state_errors=tuple(safe_errors),
            trace=state.trace)

    def _set_origin(self, state: RunState) -> None:
        """Tick 0 is released start_delay_s from now (now, as fast as possible)."""
        delay = self.config.start_delay_s if self.config.realtime else 0.0
        state.t0 = now_ns() + round(delay * 1e9)
        if state.trace is not None:
            state.trace.origin_ns = state.t0

    def _run_threads(self, state: RunState) -> None:
        n = len(self._specs)
        fastest = min(range(n), key=lambda i: self._specs[i].divisor)
        prios = _priorities(self._specs, self.config.rt.fifo_priority)
        # the barrier's action sets the time origin once every thread is set up and waiting
        ready = threading.Barrier(n + 1, action=lambda: self._set_origin(state))
        threads = [NamedThread(target=task_loop, name=f"rt:{s.name}", daemon=True,
                                    args=(state, i, i == fastest, prios[i], ready))
                   for i, s in enumerate(self._specs)]
        for th in threads:
            th.start()
        try:
            try:
                ready.wait()
            except threading.BrokenBarrierError:
                pass  # a thread failed to set up: its fault is recorded, the others return
            for th in threads:
                while th.is_alive():
                    th.join(0.05)
        except BaseException:
            self._stop.set()
            ready.abort()
            raise
        finally:
            self._join(state, threads)

    def _join(self, state: RunState, threads: list[threading.Thread]) -> None:
        limit = self.config.join_timeout_s + max(s.divisor for s in self._specs) * \
            self.config.base_period_s
        t_end = time.perf_counter() + limit
        for th in threads:
            th.join(max(0.0, t_end - time.perf_counter()))
        hung = [th.name for th in threads if th.is_alive()]
        if hung:
            state.end(RunStatus.FAULT, FaultInfo(
                task=", ".join(hung), tick=max(state.last_tick),
                t=max(state.last_tick) * self.config.base_period_s,
                message=f"thread(s) {hung} did not stop within {limit:.3f} s"), None)

    def _status(self, state: RunState) -> RunStatus:
        if state.end_status is not None:
            return state.end_status
        if self._stop.is_set():
            return RunStatus.STOPPED
        return RunStatus.COMPLETED

    def _safe_state(self, status: RunStatus) -> list[str]:
        errors = []
        for hook in self._safe:
            try:
                hook(status)
            except Exception as e:
                errors.append(f"{getattr(hook, '__qualname__', repr(hook))}: "
                              f"{type(e).__name__}: {e}")
        return errors


def _priorities(specs: list[TaskSpec], top: int | None) -> list[int | None]:
    """Rate monotonic: the smallest divisor gets `top`, each slower rate one less (min 1)."""
    if top is None:
        return [None] * len(specs)
    rank = {d: r for r, d in enumerate(sorted({s.divisor for s in specs}))}
    return [s.priority if s.priority is not None else max(1, top - rank[s.divisor])
            for s in specs]


def _report(spec: TaskSpec, rec: TimingRecorder, cpu_ns: int | None) -> TaskReport:
    return TaskReport(name=spec.name, divisor=spec.divisor, offset=spec.offset,
                      activations=rec.count, overruns=rec.overruns,
                      max_consecutive_overruns=rec.max_consecutive_overruns, skipped=rec.skipped,
                      exec=rec.exec_summary(), latency=rec.latency_summary(),
                      cpu_s=None if cpu_ns is None else cpu_ns * 1e-9)
