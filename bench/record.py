"""Run benchmark scripts and record their tables in docs/benchmarks.md.

    .venv/bin/python bench/record.py                      # every bench/bench_*.py, default options
    .venv/bin/python bench/record.py bench_rt_latency --args "--seconds 10"

Each script's section in docs/benchmarks.md is replaced; the others are kept.
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import shlex
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "benchmarks.md"
HEADER = """# Benchmarks

Recorded by `bench/record.py` on the project's reference machine: a 2-core shared VM without a
real-time kernel, so numbers are noisy and latency spikes of several ms occur. Each section is the
verbatim output of one script under `bench/`; rerun a script to refresh its section.
"""


def machine() -> str:
    import numpy as np

    return (f"{platform.python_implementation()} {platform.python_version()}, "
            f"numpy {np.__version__}, {os.cpu_count()} CPUs, {platform.machine()}, "
            f"Linux {platform.release()}")


def sections(text: str) -> dict[str, str]:
    found: dict[str, str] = {}
    for m in re.finditer(r"^## (\S+)\n(.*?)(?=^## |\Z)", text, flags=re.S | re.M):
        found[m.group(1)] = m.group(2).rstrip() + "\n"
    return found


def run(name: str, args: list[str]) -> str:
    script = ROOT / "bench" / f"{name}.py"
    if not script.exists():
        raise SystemExit(f"record: no benchmark {script}")
    print(f"record: running {name} {' '.join(args)} ...", file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, str(script), *args], cwd=ROOT, capture_output=True,
                          text=True, check=False)
    if proc.returncode != 0:
        raise SystemExit(f"record: {name} failed (exit {proc.returncode}):\n{proc.stderr[-4000:]}")
    took = time.perf_counter() - t0
    cmd = " ".join(["python", f"bench/{name}.py", *map(shlex.quote, args)])
    return (f"`{cmd}` — {time.strftime('%Y-%m-%d')}, {took:.0f} s, {machine()}\n\n"
            f"```\n{proc.stdout.rstrip()}\n```\n")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("names", nargs="*", help="benchmark names (default: all bench/bench_*.py)")
    p.add_argument("--args", default="", help="extra arguments for the script (one name only)")
    a = p.parse_args()
    names = a.names or sorted(s.stem for s in (ROOT / "bench").glob("bench_*.py"))
    if a.args and len(names) != 1:
        raise SystemExit("record: --args needs exactly one benchmark name")
    found = sections(DOC.read_text()) if DOC.exists() else {}
    for name in names:
        found[name] = run(name, shlex.split(a.args))
        body = HEADER + "".join(f"\n## {k}\n{v}" for k, v in sorted(found.items()))
        DOC.write_text(body)  # after each script, so a later failure keeps what was measured
    print(f"record: wrote {DOC}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
