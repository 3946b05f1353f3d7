"""The layout every `brahma reproduce <chapter>` writes: DIR/<chapter>/ with figures (PNG),
time series (CSV), `report.md` and `metrics.json`."""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np


def _jsonable(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if math.isfinite(v) else None
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


class ExperimentOutput:
    """Collects an experiment's figures, tables, metrics and report text under `root/chapter`."""

    def __init__(self, root: str | Path, chapter: str) -> None:
        self.chapter = chapter
        self.dir = Path(root) / chapter
        self.dir.mkdir(parents=True, exist_ok=True)
        self.metrics: dict[str, Any] = {}
        self._report: list[str] = [f"# Reproduction: {chapter}", ""]

    def figure(self, fig: Any, name: str, caption: str) -> Path:
        """Save a matplotlib figure as `name.png` and reference it in the report."""
        import matplotlib.pyplot as plt

        path = self.dir / f"{name}.png"
        fig.savefig(path, dpi=110, bbox_inches="tight")
        plt.close(fig)
        self._report += [f"![{caption}]({path.name})", "", f"*{caption}*", ""]
        return path

    def csv(self, name: str, columns: Mapping[str, Sequence[float] | np.ndarray]) -> Path:
        """Write equal-length columns to `name.csv` with a header row."""
        keys = list(columns)
        data = [np.asarray(columns[k], dtype=float).ravel() for k in keys]
        lengths = {len(d) for d in data}
        if len(lengths) != 1:
            raise ValueError(f"csv {name}: columns differ in length: {sorted(lengths)}")
        path = self.dir / f"{name}.csv"
        with path.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(keys)
            for row in zip(*data, strict=True):
                w.writerow([f"{v:.10g}" for v in row])
        return path

    def text(self, markdown: str) -> None:
        """Append a paragraph (or heading, or table) of Markdown to the report."""
        self._report += [markdown.rstrip(), ""]

    def table(self, header: Sequence[str], rows: Sequence[Sequence[Any]]) -> None:
        """Append a Markdown table; floats are printed with 4 significant digits."""

        def cell(v: Any) -> str:
            if isinstance(v, (float, np.floating)):
                return f"{float(v):.4g}"
            return str(v)

        lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        lines += ["| " + " | ".join(cell(v) for v in r) + " |" for r in rows]
        self.text("\n".join(lines))

    def finish(self) -> Path:
        """Write `metrics.json` and `report.md`; returns the chapter directory."""
        (self.dir / "metrics.json").write_text(json.dumps(_jsonable(self.metrics), indent=2) + "\n")
        (self.dir / "report.md").write_text("\n".join(self._report) + "\n")
        return self.dir
