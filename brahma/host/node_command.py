"""`python -m brahma.host.node_command COMMAND ARGS...`: one `brahma` subcommand with only its own
module imported and its own parser built (the full CLI builds every command's parser, reading
their constants from several module sources). The rig launcher (`brahma.hil.launcher`) starts
the dashboard this way (the other nodes run from their plans: `python -m brahma.hil.nodes.<role>
--plan FILE`). Errors are printed as `brahma` prints them."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from brahma.errors import BrahmaError
from brahma.host import commands


def node_command(argv: Sequence[str]) -> int:
    """Run `brahma COMMAND ARGS...` (module docstring); the exit code."""
    if not argv:
        print("usage: python -m brahma.host.node_command COMMAND [ARGS...]", file=sys.stderr)
        return 2
    module = importlib.import_module(f"{commands.__name__}.{argv[0]}")
    parser = argparse.ArgumentParser(prog="brahma")
    module.register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(list(argv))
    try:
        return int(args.func(args) or 0)
    except BrahmaError as exc:
        print(f"brahma {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(node_command(sys.argv[1:]))
