"""`brahma device`: run a device node, the stand-in for physical Maxon motors with their
encoders (hybrid HIL, spec §0, §7 H2/H4), in this process: one channel, or several like a
multi-axis drive (one process, one clock, one node id)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from brahma.errors import ConfigError, UsageError

_DESCRIPTION = """\
Run a device node: DC motor + gearhead + encoder + load, modelled with more detail than the
plant (full armature, stick-slip friction, backlash, DAC/encoder/ADC quantization, noise, and a
unit whose parameters differ from the nominal ones), on the rig's Zenoh link.

It subscribes to the DAC frames on 'dac' (code --channel of each frame) and publishes its
counter on 'device/<channel>/sensors', heartbeats and status reports. The target reaches it with
brahma.hil.device_board (DeviceDac, DeviceQuadrature). Modes: 'free' runs on the node's own clock
with a watchdog (no DAC frame for --watchdog-s: 0 V); 'lockstep' advances one period per DAC
frame and answers each with the count for that tick. STOP on 'command' (or SIGTERM) ends the
run and prints a JSON summary on standard output.

Several channels (a multi-axis drive): repeat --channel; each channel has its own motor (unit
draw and noise from its --seed, load from its --finger/--joint, its --substep-s). Give each of
those once (for every channel) or once per --channel, in the same order:
  brahma device --node-id 16 --connect EP --channel 0 --joint theta3 --seed 0 \\
                --channel 1 --joint theta4 --seed 1
One loop and one watchdog serve them all; ESTOP, RESET and a model fault act on every channel."""

# per-channel options: (dest, type, default, help); each given 0, 1 or one time per --channel
_PER_CHANNEL: tuple[tuple[str, type, Any, str], ...] = (
    ("seed", int, 0, "seed of the unit's tolerance draw and of the sensor noise (default 0)"),
    ("finger", str, "IV", "finger of the finger load (default IV, as in the hybrid rig)"),
    ("joint", str, "theta5", "joint of the finger load, theta3..theta6 (default theta5, as in "
     "H4)"),
    ("substep_s", float, 1e-4, "model integration sub-step (default 0.0001)"),
)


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
    p.add_argument("--channel", type=int, action="append", default=None,
                   help="device channel: the DAC channel it drives from (0..15) and its "
                   "topics device/<channel>/...; repeatable: one node serving several "
                   "channels (default: one channel, 0)")
    for dest, kind, _, text in _PER_CHANNEL:
        p.add_argument("--" + dest.replace("_", "-"), dest=dest, type=kind, action="append",
                       default=None, help=text + "; once, or once per --channel")
    p.add_argument("--mode", default="free", help="free | lockstep (default free)")
    p.add_argument("--period-s", type=float, default=1e-3,
                   help="own loop period, or the period advanced per frame in lockstep "
                   "(default 0.001)")
    p.add_argument("--unit", default="bench-1",
                   help="named unit parameter set: bench-1 (default) | nominal")
    p.add_argument("--exact-unit", action="store_true",
                   help="use the named unit as is, without the seeded tolerance draw")
    p.add_argument("--load", default="finger",
                   help="finger (a finger joint: inertia + gravity; default) | inertia")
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
    p.add_argument("--no-rt", action="store_true",
                   help="no real-time settings (default: SCHED_FIFO for the loop and the link's "
                   "threads, mlockall, collector frozen)")
    p.add_argument("--fifo-priority", type=int, default=75,
                   help="SCHED_FIFO priority of the loop and the link's threads (default 75: "
                   "under the target's executive, 80, over the controller node, 70)")
    p.set_defaults(func=run)


def per_channel(args: argparse.Namespace) -> list[dict[str, Any]]:
    """Each --channel with its own --seed, --finger, --joint, --substep-s: an option given once
    (or not at all: its default) holds for every channel, one given as many times as --channel
    pairs with the channels in order; any other count is refused, naming the option."""
    channels = args.channel or [0]  # (distinct and in range: checked by NodeConfig)
    out: list[dict[str, Any]] = [{"channel": k} for k in channels]
    for dest, _, default, _ in _PER_CHANNEL:
        given = getattr(args, dest)
        values = [default] if given is None else given
        if len(values) == 1:
            values = values * len(channels)
        elif len(values) != len(channels):
            raise UsageError(
                f"--{dest.replace('_', '-')} given {len(values)} times ({values}) for "
                f"{len(channels)} --channel values {channels}: give it once (for every "
                "channel) or once per --channel, in the same order")
        for item, v in zip(out, values, strict=True):
            item[dest] = v
    return out


def run(args: argparse.Namespace) -> int:
    from brahma.hil import device_model as dm
    from brahma.hil.nodes.device import NodeConfig, serve
    from brahma.model.params import load_hand
    from brahma.rt.rtsetup import apply_node_rt

    if not args.listen and not args.connect:
        raise UsageError("give at least one --listen or --connect endpoint")
    channels = per_channel(args)
    try:
        sensing = dm.Sensing(encoder_jitter_counts=args.encoder_jitter_counts,
                             current_noise_v=args.current_noise_v)
        hand = load_hand(args.params)
        models, states = [], []
        for c in channels:
            try:
                model, noise_seed = dm.build_named(
                    args.unit, seed=c["seed"], tolerance=not args.exact_unit, load=args.load,
                    finger=c["finger"], joint=c["joint"], load_inertia=args.load_inertia,
                    sensing=sensing, substep_s=c["substep_s"], hand=hand)
            except ConfigError as e:
                raise ConfigError(f"channel {c['channel']}: {e}" if len(channels) > 1
                                  else str(e)) from None
            models.append(model)
            states.append(dm.initial_state(model, noise_seed))
        config = NodeConfig(node_id=args.node_id, channels=tuple(c["channel"] for c in channels),
                            rig=args.rig, listen=tuple(args.listen),
                            connect=tuple(args.connect), mode=args.mode,
                            period_s=args.period_s, watchdog_s=args.watchdog_s,
                            heartbeat_s=args.heartbeat_s, idle_timeout_s=args.idle_timeout_s)
    except ConfigError as e:
        raise UsageError(str(e)) from None
    if not 1 <= args.fifo_priority <= 99:
        raise UsageError(f"--fifo-priority must be in 1..99, got {args.fifo_priority}")
    if not args.no_rt:  # the link's threads, opened by serve from this thread, inherit it
        apply_node_rt(args.fifo_priority, "brahma device")
    return serve(models, states, config)
