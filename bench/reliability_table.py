"""Run the reliability cases and write docs/reliability.md: every fault, bad input, load and
access case with its measured result (detection, data lost, state reached) and its outcome.

    .venv/bin/python bench/reliability_table.py            # the CI-sized cases (~1.5 min)
    .venv/bin/python bench/reliability_table.py --full     # the long variants: 100 controller
        kills, 20 target kills, 20 E-stops, 1 000 000 fuzzed inputs per fuzzer (~15 min)

It runs `pytest tests/reliability` with BRAHMA_RELIABILITY_RECORD set (each case appends its
measured row, and each test its outcome; tests/reliability/conftest.py) and, with --full,
BRAHMA_RELIABILITY_FULL=1; then bench/bench_fuzz_params.py and bench/bench_fuzz_schema.py for
the fuzz rows. Known gaps are the strict-xfail tests: listed with their reasons. Exit status
1 if a test failed or a fuzz run had unhandled inputs.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "reliability.md"
SOAK_DIR = ROOT / "docs" / "soak"  # bench/bench_soak.py --save docs/soak/<variant>.txt
GROUPS = ("fault", "bad input", "access", "load", "fuzz")
GROUP_TITLES = {"fault": "Faults", "bad input": "Bad input", "access": "Access control",
                "load": "Load", "fuzz": "Fuzzing"}

INJECT_DOC = """\
## Injecting faults

`brahma.wire.faults` injects link faults on the publish side of a node (`FaultyLink`, or
`open_link(..., inject=SPEC)`; `set_faults` changes them mid-run) and freezes or kills node
processes (`pause` / `resume` / `paused` = SIGSTOP / SIGCONT, `kill` = SIGKILL). The spec
string, e.g. `drop=0.1,delay=5ms,jitter=2ms,dup=0.01,reorder=0.05,seed=1`:

