"""What a run of the executive returns: status, fault, per-task timing, the real-time report."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

from brahma.rt.rtsetup import RtReport
from brahma.rt.stats import ExecSummary, LatencySummary
from brahma.rt.trace import TaskTrace


class RunStatus(StrEnum):
    """How a run ended."""

    COMPLETED = "completed"  # reached its tick count or duration
    STOPPED = "stopped"  # request_stop()
    FAULT = "fault"  # a task or a boundary hook raised, or a thread did not stop
    OVERRUN = "overrun"  # overrun policy "stop" after N consecutive overruns


@dataclass(frozen=True)
class FaultInfo:
    """Which task, at which tick, and why the run ended abnormally."""

    task: str
    tick: int
    t: float
    message: str
    error: BaseException | None = None
    traceback: str = ""


@dataclass(frozen=True)
class TaskReport:
    """Timing of one task over a run (or, named "<tick>", of the synchronous tick as a whole).

    activations: steps run. overruns: steps that ended after their deadline (the release of the
    task's next activation). skipped: activations not run under the "skip" policy.
    cpu_s: CPU time of the task's thread (multi-task mode), None where threads are shared.
    """

    name: str
    divisor: int
    offset: int
    activations: int
    overruns: int
    max_consecutive_overruns: int
    skipped: int
    exec: ExecSummary | None
    latency: LatencySummary | None
    cpu_s: float | None


@dataclass(frozen=True)
class RunResult:
    """The outcome of `Executive.run`."""

    status: RunStatus
    mode: str
    realtime: bool
    base_period_s: float
    ticks: int  # base ticks covered: last tick run + 1
    tasks: dict[str, TaskReport]
    tick: TaskReport | None  # synchronous mode: the whole tick (wake-up latency, tick overruns)
    fault: FaultInfo | None
    rt: RtReport
    wall_s: float
    cpu_s: float  # process user + system time during the run
    safe_state_errors: tuple[str, ...]
    trace: TaskTrace | None

    @property
    def cpu_share(self) -> float:
        """Process CPU time over wall time (1.0 = one core busy)."""
        return self.cpu_s / self.wall_s if self.wall_s > 0 else 0.0

    def reports(self) -> list[TaskReport]:
        """The task reports, then (synchronous mode) the tick's."""
        return list(self.tasks.values()) + ([self.tick] if self.tick else [])

    def table(self) -> str:
        """A plain-text summary: one row per task, then the real-time report."""
        rows = [TABLE_HEAD, *(table_row(r) for r in self.reports())]
        rows.append(f"status {self.status.value}, {self.ticks} ticks, wall {self.wall_s:.3f} s, "
                    f"cpu share {self.cpu_share:.3f}")
        if self.fault:
            rows.append(f"fault in {self.fault.task!r} at tick {self.fault.tick}: "
                        f"{self.fault.message}")
        rows.extend(self.rt.lines())
        return "\n".join(rows)


TABLE_HEAD = (f"{'task':<10}{'div':>4}{'runs':>8}{'ovr':>6}{'skip':>6}"
              f"{'exec min/mean/p99/max (us)':>30}{'latency p50/p99/p99.9/max (us)':>34}")


def table_row(r: TaskReport) -> str:
    """One task's row under TABLE_HEAD."""
    ex = (f"{r.exec.min_s * 1e6:.1f}/{r.exec.mean_s * 1e6:.1f}/{r.exec.p99_s * 1e6:.1f}/"
          f"{r.exec.max_s * 1e6:.1f}" if r.exec else "-")
    la = (f"{r.latency.p50_s * 1e6:.1f}/{r.latency.p99_s * 1e6:.1f}/"
          f"{r.latency.p999_s * 1e6:.1f}/{r.latency.max_s * 1e6:.1f}" if r.latency else "-")
    return (f"{r.name:<10}{r.divisor:>4}{r.activations:>8}{r.overruns:>6}{r.skipped:>6}"
            f"{ex:>30}{la:>34}")
