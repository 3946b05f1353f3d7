"""The `brahma` command line: subcommands are discovered from `brahma.host.commands`."""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from brahma import __version__
from brahma.errors import BrahmaError
from brahma.host import commands


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="brahma",
        description="Hardware-in-the-loop development of robotic hands (reference: BRAHMA).",
    )
    parser.add_argument("--version", action="version", version=f"brahma {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"{commands.__name__}.{info.name}")
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except BrahmaError as exc:  # errors at the edge name what was wrong: no traceback
        print(f"brahma {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
