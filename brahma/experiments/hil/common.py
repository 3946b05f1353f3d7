"""Helpers shared by the HIL chapter's parts: progress lines, the timing table as JSON, and a
tapped signal as a time series."""

from __future__ import annotations

import sys
import time
from typing import Any

import numpy as np

from brahma.rt import RunResult, TapSet


def progress(msg: str) -> None:
    print(f"hil: {time.strftime('%H:%M:%S')} {msg}", file=sys.stderr, flush=True)


def timing(result: RunResult) -> dict[str, Any]:
    """Per task (and the synchronous tick): runs, overruns, skipped, exec and latency (us)."""
    out: dict[str, Any] = {"mode": result.mode, "realtime": result.realtime,
                           "wall_s": result.wall_s, "cpu_share": result.cpu_share,
                           "rt": result.rt.lines()}
    for r in result.reports():
        row: dict[str, Any] = {"activations": r.activations, "overruns": r.overruns,
                               "skipped": r.skipped,
                               "max_consecutive_overruns": r.max_consecutive_overruns}
        if r.exec is not None:
            row |= {"exec_mean_us": r.exec.mean_s * 1e6, "exec_p99_us": r.exec.p99_s * 1e6,
                    "exec_max_us": r.exec.max_s * 1e6}
        if r.latency is not None:
            row |= {"latency_p50_us": r.latency.p50_s * 1e6,
                    "latency_p99_us": r.latency.p99_s * 1e6,
                    "latency_max_us": r.latency.max_s * 1e6}
        out[r.name] = row
    return out


def slug(label: str) -> str:
    """A file-name form of a run's label."""
    return "".join(c if c.isalnum() else "_" for c in label).strip("_").replace("__", "_")



def tap_series(taps: TapSet, name: str, divisor: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(t, values) of a tap written every `divisor`-th tick, one row per activation in ticks
    0..n-1 (NaN where it has none; the taps must hold the whole run)."""
    r = taps[name].read_since(0)
    keep = r.ticks < n
    rows = -(-n // divisor)
    t, v = np.full(rows, np.nan), np.full((rows, r.values.shape[1]), np.nan)
    t[r.ticks[keep] // divisor], v[r.ticks[keep] // divisor] = r.times[keep], r.values[keep]
    return t, v
