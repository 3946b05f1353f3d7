"""Export a run log to CSV files (one per signal, one for parameter changes, one for timing)."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np

from brahma.logs.reader import RunLog, read_log

SIGNALS_DIR = "signals"


def export_csv(path: str | Path, out_dir: str | Path) -> list[Path]:
    """Write OUT/signals/<name>.csv (tick, t, fields...; '/' in names becomes '.'),
    OUT/params.csv, OUT/timing.csv and OUT/metadata.json; return the paths written.
    Floats are written with 17 significant digits, so they read back exactly."""
    log = read_log(path)
    out = Path(out_dir)
    (out / SIGNALS_DIR).mkdir(parents=True, exist_ok=True)
    written = [_signal_csv(log, name, out) for name in log.signals]
    written.append(_params_csv(log, out / "params.csv"))
    written.append(_timing_csv(log, out / "timing.csv"))
    meta = out / "metadata.json"
    meta.write_text(json.dumps({"source": str(path), "complete": log.complete,
                                "metadata": log.metadata, "end": log.end}, indent=2) + "\n")
    written.append(meta)
    return written


def _signal_csv(log: RunLog, name: str, out: Path) -> Path:
    sig = log.signals[name]
    target = out / SIGNALS_DIR / f"{name.replace('/', '.')}.csv"
    table = np.column_stack([sig.ticks, sig.t, sig.values]) if sig.ticks.size else \
        np.empty((0, 2 + len(log.fields[name])))
    fmt = ["%d"] + ["%.17g"] * (table.shape[1] - 1)
    np.savetxt(target, table, fmt=fmt, delimiter=",", comments="",
               header=",".join(("tick", "t", *log.fields[name])))
    return target


def _params_csv(log: RunLog, target: Path) -> Path:
    with open(target, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["tick", "t", "name", "version", "value_json"])
        for p in log.params:
            w.writerow([p.tick, "" if p.t is None else repr(p.t), p.name, p.version,
                        json.dumps(p.value)])
    return target


def _timing_csv(log: RunLog, target: Path) -> Path:
    keys: list[str] = []
    for snap in log.timing:
        keys += [k for k in snap if k not in keys]
    with open(target, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(keys)
        for snap in log.timing:
            w.writerow([_cell(snap.get(k)) for k in keys])
    return target


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, int | str):
        return str(value)
    return json.dumps(value)
