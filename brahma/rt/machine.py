"""What the machine was doing around a run, read from Linux's /proc: the load average, the CPU
time the hypervisor stole, and a process's memory (resident, locked, peak). A run's timing is
read beside these (docs/rt.md): on a shared VM the same code is late when the host is busy.

    window = MachineWindow.start()
    ...                                   # the run
    facts = window.stop()                 # {"load_avg_start": [...], "steal_pct": ..., ...}
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

_MEMORY_FIELDS = {"VmRSS": "resident", "VmLck": "locked", "VmHWM": "peak_resident"}


def proc_status(pid: int | str = "self") -> dict[str, int]:
    """The kB fields of /proc/<pid>/status (VmRSS, VmLck, ...); {} where it cannot be read."""
    out: dict[str, int] = {}
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return out
    for line in text.splitlines():
        key, _, rest = line.partition(":")
        parts = rest.split()
        if len(parts) == 2 and parts[1] == "kB":
            out[key] = int(parts[0])
    return out


def process_memory(pid: int | str = "self") -> dict[str, int]:
    """Resident, locked and peak resident memory of a process, bytes (missing: not readable)."""
    status = proc_status(pid)
    return {name: status[key] * 1024 for key, name in _MEMORY_FIELDS.items() if key in status}


def cpu_times() -> tuple[int, int]:
    """(steal, total) jiffies over all CPUs, from the 'cpu' line of /proc/stat ((0, 0) where
    there is none)."""
    try:
        first = Path("/proc/stat").read_text().split("\n", 1)[0].split()
    except OSError:
        return 0, 0
    fields = [int(v) for v in first[1:]]
    guest = sum(fields[8:10])  # guest time is counted in user/nice already
    return (fields[7] if len(fields) > 7 else 0), sum(fields) - guest


@dataclass(frozen=True)
class MachineWindow:
    """The machine's state at the start of a window; `stop` gives the facts over it."""

    t0: float
    load_avg: tuple[float, float, float]
    cpu: tuple[int, int]

    @classmethod
    def start(cls) -> MachineWindow:
        return cls(time.monotonic(), os.getloadavg(), cpu_times())

    def stop(self) -> dict[str, Any]:
        """Load average (1, 5, 15 min) at both ends, steal over the window (% of all CPU
        time), the window's length, the CPU count, and this process's memory."""
        steal, total = cpu_times()
        dt = total - self.cpu[1]
        return {"window_s": time.monotonic() - self.t0, "cpus": os.cpu_count(),
                "load_avg_start": list(self.load_avg), "load_avg_end": list(os.getloadavg()),
                "steal_pct": 100.0 * (steal - self.cpu[0]) / dt if dt > 0 else None,
                "memory_bytes": process_memory()}
