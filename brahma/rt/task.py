"""Tasks of the executive: the step interface, the rate (divisor/offset) and the overrun policy."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal, Protocol, runtime_checkable


@runtime_checkable
class Task(Protocol):
    """A periodic task: `step` is called at each of its ticks with the tick and its time (s)."""

    def step(self, tick: int, t: float) -> None: ...


class FunctionTask:
    """A task made of a plain function `fn(tick, t)`."""

    def __init__(self, name: str, fn: Callable[[int, float], None]) -> None:
        self.name = name
        self._fn = fn

    def step(self, tick: int, t: float) -> None:
        self._fn(tick, t)


@dataclass(frozen=True)
class TaskSpec:
    """When a task runs: at base ticks k with k >= offset and (k - offset) % divisor == 0.

    priority: SCHED_FIFO priority of its thread in multi-task mode, or None for rate monotonic.
    """

    name: str
    divisor: int = 1
    offset: int = 0
    priority: int | None = None

    def __post_init__(self) -> None:
        if not self.name:
            raise ValueError("a task needs a non-empty name")
        if not isinstance(self.divisor, int) or self.divisor < 1:
            raise ValueError(f"task {self.name!r}: divisor must be an int >= 1, got "
                             f"{self.divisor!r}")
        if not isinstance(self.offset, int) or not 0 <= self.offset < self.divisor:
            raise ValueError(f"task {self.name!r}: offset must be an int in 0..divisor-1 "
                             f"({self.divisor - 1}), got {self.offset!r}")
        if self.priority is not None and not 1 <= self.priority <= 99:
            raise ValueError(f"task {self.name!r}: priority must be in 1..99, got "
                             f"{self.priority}")

    def due(self, tick: int) -> bool:
        """Does the task run at base tick `tick`?"""
        return tick >= self.offset and (tick - self.offset) % self.divisor == 0

    def count_due(self, lo: int, hi: int) -> int:
        """How many of the base ticks lo..hi-1 the task runs at."""
        if hi <= lo:
            return 0

        def upto(n: int) -> int:  # activations at ticks < n
            return 0 if n <= self.offset else (n - self.offset - 1) // self.divisor + 1

        return upto(hi) - upto(lo)


OverrunMode = Literal["skip", "catch_up", "stop"]


@dataclass(frozen=True)
class OverrunPolicy:
    """What to do when a step ends after its deadline (the release of the next activation).

    skip: go on at the first release still in the future; the missed activations are not run
        (counted as skipped).
    catch_up: run the missed activations at once, back to back, until on time again.
    stop: like catch_up, but end the run with status "overrun" after `stop_after` consecutive
        overruns.
    """

    mode: OverrunMode = "skip"
    stop_after: int = 1

    def __post_init__(self) -> None:
        if self.mode not in ("skip", "catch_up", "stop"):
            raise ValueError(f"overrun mode must be 'skip', 'catch_up' or 'stop', got "
                             f"{self.mode!r}")
        if self.stop_after < 1:
            raise ValueError(f"stop_after must be >= 1, got {self.stop_after}")

    def next_index(self, j: int, end_ns: int, origin_ns: int, period_ns: int) -> int:
        """Index of the next activation after activation j (releases at origin + j*period) that
        ended at `end_ns`."""
        if self.mode != "skip":
            return j + 1
        first_future = (end_ns - origin_ns) // period_ns + 1
        return max(j + 1, first_future)