| key | value | effect |
|---|---|---|
| `drop` | probability (0.1 or 10%) | the message is not sent: the receiver counts a gap (lost) |
| `dup` | probability | sent twice: the receiver counts a duplicate, delivers it once |
| `reorder` | probability | held, sent right after the next message of its topic (or after `hold`) |
| `delay` | duration (`500us`, `5ms`, `0.2s`) | added latency (in the receiver's one-way latency) |
| `jitter` | duration <= delay | each delay uniform in delay +- jitter (messages may overtake) |
| `hold` | duration, default 50ms | longest a reordered message waits for a successor |
| `seed` | integer >= 0 | the decisions; each topic has its own stream, so runs are reproducible |
| `topics` | names or patterns joined by `+` | only these topics (default all) |
| `nodes` | rig node names joined by `+` | only these nodes (default all) |

`""` or `none`: no fault. A bad spec raises `FaultSpecError` (a ConfigError) naming the item.
"""


def machine() -> str:
    return (f"{platform.python_implementation()} {platform.python_version()}, "
            f"{os.cpu_count()} CPUs, Linux {platform.release()}")


def run_tests(full: bool, select: str | None) -> tuple[list[dict], dict[str, dict], str, int]:
    """(rows, outcome per test id, pytest's summary line, exit code)."""
    with tempfile.TemporaryDirectory() as tmp:
        rec = Path(tmp) / "rows.jsonl"
        env = dict(os.environ, BRAHMA_RELIABILITY_RECORD=str(rec),
                   COLUMNS="1000")  # else pytest cuts the reason off its FAILED lines
        if full:
            env["BRAHMA_RELIABILITY_FULL"] = "1"
        cmd = [sys.executable, "-m", "pytest", "tests/reliability", "-q", "-p",
               "no:cacheprovider", *(["-k", select] if select else [])]
        print(f"reliability_table: {' '.join(cmd[2:])}{' (full)' if full else ''} ...",
              file=sys.stderr, flush=True)
        proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True,
                              check=False)
        lines = rec.read_text().splitlines() if rec.exists() else []
    rows, outcomes = [], {}
    for line in lines:
        d = json.loads(line)
        if "outcome" in d:
            outcomes[d["test"]] = d
        else:
            rows.append(d)
    tail = [ln for ln in proc.stdout.splitlines() if ln.strip()]
    summary = tail[-1].strip("= ") if tail else "(no output)"
    for ln in tail:  # pytest's short summary: "FAILED <test> - <message>"
        if ln.startswith("FAILED "):
            test, _, why = ln[len("FAILED "):].partition(" - ")
            outcomes.setdefault(test, {"test": test, "outcome": "failed"})["why"] = why
    if proc.returncode not in (0, 1):
        print(proc.stdout[-3000:], proc.stderr[-3000:], file=sys.stderr)
    return rows, outcomes, summary, proc.returncode


def fuzz_rows(full: bool) -> tuple[list[dict], bool]:
    """Rows of the two fuzz benches; whether either had unhandled inputs."""
    rows, bad = [], False
    for script, n in (("bench_fuzz_params.py", 1_000_000 if full else 100_000),
                      ("bench_fuzz_schema.py", 1_000_000 if full else 100_000)):
        print(f"reliability_table: {script} --n {n} ...", file=sys.stderr, flush=True)
        proc = subprocess.run([sys.executable, str(ROOT / "bench" / script), "--n", str(n)],
                              cwd=ROOT, capture_output=True, text=True, check=False)
        out = proc.stdout
        bad |= proc.returncode != 0
        if script == "bench_fuzz_params.py":
            counts = dict(re.findall(r"^(accepted|accepted, not as sent|unhandled|refused: "
                                     r"ParameterError|refused: other ConfigError)\s+(\d+)$",
                                     out, flags=re.M))
            rows.append({"group": "fuzz", "case": f"ParamServer.request, {n:,} generated "
                         "requests (names, kinds, shapes, dtypes, NaN/Inf, huge, str, nested)",
                         "expected": "only ParameterError / ConfigError; accepted = as sent",
                         "detection": f"refused {counts.get('refused: ParameterError', '?')} "
                                      f"(ParameterError), accepted {counts.get('accepted')}",
                         "data_lost": f"{counts.get('accepted, not as sent', '?')} accepted "
                                      "values changed silently (ints outside int64 wrapped)",
                         "state": f"unhandled: {counts.get('unhandled', '?')}", "n": n,
                         "result": "pass" if proc.returncode == 0 else "FAIL"})
        else:
            unhandled = re.search(r"unhandled: (\d+)", out)
            canonical = re.search(r"not canonical: (\d+)", out)
            accepted = re.search(r"^accepted\s+(\d+)", out, flags=re.M)
            rows.append({"group": "fuzz", "case": f"link message decoder, {n:,} generated "
                         "inputs (random, mutated, resealed payloads)",
                         "expected": "only MessageError with a Reason; accepted re-encodes",
                         "detection": f"accepted {accepted.group(1) if accepted else '?'}, "
                                      "the rest refused with a reason",
                         "data_lost": "-", "state": f"unhandled: "
                         f"{unhandled.group(1) if unhandled else '?'}, not canonical: "
                         f"{canonical.group(1) if canonical else '?'}", "n": n,
                         "result": "pass" if proc.returncode == 0 else "FAIL"})
    return rows, bad


def cell(v: Any) -> str:
    return str(v).replace("|", "\\|").replace("\n", " ")


def render(rows: list[dict], outcomes: dict[str, dict], summary: str, full: bool,
           took_s: float) -> str:
    by_group: dict[str, list[dict]] = defaultdict(list)
    for r in rows:
        r.setdefault("result", outcomes.get(r.get("test", ""), {}).get("outcome", "?"))
        by_group[r["group"]].append(r)
    out = ["# Reliability", "",
           "Every fault, bad input, load and access case of `tests/reliability/` with what was "
           "measured. Regenerated by `bench/reliability_table.py` "
           f"({'--full: the long variants' if full else 'the CI-sized cases'}) on "
           f"{time.strftime('%Y-%m-%d')}, {machine()}, in {took_s:.0f} s; "
           f"`pytest tests/reliability`: {summary}.", "",
           "Columns: the expected detection and safe state; the measured detection (ticks at "
           "1 kHz, or ms); the data lost; the state reached; n = repetitions or inputs; the "
           "test's outcome. A HIL rig drives real motors: no fault may leave an actuator "
           "energized, lose recorded data beyond the log's flush bound, or let an "
           "unauthenticated client change anything.", ""]
    for g in GROUPS:
        if not by_group.get(g):
            continue
        out += [f"## {GROUP_TITLES[g]}", "",
                "| case | expected | detection (measured) | data lost | state reached | n | "
                "result |", "|---|---|---|---|---|---|---|"]
        out += [f"| {cell(r['case'])} | {cell(r['expected'])} | {cell(r['detection'])} | "
                f"{cell(r['data_lost'])} | {cell(r['state'])} | {r.get('n', 1)} | "
                f"{r['result']} |" for r in by_group[g]]
        out.append("")
    out += soak_section(SOAK_DIR)
    gaps = sorted((o for o in outcomes.values() if o["outcome"] == "xfail"),
                  key=lambda o: o["reason"])
    if gaps:
        out += ["## Known gaps", "",
                "Strict xfail tests: each fails today for the reason given (reported); it "
                "turns into a failure when the gap is fixed, so that the mark is removed.", "",
                "| gap | test |", "|---|---|"]
        seen: dict[str, list[str]] = defaultdict(list)
        for o in gaps:
            seen[o["reason"]].append(o["test"].split("::", 1)[1])
        out += [f"| {cell(reason)} | {cell(', '.join(t))} |" for reason, t in seen.items()]
        out.append("")
    failed = [o for o in outcomes.values() if o["outcome"] == "failed"]
    if failed:
        out += ["## Failed", "", *[f"- `{o['test']}`: {o.get('why', '')}" for o in failed], ""]
    out += [INJECT_DOC]
    return "\n".join(out)


def soak_section(folder: Path) -> list[str]:
    """The soak reports (30 min each, not rerun here) as `bench/bench_soak.py` printed them."""
    reports = sorted(folder.glob("*.txt"))
    if not reports:
        return []
    out = ["## Soak", "",
           "The classical rig for a long run (`bench/bench_soak.py`; bound: no node's memory "
           "grows more than 5 MB after the warm-up). Not rerun by this script: each report is "
           "the file `bench/bench_soak.py --minutes 30 [--variant load] --save "
           "docs/soak/<variant>.txt` wrote (its first line has the date and the machine).", ""]
    for f in reports:
        out += [f"### {f.stem}", "", "```", f.read_text().rstrip(), "```", ""]
    return out


def refresh_soak(doc: Path) -> int:
    """Replace the Soak section of `doc` (or add it before Known gaps / Injecting faults)."""
    text = doc.read_text()
    section = "\n".join(soak_section(SOAK_DIR))
    start = text.find("## Soak\n")
    if start >= 0:
        end = text.find("\n## ", start + 1)
        text = text[:start] + section + "\n" + text[end + 1:]
    else:
        at = min(i for i in (text.find("## Known gaps"), text.find("## Injecting faults"),
                             len(text)) if i >= 0)
        text = text[:at] + section + "\n" + text[at:]
    doc.write_text(text)
    print(f"reliability_table: Soak section of {doc} replaced", file=sys.stderr)
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--full", action="store_true", help="the long variants (bench)")
    p.add_argument("-k", dest="select", default=None, help="pytest -k selection")
    p.add_argument("--no-fuzz", action="store_true", help="skip the fuzz benches")
    p.add_argument("--out", type=Path, default=DOC)
    p.add_argument("--soak-only", action="store_true",
                   help="only replace the Soak section of --out with docs/soak/*.txt (after a "
                   "new soak run; the other rows are kept)")
    args = p.parse_args(argv)
    if args.soak_only:
        return refresh_soak(args.out)
    t0 = time.monotonic()
    rows, outcomes, summary, code = run_tests(args.full, args.select)
    bad_fuzz = False
    if not args.no_fuzz:
        extra, bad_fuzz = fuzz_rows(args.full)
        rows += extra
    text = render(rows, outcomes, summary, args.full, time.monotonic() - t0)
    args.out.write_text(text)
    print(text)
    print(f"reliability_table: wrote {args.out} ({len(rows)} rows; {summary})", file=sys.stderr)
    return 1 if code != 0 or bad_fuzz else 0


if __name__ == "__main__":
    sys.exit(main())
