"""Real-time settings of the process and its threads: request, apply, read back, report, restore.

Nothing here is assumed to work: every setting is applied, then read back from the kernel, and
the outcome goes into an `Applied` record. A setting that was refused (no permission, no such CPU)
is reported with the reason and the run goes on without it.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import os
import sys
from dataclasses import dataclass, field

from brahma.rt.machine import proc_status

_MCL_CURRENT = 1
_MCL_FUTURE = 2
_PR_SET_TIMERSLACK = 29
_PR_GET_TIMERSLACK = 30


@dataclass(frozen=True)
class RtSettings:
    """What the executive should try to set up for a run.

    fifo_priority: SCHED_FIFO priority of the highest-rate thread (1..99), or None for the normal
        scheduler. In multi-task mode lower-rate threads get lower priorities (rate monotonic).
    cpus: CPU affinity of the executive's threads, or None to leave it.
    mlockall: lock current and future memory (no page faults in the loop).
    gc_freeze: gc.freeze() and gc.disable() for the run (no collector pauses).
    timer_slack_ns: the thread's timer slack (prctl), or None to leave it.
    """

    fifo_priority: int | None = 80
    cpus: frozenset[int] | None = None
    mlockall: bool = True
    gc_freeze: bool = True
    timer_slack_ns: int | None = 1000

    def __post_init__(self) -> None:
        if self.fifo_priority is not None and not 1 <= self.fifo_priority <= 99:
            raise ValueError(f"fifo_priority must be in 1..99 or None, got {self.fifo_priority}")
        if self.cpus is not None:
            object.__setattr__(self, "cpus", frozenset(self.cpus))
        if self.timer_slack_ns is not None and self.timer_slack_ns < 1:
            raise ValueError(f"timer_slack_ns must be >= 1 or None, got {self.timer_slack_ns}")

    @classmethod
    def none(cls) -> RtSettings:
        """Request nothing: normal scheduler, no locking, collector left alone."""
        return cls(fifo_priority=None, cpus=None, mlockall=False, gc_freeze=False,
                   timer_slack_ns=None)


@dataclass(frozen=True)
class Applied:
    """The outcome of one setting: was it requested, did it take effect (read back), and detail."""

    requested: bool
    ok: bool
    detail: str

    @classmethod
    def skipped(cls) -> Applied:
        return cls(requested=False, ok=False, detail="not requested")


@dataclass(frozen=True)
class ThreadRt:
    """The per-thread settings as they took effect in one executive thread."""

    sched_fifo: Applied
    affinity: Applied
    timer_slack: Applied


@dataclass(frozen=True)
class RtReport:
    """What took effect for a run: per thread (task name or "executive"), and for the process."""

    threads: dict[str, ThreadRt] = field(default_factory=dict)
    mlockall: Applied = field(default_factory=Applied.skipped)
    gc_freeze: Applied = field(default_factory=Applied.skipped)

    def lines(self) -> list[str]:
        """One line per setting, for a printed report."""

        def fmt(a: Applied) -> str:
            state = "ok" if a.ok else ("FAILED" if a.requested else "off")
            return f"{state} ({a.detail})"

        out = [f"mlockall: {fmt(self.mlockall)}", f"gc freeze/disable: {fmt(self.gc_freeze)}"]
        for name, t in self.threads.items():
            out.append(f"[{name}] SCHED_FIFO: {fmt(t.sched_fifo)}; affinity: {fmt(t.affinity)}; "
                       f"timer slack: {fmt(t.timer_slack)}")
        return out


def load_libc() -> ctypes.CDLL | None:
    name = ctypes.util.find_library("c")
    if name is None:
        return None
    try:
        return ctypes.CDLL(name, use_errno=True)
    except OSError:
        return None


@dataclass
class ThreadRestore:
    """What a thread had before `apply_thread`, so the calling thread can be put back."""

    policy: int | None = None
    priority: int | None = None
    cpus: set[int] | None = None
    timer_slack_ns: int | None = None


def apply_thread(settings: RtSettings, priority: int | None) -> tuple[ThreadRt, ThreadRestore]:
    """Apply the per-thread settings to the calling thread (Linux: pid 0 is the calling thread)."""
    restore = ThreadRestore()
    fifo = _apply_fifo(priority, restore)
    aff = _apply_affinity(settings.cpus, restore)
    slack = _apply_slack(settings.timer_slack_ns, restore)
    return ThreadRt(sched_fifo=fifo, affinity=aff, timer_slack=slack), restore


def restore_thread(restore: ThreadRestore) -> None:
    """Put the calling thread back as `apply_thread` found it (best effort)."""
    if restore.policy is not None and restore.priority is not None:
        try:
            os.sched_setscheduler(0, restore.policy, os.sched_param(restore.priority))
        except OSError:
            pass
    if restore.cpus is not None:
        try:
            os.sched_setaffinity(0, restore.cpus)
        except OSError:
            pass
    if restore.timer_slack_ns is not None:
        libc = load_libc()
        if libc is not None:
            libc.prctl(_PR_SET_TIMERSLACK, ctypes.c_ulong(restore.timer_slack_ns), 0, 0, 0)


def _apply_fifo(priority: int | None, restore: ThreadRestore) -> Applied:
    if priority is None:
        return Applied.skipped()
    if not hasattr(os, "sched_setscheduler"):
        return Applied(True, False, "os.sched_setscheduler not available")
    old_policy = os.sched_getscheduler(0)
    old_priority = os.sched_getparam(0).sched_priority
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as e:
        return Applied(True, False, f"{e.strerror or e}")
    restore.policy, restore.priority = old_policy, old_priority
    got_policy = os.sched_getscheduler(0)
    got_priority = os.sched_getparam(0).sched_priority
    ok = got_policy == os.SCHED_FIFO and got_priority == priority
    return Applied(True, ok, f"read back policy {got_policy}, priority {got_priority}")


def _apply_affinity(cpus: frozenset[int] | None, restore: ThreadRestore) -> Applied:
    if cpus is None:
        return Applied.skipped()
    if not hasattr(os, "sched_setaffinity"):
        return Applied(True, False, "os.sched_setaffinity not available")
    old = os.sched_getaffinity(0)
    try:
        os.sched_setaffinity(0, cpus)
    except OSError as e:
        return Applied(True, False, f"cpus {sorted(cpus)}: {e.strerror or e}")
    restore.cpus = old
    got = os.sched_getaffinity(0)
    return Applied(True, got == set(cpus), f"read back cpus {sorted(got)}")


def _apply_slack(slack_ns: int | None, restore: ThreadRestore) -> Applied:
    if slack_ns is None:
        return Applied.skipped()
    libc = load_libc()
    if libc is None:
        return Applied(True, False, "libc not found")
    old = libc.prctl(_PR_GET_TIMERSLACK, 0, 0, 0, 0)
    if libc.prctl(_PR_SET_TIMERSLACK, ctypes.c_ulong(slack_ns), 0, 0, 0) != 0:
        return Applied(True, False, os.strerror(ctypes.get_errno()))
    if old > 0:
        restore.timer_slack_ns = old
    got = libc.prctl(_PR_GET_TIMERSLACK, 0, 0, 0, 0)
    # a real-time (SCHED_FIFO) thread has no slack at all: the kernel reads back 0
    return Applied(True, 0 <= got <= slack_ns, f"read back {got} ns")


@dataclass
class ProcessRestore:
    """What the process had before `apply_process`."""

    unlock: bool = False
    gc_was_enabled: bool = True
    unfreeze: bool = False


def locked_memory_kib() -> int | None:
    """VmLck of this process from /proc/self/status (kB), or None where there is no such file."""
    return proc_status().get("VmLck")


def apply_process(settings: RtSettings) -> tuple[Applied, Applied, ProcessRestore]:
    """mlockall and the collector settings; returns (mlockall, gc_freeze, restore)."""
    restore = ProcessRestore(gc_was_enabled=gc.isenabled())
    if settings.mlockall:
        lock = _mlockall(restore)
    else:
        lock = Applied.skipped()
    if settings.gc_freeze:
        gc.collect()
        gc.freeze()
        gc.disable()
        restore.unfreeze = True
        ok = not gc.isenabled()
        freeze = Applied(True, ok, f"{gc.get_freeze_count()} objects frozen, collector "
                                   f"{'disabled' if ok else 'still enabled'}")
    else:
        freeze = Applied.skipped()
    return lock, freeze, restore


def _mlockall(restore: ProcessRestore) -> Applied:
    libc = load_libc()
    if libc is None:
        return Applied(True, False, "libc not found")
    if libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) != 0:
        return Applied(True, False, os.strerror(ctypes.get_errno()))
    restore.unlock = True
    kib = locked_memory_kib()
    if kib is None:
        return Applied(True, True, "mlockall returned 0 (VmLck not readable)")
    return Applied(True, kib > 0, f"VmLck {kib} kB")


def restore_process(restore: ProcessRestore) -> None:
    """Undo `apply_process`."""
    if restore.unfreeze:
        gc.unfreeze()
        if restore.gc_was_enabled:
            gc.enable()
    if restore.unlock:
        libc = load_libc()
        if libc is not None:
            libc.munlockall()


def apply_node_rt(priority: int, who: str) -> ThreadRestore:
    """A node process's real-time settings: SCHED_FIFO `priority` for the calling thread (the
    threads it starts from now on, the link's included, inherit it), mlockall and the collector
    frozen; one line on stderr says what took effect. Returns the thread's restore record."""
    settings = RtSettings(fifo_priority=priority)
    lock, freeze, _ = apply_process(settings)
    thread_rt, restore = apply_thread(settings, priority)
    print(f"{who}: real-time settings: SCHED_FIFO {priority} "
          f"{'ok' if thread_rt.sched_fifo.ok else 'FAILED'} ({thread_rt.sched_fifo.detail}); "
          f"mlockall {'ok' if lock.ok else 'FAILED'}; gc freeze "
          f"{'ok' if freeze.ok else 'FAILED'}", file=sys.stderr, flush=True)
    return restore
