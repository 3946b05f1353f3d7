"""`brahma export urdf|mjcf --out FILE [--params FILE] [--fingers III,IV,V]`: the hand model."""

from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path

from brahma.errors import ConfigError, UsageError
from brahma.model.choices import FINGERS

# format -> (module, function(hand, fingers) -> text); imported when the command runs
_FORMATS = {"urdf": ("brahma.model.urdf", "hand_urdf"), "mjcf": ("brahma.model.mjcf", "hand_mjcf")}


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("export", help="write the hand as URDF or MJCF",
                       description="Write the hand model (thesis §2.3 frames, SI units) as URDF "
                       "(ROS, Pinocchio) or MJCF (MuJoCo).")
    p.add_argument("format", choices=sorted(_FORMATS), help="output format")
    p.add_argument("--out", required=True, help="output file, or '-' for standard output")
    p.add_argument("--params", type=Path, default=None,
                   help="hand parameter file (TOML; default: the bundled BRAHMA hand)")
    p.add_argument("--fingers", default=None,
                   help=f"comma-separated subset of {','.join(FINGERS)} (default: all); "
                   "written in the order I..V")
    p.set_defaults(func=run)


def _fingers(text: str | None) -> tuple[str, ...] | None:
    from brahma.model.urdf import select_fingers

    if text is None:
        return None
    try:
        return select_fingers(text.split(","))
    except ConfigError as exc:
        raise UsageError(f"--fingers {text!r}: {exc}") from exc


def run(args: argparse.Namespace) -> int:
    from brahma.model.params import load_hand

    fingers = _fingers(args.fingers)
    hand = load_hand(args.params)
    module, function = _FORMATS[args.format]
    text = getattr(importlib.import_module(module), function)(hand, fingers)
    if args.out == "-":
        sys.stdout.write(text)
        return 0
    out = Path(args.out)
    try:
        out.write_text(text)
    except OSError as exc:
        raise UsageError(f"--out {out}: cannot write: {exc.strerror or exc}") from exc
    print(f"wrote {args.format} of fingers {','.join(fingers or FINGERS)} to {out}",
          file=sys.stderr)
    return 0
