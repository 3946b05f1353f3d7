"""The target's tick before and after it became a diagram of blocks, in the same run.

The default target (fingers III, IV, V; flexible coupling; imex_midpoint plant at 1 kHz; servo
at 250 Hz behind the simulated boards) runs as fast as possible, without a log, for --ticks
ticks, in a child process per sample: alternately this checkout and --base (a git revision,
checked out into a temporary worktree), --repeats times each, so both see the same machine.
Per version: the executive's per-task execution time (mean and p99 over the samples' means and
p99s: median of the samples) and the wall time per simulated second. The ratio after/before is
the slowdown (1.0: none). The load average is printed with the table.

    .venv/bin/python bench/bench_diagram.py --base 173532f
    .venv/bin/python bench/bench_diagram.py --base 173532f --instructions   # ~25 min

--instructions counts instructions instead (valgrind --tool=callgrind, which counts the same
for the same code whatever else the machine does): each version runs the target for
--ticks-short and --ticks-long ticks, and the difference over the extra ticks is the
instructions per base tick, start-up excluded.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

CHILD = """
import json, sys
from brahma.hil.scenario import Scenario
from brahma.hil.target import Target, TargetOptions
from brahma.rt import RtSettings
t = Target(Scenario(), TargetOptions(realtime=False, rt=RtSettings.none(), status_every_s=0))
r = t.run(duration_s=int(sys.argv[1]) / 1000.0)
tasks = {x.name: {"mean_us": x.exec.mean_s * 1e6, "p99_us": x.exec.p99_s * 1e6}
         for x in r.run.reports() if x.name in ("controller", "plant", "<tick>")}
print(json.dumps({"tasks": tasks, "wall_per_s": r.run.wall_s / (r.run.ticks / 1000.0),
                  "module": Target.__module__, "file": sys.modules[Target.__module__].__file__}))
"""


def sample(src: Path, ticks: int) -> dict:
    env = dict(os.environ, PYTHONPATH=str(src))
    out = subprocess.run([sys.executable, "-c", CHILD, str(ticks)], env=env, cwd=src,
                         capture_output=True, text=True, check=True)
    data = json.loads(out.stdout.strip().splitlines()[-1])
    if not data["file"].startswith(str(src)):
        raise RuntimeError(f"the child ran {data['file']}, not the code in {src}")
    return data


def instructions(src: Path, ticks: int) -> int:
    """Instructions callgrind counts for a child running `ticks` ticks of `src`'s target."""
    env = dict(os.environ, PYTHONPATH=str(src))
    out = subprocess.run(["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null",
                          sys.executable, "-c", CHILD, str(ticks)], env=env, cwd=src,
                         capture_output=True, text=True, check=True)
    for line in out.stderr.splitlines():
        if "Collected :" in line:
            return int(line.rsplit(":", 1)[1])
    raise RuntimeError(f"no instruction count in valgrind's output: {out.stderr[-500:]}")


def per_tick(src: Path, short: int, long: int) -> float:
    print(f"callgrind: {src} ...", file=sys.stderr, flush=True)
    return (instructions(src, long) - instructions(src, short)) / (long - short)


def median(samples: list[dict], task: str, key: str) -> float:
    return statistics.median(s["tasks"][task][key] for s in samples)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--base", default="173532f", help="the revision to compare with")
    ap.add_argument("--ticks", type=int, default=5000, help="ticks per sample")
    ap.add_argument("--repeats", type=int, default=5, help="samples per version")
    ap.add_argument("--instructions", action="store_true",
                    help="count instructions per tick under callgrind instead of timing")
    ap.add_argument("--ticks-short", type=int, default=100)
    ap.add_argument("--ticks-long", type=int, default=1100)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "base"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-q", str(base),
                        args.base], check=True)
        try:
            if args.instructions:
                before = per_tick(base, args.ticks_short, args.ticks_long)
                after = per_tick(ROOT, args.ticks_short, args.ticks_long)
                print(f"instructions per base tick (callgrind; {args.ticks_long} - "
                      f"{args.ticks_short} ticks): before ({args.base}) {before:,.0f}, after "
                      f"{after:,.0f}, after/before {after / before:.3f}")
                return
            runs: dict[str, list[dict]] = {"before": [], "after": []}
            for i in range(args.repeats):
                print(f"sample {i + 1}/{args.repeats} ...", file=sys.stderr, flush=True)
                runs["before"].append(sample(base, args.ticks))
                runs["after"].append(sample(ROOT, args.ticks))
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(base)],
                           check=False)
    load = os.getloadavg()
    print(f"target as fast as possible, {args.ticks} ticks per sample, {args.repeats} samples "
          f"per version, alternating; before = {args.base}, after = this checkout; load average "
          f"{load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    print(f"{'task':<12}{'before mean/p99 (us)':>24}{'after mean/p99 (us)':>24}"
          f"{'after/before mean':>20}")
    for task in ("controller", "plant", "<tick>"):
        b = (median(runs["before"], task, "mean_us"), median(runs["before"], task, "p99_us"))
        a = (median(runs["after"], task, "mean_us"), median(runs["after"], task, "p99_us"))
        print(f"{task:<12}{b[0]:>15.1f}/{b[1]:<8.1f}{a[0]:>15.1f}/{a[1]:<8.1f}"
              f"{a[0] / b[0]:>20.3f}")
    wb = statistics.median(s["wall_per_s"] for s in runs["before"])
    wa = statistics.median(s["wall_per_s"] for s in runs["after"])
    print(f"{'wall/sim s':<12}{wb:>24.3f}{wa:>24.3f}{wa / wb:>20.3f}")


if __name__ == "__main__":
    main()
