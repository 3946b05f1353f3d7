"""`brahma log info RUN.mcap` and `brahma log export RUN.mcap --out DIR`: inspect and export
run logs."""

from __future__ import annotations

import argparse
from pathlib import Path

from brahma.errors import UsageError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("log", help="inspect or export a run log (MCAP)",
                       description="Inspect or export a run log written by RunLogWriter.")
    cmds = p.add_subparsers(dest="log_command", metavar="ACTION", required=True)
    info = cmds.add_parser("info", help="summary: metadata, signals, parameter changes")
    info.add_argument("log", type=Path, help="run log (.mcap)")
    info.set_defaults(func=run_info)
    exp = cmds.add_parser("export", help="export signals, parameters and timing to CSV")
    exp.add_argument("log", type=Path, help="run log (.mcap)")
    exp.add_argument("--out", required=True, type=Path, help="output directory")
    exp.set_defaults(func=run_export)


def _existing(path: Path) -> Path:
    if not path.is_file():
        raise UsageError(f"no such run log: {path}")
    return path


def run_info(args: argparse.Namespace) -> int:
    from brahma.logs import read_log

    log = read_log(_existing(args.log))
    state = "complete" if log.complete else \
        f"cut short (no footer; read {log.read_bytes} of {log.size_bytes} bytes)"
    print(f"{args.log}: {log.size_bytes} bytes, {state}")
    for key, value in log.metadata.items():
        print(f"  {key}: {value}")
    if log.end is not None:
        print(f"  closed: {log.end.get('samples_written')} samples written, "
              f"{log.end.get('samples_dropped')} dropped")
    print(f"signals ({len(log.signals)}):")
    for name, sig in log.signals.items():
        span = (f"t {sig.t[0]:.6g} .. {sig.t[-1]:.6g} s, ticks {sig.ticks[0]} .. "
                f"{sig.ticks[-1]}") if sig.t.size else "no samples"
        print(f"  {name} [{', '.join(log.fields[name])}]: {sig.t.size} samples, {span}")
    print(f"parameter changes: {len(log.params)}")
    for p in log.params[-10:]:
        print(f"  tick {p.tick}: {p.name} v{p.version} = {p.value!r}")
    print(f"timing snapshots: {len(log.timing)}")
    if log.timing:
        print(f"  last: {log.timing[-1]}")
    return 0


def run_export(args: argparse.Namespace) -> int:
    from brahma.logs import export_csv

    paths = export_csv(_existing(args.log), args.out)
    print(f"wrote {len(paths)} files to {args.out}")
    return 0
