"""`brahma reproduce <chapter>|all --out DIR`: regenerate the thesis's figures and tables."""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
import time
from pathlib import Path

from brahma import experiments
from brahma.errors import UsageError

_NOT_CHAPTERS = {"output"}


def chapters() -> list[str]:
    """Experiment modules, in the order of the thesis."""
    order = ["kinematics", "dynamics", "integrators", "control", "hil"]
    found = [m.name for m in pkgutil.iter_modules(experiments.__path__)
             if m.name not in _NOT_CHAPTERS and not m.name.startswith("_")]
    return sorted(found, key=lambda n: (order.index(n) if n in order else len(order), n))


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("reproduce", help="regenerate a thesis chapter's figures and metrics",
                       description="Regenerate a thesis chapter into DIR/<chapter>/: PNG figures, "
                       "CSV time series, report.md and metrics.json. "
                       f"Chapters: {', '.join(chapters())}, or 'all'.")
    p.add_argument("chapter", help="chapter name, or 'all'")
    p.add_argument("--out", required=True, type=Path, help="output directory")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from brahma.experiments.output import ExperimentOutput

    names = chapters()
    selected = names if args.chapter == "all" else [args.chapter]
    for name in selected:
        if name not in names:
            raise UsageError(f"unknown chapter {name!r}; expected one of: {', '.join(names)}, all")
    for name in selected:
        t0 = time.perf_counter()
        print(f"reproduce {name} ...", file=sys.stderr, flush=True)
        module = importlib.import_module(f"{experiments.__name__}.{name}")
        out = ExperimentOutput(args.out, name)
        module.run(out)
        where = out.finish()
        print(f"reproduce {name}: wrote {where} in {time.perf_counter() - t0:.1f} s",
              file=sys.stderr, flush=True)
    return 0
