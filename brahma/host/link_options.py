"""The link's authentication options of the node commands (`brahma controller`, `brahma
device`): the run's key file and the node ids allowed to send (docs/link.md). Standard library
only: the parsers are built for --help."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_link_auth(p: argparse.ArgumentParser) -> None:
    p.add_argument("--link-key", type=Path, default=None, metavar="FILE",
                   help="the run's link key (a 0600 file; `brahma run` writes link.key in the "
                   "run directory): every message signed and checked (default: none, an "
                   "unauthenticated link)")
    p.add_argument("--link-sender", dest="link_senders", type=int, action="append", default=[],
                   metavar="ID", help="a node id allowed to send (repeat; default: any "
                   "holder of the key)")
