"""The executive's two loops, as functions of one run's state.

synchronous: one thread; at each base tick the boundary hooks run, then the due tasks in the
    order they were added. Deterministic order and tick/time values, with or without real time.
multi-task: one thread per task with its own period (divisor x base period), absolute releases
    t0 + tick x base period and deadline at the next release.
"""

from __future__ import annotations

import threading
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from brahma.rt.result import FaultInfo, RunStatus
from brahma.rt.rtsetup import RtSettings, ThreadRt, apply_thread, restore_thread
from brahma.rt.stats import TimingRecorder
from brahma.rt.task import OverrunPolicy, Task, TaskSpec
from brahma.rt.timing import now_ns, wait_until
from brahma.rt.trace import TaskTrace

BoundaryHook = Callable[[int], None]


@dataclass(frozen=True)
class LoopConfig:
    """The loop's share of the executive's configuration."""

    base_period_ns: int
    realtime: bool
    spin_ns: int
    overrun: OverrunPolicy
    rt: RtSettings


@dataclass
class RunState:
    """Per-run data, shared by the loop thread(s) and the thread that called `run`."""

    cfg: LoopConfig
    specs: Sequence[TaskSpec]
    tasks: Sequence[Task]
    hooks: Sequence[BoundaryHook]
    stop: threading.Event
    recorders: list[TimingRecorder]
    tick_recorder: TimingRecorder | None
    trace: TaskTrace | None
    n_ticks: int | None
    t0: int = 0
    last_tick: list[int] = field(default_factory=list)  # per task, -1 before the first step
    cpu_ns: list[int | None] = field(default_factory=list)
    threads_rt: dict[str, ThreadRt] = field(default_factory=dict)
    fault: FaultInfo | None = None
    end_status: RunStatus | None = None
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def __post_init__(self) -> None:
        self.last_tick = [-1] * len(self.specs)
        self.cpu_ns = [None] * len(self.specs)

    def end(self, status: RunStatus, info: FaultInfo, task_index: int | None) -> None:
        """Record the first abnormal end (fault or overrun stop) and stop every loop."""
        with self._lock:
            if self.end_status is None:
                self.end_status, self.fault = status, info
                if self.trace is not None and task_index is not None:
                    self.trace.mark(task_index, status.value, now_ns(), tick=info.tick,
                                    message=info.message)
        self.stop.set()

    def raised(self, who: str, tick: int, t: float, e: Exception, task_index: int | None) -> None:
        info = FaultInfo(task=who, tick=tick, t=t, message=f"{type(e).__name__}: {e}", error=e,
                         traceback="".join(traceback.format_exception(e)))
        self.end(RunStatus.FAULT, info, task_index)

    def overran(self, who: str, tick: int, t: float, n: int, task_index: int | None) -> None:
        info = FaultInfo(task=who, tick=tick, t=t,
                         message=f"{n} consecutive overruns (policy stop_after={n})")
        self.end(RunStatus.OVERRUN, info, task_index)


def _run_hooks(state: RunState, tick: int, t: float) -> bool:
    for h in state.hooks:
        try:
            h(tick)
        except Exception as e:
            state.raised(f"boundary hook {getattr(h, '__qualname__', repr(h))}", tick, t, e, None)
            return False
    return True


