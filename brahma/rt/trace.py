"""Task trace in the Chrome/Perfetto trace-event format (the thesis's task monitor, Fig. 5.20).

Each task has its own track (tid) and its own preallocated ring of the last `capacity` steps, so
memory is bounded and each ring has a single writer (the task's thread). Exported events:
  "M" metadata naming the process and one thread per task,
  "X" complete events (ts, dur in µs from the run's time origin), one per step, args: tick,
  "i" instant events (thread scope) at the deadline of each step that overran, and at a fault.
Open the JSON file at ui.perfetto.dev or chrome://tracing.
"""

from __future__ import annotations

import json
import os
import threading
from pathlib import Path
from typing import Any

import numpy as np

from brahma.rt.memory import prefaulted_zeros


class TaskTrace:
    """Bounded trace of task steps; `record` is the hot path (no allocation)."""

    def __init__(self, task_names: list[str], capacity: int,
                 process_name: str = "brahma rt") -> None:
        if capacity < 1:
            raise ValueError(f"trace capacity must be >= 1, got {capacity}")
        self.task_names = list(task_names)
        self.capacity = capacity
        self.process_name = process_name
        self.origin_ns = 0
        n = len(self.task_names)
        self._tick = prefaulted_zeros((n, capacity), dtype=np.int64)
        self._start = prefaulted_zeros((n, capacity), dtype=np.int64)
        self._end = prefaulted_zeros((n, capacity), dtype=np.int64)
        self._deadline = np.full((n, capacity), -1, dtype=np.int64)  # >= 0: deadline missed
        self._count = [0] * n
        self._marks: list[tuple[int, str, int, dict[str, Any]]] = []
        self._marks_lock = threading.Lock()

    def record(self, task: int, tick: int, start_ns: int, end_ns: int,
               missed_deadline_ns: int = -1) -> None:
        """One step of task number `task`; `missed_deadline_ns` >= 0 marks an overrun."""
        i = self._count[task] % self.capacity
        self._tick[task, i] = tick
        self._start[task, i] = start_ns
        self._end[task, i] = end_ns
        self._deadline[task, i] = missed_deadline_ns
        self._count[task] += 1

    def mark(self, task: int, name: str, at_ns: int, **args: Any) -> None:
        """A rare instant event (a fault, a stop) on a task's track."""
        with self._marks_lock:
            self._marks.append((task, name, at_ns, args))

    def dropped(self) -> dict[str, int]:
        """Steps per task that fell out of the ring."""
        return {name: max(0, self._count[k] - self.capacity)
                for k, name in enumerate(self.task_names)}

    def _us(self, ns: int) -> float:
        return round((ns - self.origin_ns) / 1000.0, 3)

    def events(self) -> list[dict[str, Any]]:
        """All trace events: metadata first, then each track's events in time order."""
        pid = os.getpid()
        out: list[dict[str, Any]] = [
            {"name": "process_name", "ph": "M", "pid": pid, "tid": 0, "ts": 0,
             "args": {"name": self.process_name}}]
        for k, name in enumerate(self.task_names):
            out.append({"name": "thread_name", "ph": "M", "pid": pid, "tid": k + 1, "ts": 0,
                        "args": {"name": name}})
            out.append({"name": "thread_sort_index", "ph": "M", "pid": pid, "tid": k + 1,
                        "ts": 0, "args": {"sort_index": k}})
        with self._marks_lock:
            marks = list(self._marks)
        for k, name in enumerate(self.task_names):
            track: list[dict[str, Any]] = []
            n = self._count[k]
            first = max(0, n - self.capacity)
            for m in range(first, n):
                i = m % self.capacity
                start, end = int(self._start[k, i]), int(self._end[k, i])
                tick = int(self._tick[k, i])
                ts = self._us(start)
                track.append({"name": name, "cat": "task", "ph": "X", "pid": pid, "tid": k + 1,
                              "ts": ts, "dur": max(0.0, round(self._us(end) - ts, 3)),
                              "args": {"tick": tick}})
                dl = int(self._deadline[k, i])
                if dl >= 0:
                    track.append({"name": "overrun", "cat": "deadline", "ph": "i", "s": "t",
                                  "pid": pid, "tid": k + 1, "ts": self._us(dl),
                                  "args": {"tick": tick, "late_us": round((end - dl) / 1000, 3)}})
            for task, mname, at, args in marks:
                if task == k:
                    track.append({"name": mname, "cat": "executive", "ph": "i", "s": "t",
                                  "pid": pid, "tid": k + 1, "ts": self._us(at), "args": args})
            track.sort(key=lambda e: e["ts"])
            out.extend(track)
        return out

    def to_dict(self) -> dict[str, Any]:
        """The JSON object format: traceEvents plus a note of what the bounded ring dropped."""
        return {"traceEvents": self.events(), "displayTimeUnit": "ms",
                "otherData": {"capacity_per_task": self.capacity,
                              "dropped_steps": self.dropped(),
                              "note": "each task keeps only its last capacity_per_task steps"}}

    def write_json(self, path: str | Path) -> Path:
        """Write the trace JSON file; returns its path."""
        p = Path(path)
        p.write_text(json.dumps(self.to_dict()))
        return p
