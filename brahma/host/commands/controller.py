"""`brahma controller`: run a rig's controller node, the classical HIL's "control hardware"
(spec §0, §7 H3; `brahma.hil.nodes.controller`), in this process."""

from __future__ import annotations

import argparse
from pathlib import Path

from brahma.errors import ConfigError, UsageError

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
    p = sub.add_parser("controller", help="run a rig's controller node (classical HIL)",
                       description=_DESCRIPTION,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--rig", default="classical",
                   help="bundled rig name or rig TOML file (default classical): fingers, rates")
    p.add_argument("--node-id", type=int, default=2, help="this node's id (default 2)")
    p.add_argument("--target-node", type=int, default=1, help="the target's id (default 1)")
    p.add_argument("--listen", action="append", default=[],
                   help="endpoint to listen on, e.g. tcp/127.0.0.1:7448 (repeatable)")
    p.add_argument("--connect", action="append", default=[],
                   help="the target's endpoint, e.g. tcp/127.0.0.1:7447 (repeatable)")
    p.add_argument("--log", type=Path, default=None, metavar="NODE.mcap",
                   help="MCAP log of the node's own view (taps, parameters, summary)")
    p.add_argument("--hand", type=Path, default=None, metavar="HAND.toml",
                   help="hand parameter file (default: the built-in BRAHMA hand)")
    p.add_argument("--target-timeout-s", type=float, default=0.5,
                   help="no sensor frame for this long after the first: target lost "
                        "(default 0.5)")
    p.add_argument("--idle-timeout-s", type=float, default=120.0,
                   help="no frame and no command for this long from the start: exit 3 "
                        "(default 120; 0: never)")
    p.add_argument("--ready-timeout-s", type=float, default=60.0,
                   help="seconds to wait for the target to connect (default 60)")
    p.add_argument("--inject", default=None, metavar="SPEC",
                   help="link faults on this node's publishers (brahma.wire.faults spec, e.g. "
                        "drop=0.1,delay=2ms; nodes=... selects by rig node name)")
    p.add_argument("--node-name", default="controller",
                   help="this node's name in the rig, for --inject's nodes= (default "
                        "controller)")
    p.add_argument("--no-rt", action="store_true",
                   help="no real-time settings (default: mlockall, gc freeze, and SCHED_FIFO "
                        "for the link's threads, which run the controller)")
    p.add_argument("--fifo-priority", type=int, default=70,
                   help="SCHED_FIFO priority of the link's threads (default 70)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import sys

    import numpy as np

    from brahma.blocks.servo_node import ServoNode
    from brahma.hil.nodes.controller import ControllerConfig, ControllerNode, serve
    from brahma.hil.rig import load_rig
    from brahma.hil.scenario import scenario_for
    from brahma.hil.target_params import default_values, param_specs
    from brahma.io.encoder import EncoderModel
    from brahma.model.params import load_hand
    from brahma.rt.rtsetup import apply_node_rt, restore_thread
    from brahma.wire.faults import open_link

    if not args.listen and not args.connect:
        raise UsageError("give at least one --listen or --connect endpoint")
    rig = load_rig(args.rig)
    try:
        hand = load_hand(args.hand)
        sc = scenario_for(rig)
        joints = tuple(rig.joint_names)
        m = len(joints)
        # the servo of the m joints: state [angles; rates], tracked outputs the angles (Eq. 4.4);
        # K arrives from the target before the first frame (the node designs nothing itself)
        K = np.zeros((m, 3 * m))
        E = np.hstack([np.eye(m), np.zeros((m, m))])
        encoder = EncoderModel.from_actuator(hand.actuator)
        servo = ServoNode(K, E, encoder, sc.controller_period_s)
        config = ControllerConfig(node_id=args.node_id, target_node=args.target_node,
                                  rig=rig.name, listen=tuple(args.listen),
                                  connect=tuple(args.connect), base_rate_hz=sc.base_rate_hz,
                                  target_timeout_s=args.target_timeout_s,
                                  idle_timeout_s=args.idle_timeout_s)
    except ConfigError as e:
        raise UsageError(str(e)) from None
    restore = None
    if not args.no_rt:  # the link's threads, made while this one is SCHED_FIFO, inherit it
        restore = apply_node_rt(args.fifo_priority, "brahma controller")
    sys.setswitchinterval(0.0005)
    link = open_link(args.node_id, inject=args.inject, node_name=args.node_name, rig=rig.name,
                     listen=list(args.listen), connect=list(args.connect))
    node = ControllerNode(servo, param_specs(m), default_values(sc, joints, K), config,
                          link=link, log_path=args.log, joint_names=joints)
    if restore is not None:  # the log's threads (started by the node's run) at normal priority
        restore_thread(restore)
    print(f"brahma controller: node {args.node_id} for rig {rig.name} ({len(joints)} channels, "
          f"Ts {sc.controller_period_s * 1e3:g} ms); listen {args.listen}, connect "
          f"{args.connect}", file=sys.stderr, flush=True)
    try:
        return serve(node, args.ready_timeout_s)
    finally:
        link.close()
