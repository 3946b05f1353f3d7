"""`brahma device`: run a device node, the stand-in for one physical Maxon motor with its encoder
(hybrid HIL, spec §0, §7 H2/H4), in this process."""

from __future__ import annotations

import argparse
from pathlib import Path

from brahma.errors import ConfigError, UsageError

_DESCRIPTION = """\
Run a device node: one DC motor + gearhead + encoder + load, modelled with more detail than the
plant (full armature, stick-slip friction, backlash, DAC/encoder/ADC quantization, noise, and a
unit whose parameters differ from the nominal ones), on the rig's Zenoh link.

It subscribes to the DAC frames on 'dac' (code --channel of each frame) and publishes its
counter on 'device/<channel>/sensors', heartbeats and status reports. The target reaches it with
brahma.io.device_board (DeviceDac, DeviceQuadrature). Modes: 'free' runs on the node's own clock
with a watchdog (no DAC frame for --watchdog-s: 0 V); 'lockstep' advances one period per DAC
frame and answers each with the count for that tick. STOP on 'command' (or SIGTERM) ends the
run and prints a JSON summary on standard output."""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("device", help="run a device node (a simulated physical motor)",
                       description=_DESCRIPTION,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--node-id", type=int, required=True, help="this node's id on the link")
    p.add_argument("--listen", action="append", default=[],
                   help="endpoint to listen on, e.g. tcp/127.0.0.1:7448 (repeatable)")
    p.add_argument("--connect", action="append", default=[],
                   help="endpoint of a peer to connect to (repeatable)")
    p.add_argument("--rig", default="default", help="rig name (the key prefix brahma/<rig>/)")
    p.add_argument("--channel", type=int, default=0,
                   help="device channel: the DAC channel it drives from (0..15) and its "
                   "topics device/<channel>/... (default 0)")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the unit's tolerance draw and of the sensor noise (default 0)")
    p.add_argument("--mode", default="free", help="free | lockstep (default free)")
    p.add_argument("--period-s", type=float, default=1e-3,
                   help="own loop period, or the period advanced per frame in lockstep "
                   "(default 0.001)")
    p.add_argument("--substep-s", type=float, default=1e-4,
                   help="model integration sub-step (default 0.0001)")
    p.add_argument("--unit", default="bench-1",
                   help="named unit parameter set: bench-1 (default) | nominal")
    p.add_argument("--exact-unit", action="store_true",
                   help="use the named unit as is, without the seeded tolerance draw")
    p.add_argument("--load", default="finger",
                   help="finger (a finger joint: inertia + gravity; default) | inertia")
    p.add_argument("--finger", default="IV",
                   help="finger of the finger load (default IV, as in the hybrid rig)")
    p.add_argument("--joint", default="theta5",
                   help="joint of the finger load, theta3..theta6 (default theta5, as in H4)")
    p.add_argument("--load-inertia", type=float, default=1e-5,
                   help="inertia of the 'inertia' load, kg*m^2 (default 1e-5)")
    p.add_argument("--encoder-jitter-counts", type=float, default=0.0,
                   help="encoder edge jitter, std in counts (default 0)")
    p.add_argument("--current-noise-v", type=float, default=0.002,
                   help="current monitor noise at the ADC, V std (default 0.002)")
    p.add_argument("--watchdog-s", type=float, default=0.1,
                   help="free mode: no DAC frame for this long disables the amplifier")
    p.add_argument("--heartbeat-s", type=float, default=0.05, help="heartbeat period")
    p.add_argument("--idle-timeout-s", type=float, default=0.0,
                   help="exit (code 3) after this long without DAC frames or commands "
                   "(default 0: never)")
    p.add_argument("--params", type=Path, default=None, help="hand parameter file (TOML)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from brahma.hil import device_model as dm
    from brahma.hil.device_node import NodeConfig, serve
    from brahma.model.params import load_hand

    if not args.listen and not args.connect:
        raise UsageError("give at least one --listen or --connect endpoint")
    try:
        sensing = dm.Sensing(encoder_jitter_counts=args.encoder_jitter_counts,
                             current_noise_v=args.current_noise_v)
        model, noise_seed = dm.build_named(
            args.unit, seed=args.seed, tolerance=not args.exact_unit, load=args.load,
            finger=args.finger, joint=args.joint, load_inertia=args.load_inertia,
            sensing=sensing, substep_s=args.substep_s, hand=load_hand(args.params))
        config = NodeConfig(node_id=args.node_id, channel=args.channel, rig=args.rig,
                            listen=tuple(args.listen), connect=tuple(args.connect),
                            mode=args.mode, period_s=args.period_s, watchdog_s=args.watchdog_s,
                            heartbeat_s=args.heartbeat_s, idle_timeout_s=args.idle_timeout_s)
    except ConfigError as e:
        raise UsageError(str(e)) from None
    return serve(model, dm.initial_state(model, noise_seed), config)
