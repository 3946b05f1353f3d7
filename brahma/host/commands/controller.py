"""`brahma controller`: run a rig's controller node, the classical HIL's "control hardware"
(spec §0, §7 H3; `brahma.hil.nodes.controller`), in this process."""

from __future__ import annotations

import argparse
from pathlib import Path

from brahma.hil.plan import ControllerPlan
from brahma.host.link_options import add_link_auth

_DESCRIPTION = """\
Run the servo controller of a rig as its own node on the Zenoh link. Each controller period the
target sends the quadrature counter readings of every channel (topic ctl/sensors); the node
answers with the IP220 DAC codes for the same tick (ctl/dac), computed by the same ServoNode the
target runs in process. Parameters (K, reference.*, output.enable) come from the target
(ctl/param): all of them before the run (the target does not start until the node acked
them), then every change it makes, from External Mode or its schedule.

It prints {"ready": true, ...} on standard output once a peer is connected, and a JSON summary
at the end. STOP (topic command) or SIGINT/SIGTERM end it (exit 0); with no sensor frame for
--target-timeout-s after the first it sends 0 V and exits 4 (target lost); with no frame and no
command for --idle-timeout-s from the start it exits 3."""


def register(sub: argparse._SubParsersAction) -> None:
    d = ControllerPlan  # every default is the plan's
    p = sub.add_parser("controller", help="run a rig's controller node (classical HIL)",
                       description=_DESCRIPTION,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--rig", default=d.rig,
                   help="bundled rig name or rig TOML file (default %(default)s): fingers, "
                        "rates")
    p.add_argument("--node-id", type=int, default=d.node_id,
                   help="this node's id (default %(default)s)")
    p.add_argument("--target-node", type=int, default=d.target_node,
                   help="the target's id (default %(default)s)")
    p.add_argument("--listen", action="append", default=[],
                   help="endpoint to listen on, e.g. tcp/127.0.0.1:7448 (repeatable)")
    p.add_argument("--connect", action="append", default=[],
                   help="the target's endpoint, e.g. tcp/127.0.0.1:7447 (repeatable)")
    p.add_argument("--log", type=Path, default=d.log, metavar="NODE.mcap",
                   help="MCAP log of the node's own view (taps, parameters, summary)")
    p.add_argument("--hand", type=Path, default=d.hand, metavar="HAND.toml",
                   help="hand parameter file (default: the built-in BRAHMA hand)")
    p.add_argument("--target-timeout-s", type=float, default=d.target_timeout_s,
                   help="no sensor frame for this long after the first: target lost "
                        "(default %(default)s)")
    p.add_argument("--idle-timeout-s", type=float, default=d.idle_timeout_s,
                   help="no frame and no command for this long from the start: exit 3 "
                        "(default %(default)s; 0: never)")
    p.add_argument("--ready-timeout-s", type=float, default=d.ready_timeout_s,
                   help="seconds to wait for the target to connect (default %(default)s)")
    p.add_argument("--inject", default=d.inject, metavar="SPEC",
                   help="link faults on this node's publishers (brahma.wire.faults spec, e.g. "
                        "drop=0.1,delay=2ms; nodes=... selects by rig node name)")
    p.add_argument("--node-name", default=d.node_name,
                   help="this node's name in the rig, for --inject's nodes= (default "
                        "%(default)s)")
    add_link_auth(p)
    p.add_argument("--no-rt", dest="rt", action="store_false",
                   help="no real-time settings (default: mlockall, gc freeze, and SCHED_FIFO "
                        "for the link's threads, which run the controller)")
    p.add_argument("--fifo-priority", type=int, default=d.fifo_priority,
                   help="SCHED_FIFO priority of the link's threads (default %(default)s)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from brahma.hil.nodes.controller import run as run_node

    return run_node(ControllerPlan.from_args(args))
