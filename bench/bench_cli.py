"""Bench of the `brahma` command line's start-up: wall clock of whole processes.

Run: .venv/bin/python bench/bench_cli.py [--repeat N] [--root DIR]   (prints a table; no
assertions)
Each command runs `--repeat` times (after one warm-up run, which fills the OS file cache) as a
subprocess of this venv's python, with the `brahma` package taken from DIR (default: this
checkout; another checkout, e.g. a `git worktree` of an older commit, to compare).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BRAHMA = Path(sys.executable).with_name("brahma")  # the console script of this venv

COMMANDS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("brahma --help", (str(BRAHMA), "--help")),
    ("brahma log --help", (str(BRAHMA), "log", "--help")),
    ("brahma target --help", (str(BRAHMA), "target", "--help")),
    ("python -c 'import brahma.host.cli'", (sys.executable, "-c", "import brahma.host.cli")),
    ("python -c 'pass' (interpreter only)", (sys.executable, "-c", "pass")),
)


def environment(root: Path) -> dict[str, str]:
    """This process's environment with `root` first on the import path (ahead of the editable
    install's finder, which comes after the path entries)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(root), *filter(None, [env.get("PYTHONPATH")])])
    return env


def brahma_location(root: Path) -> str:
    out = subprocess.run([sys.executable, "-c", "import brahma; print(brahma.__file__)"],
                         env=environment(root), cwd=root, capture_output=True, text=True,
                         check=True)
    return out.stdout.strip()


def wall_times(argv: tuple[str, ...], root: Path, repeat: int) -> list[float]:
    """Seconds per run of `argv` (exit code 0 required), after one warm-up run."""
    env = environment(root)
    times = []
    for i in range(repeat + 1):
        t0 = time.perf_counter()
        done = subprocess.run(argv, env=env, cwd=root, capture_output=True)
        dt = time.perf_counter() - t0
        if done.returncode != 0:
            raise SystemExit(f"{' '.join(argv)} exited {done.returncode}:\n"
                             f"{done.stderr.decode(errors='replace')}")
        if i:
            times.append(dt)
    return times


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7, help="timed runs per command (default 7)")
    ap.add_argument("--root", type=Path, default=ROOT,
                    help="checkout whose brahma package is timed (default: this one)")
    args = ap.parse_args()
    if args.repeat < 1:
        ap.error("--repeat must be at least 1")
    root = args.root.resolve()
    print(f"brahma from {brahma_location(root)}; {args.repeat} runs per command "
          f"(+1 warm-up); wall clock per process, ms")
    print(f"{'command':<40} {'median':>8} {'max':>8} {'min':>8}")
    for name, argv in COMMANDS:
        t = wall_times(argv, root, args.repeat)
        print(f"{name:<40} {statistics.median(t) * 1e3:8.0f} {max(t) * 1e3:8.0f} "
              f"{min(t) * 1e3:8.0f}")


if __name__ == "__main__":
    main()