def sync_loop(state: RunState) -> None:
    """Synchronous mode, in the calling thread (its real-time settings applied by the caller)."""
    cfg = state.cfg
    P, realtime, spin, policy = cfg.base_period_ns, cfg.realtime, cfg.spin_ns, cfg.overrun
    dt = P * 1e-9
    stop, trace, t0, n_ticks = state.stop, state.trace, state.t0, state.n_ticks
    names = [s.name for s in state.specs]
    rates = [(s.divisor, s.offset) for s in state.specs]
    steps = [task.step for task in state.tasks]
    recs = state.recorders
    tick_rec = state.tick_recorder
    assert tick_rec is not None
    k = 0
    while (n_ticks is None or k < n_ticks) and not stop.is_set():
        release = t0 + k * P
        if realtime:
            wake = wait_until(release, spin, stop)
            if wake < release:
                break  # stop requested while waiting
        else:
            wake = now_ns()
        t = k * dt
        if state.hooks and not _run_hooks(state, k, t):
            return
        worst, worst_i = -1, -1
        for i, (d, o) in enumerate(rates):
            if k < o or (k - o) % d:
                continue
            start = now_ns()
            try:
                steps[i](k, t)
            except Exception as e:
                state.last_tick[i] = k
                state.raised(names[i], k, t, e, i)
                return
            end = now_ns()
            state.last_tick[i] = k
            ex = end - start
            if ex > worst:
                worst, worst_i = ex, i
            if realtime:
                deadline = release + d * P
                missed = end > deadline
                recs[i].add(ex, start - release)
                recs[i].deadline(missed)
            else:
                deadline, missed = -1, False
                recs[i].add(ex, None)
            if trace is not None:
                trace.record(i, k, start, end, deadline if missed else -1)
        end = now_ns()
        if not realtime:
            tick_rec.add(end - wake, None)
            k += 1
            continue
        tick_rec.add(end - wake, wake - release)
        missed = end > release + P
        tick_rec.deadline(missed)
        if (missed and policy.mode == "stop"
                and tick_rec.consecutive_overruns >= policy.stop_after):
            who = names[worst_i] if worst_i >= 0 else "executive"
            state.overran(who, k, t, policy.stop_after, worst_i if worst_i >= 0 else None)
            return
        nk = policy.next_index(k, end, t0, P)
        if nk > k + 1:  # skipped ticks k+1 .. nk-1 (those inside the run)
            hi = nk if n_ticks is None else min(nk, n_ticks)
            tick_rec.skipped += max(0, hi - k - 1)
            for i, s in enumerate(state.specs):
                recs[i].skipped += s.count_due(k + 1, hi)
        k = nk


def task_loop(state: RunState, i: int, with_hooks: bool, priority: int | None,
              ready: threading.Barrier) -> None:
    """Multi-task mode: the body of task i's thread."""
    cfg = state.cfg
    spec = state.specs[i]
    try:
        thread_rt, restore = apply_thread(cfg.rt, priority)
    except Exception as e:  # never leave the other threads waiting at the barrier
        state.raised(spec.name, -1, 0.0, e, None)
        ready.abort()
        return
    state.threads_rt[spec.name] = thread_rt
    try:
        ready.wait()
    except threading.BrokenBarrierError:
        restore_thread(restore)
        return
    cpu0 = time.thread_time_ns()
    try:
        _task_body(state, i, with_hooks)
    finally:
        state.cpu_ns[i] = time.thread_time_ns() - cpu0
        restore_thread(restore)


def _task_body(state: RunState, i: int, with_hooks: bool) -> None:
    cfg = state.cfg
    spec = state.specs[i]
    P, spin, policy = cfg.base_period_ns, cfg.spin_ns, cfg.overrun
    dt = P * 1e-9
    d, o = spec.divisor, spec.offset
    period = d * P
    origin = state.t0 + o * P
    stop, trace, n_ticks = state.stop, state.trace, state.n_ticks
    step = state.tasks[i].step
    rec = state.recorders[i]
    n_act = None if n_ticks is None else max(0, (n_ticks - o + d - 1) // d)  # activations in run
    j = 0
    while not stop.is_set():
        tick = o + j * d
        if n_ticks is not None and tick >= n_ticks:
            break
        release = origin + j * period
        if wait_until(release, spin, stop) < release:
            break
        t = tick * dt
        if with_hooks and not _run_hooks(state, tick, t):
            return
        start = now_ns()
        try:
            step(tick, t)
        except Exception as e:
            state.last_tick[i] = tick
            state.raised(spec.name, tick, t, e, i)
            return
        end = now_ns()
        state.last_tick[i] = tick
        deadline = release + period
        missed = end > deadline
        rec.add(end - start, start - release)
        rec.deadline(missed)
        if trace is not None:
            trace.record(i, tick, start, end, deadline if missed else -1)
        if missed and policy.mode == "stop" and rec.consecutive_overruns >= policy.stop_after:
            state.overran(spec.name, tick, t, policy.stop_after, i)
            return
        nj = policy.next_index(j, end, origin, period)
        rec.skipped += max(0, (nj if n_act is None else min(nj, n_act)) - j - 1)
        j = nj
