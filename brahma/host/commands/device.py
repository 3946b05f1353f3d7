"""`brahma device`: run a device node, the stand-in for physical Maxon motors with their
encoders (hybrid HIL, spec §0, §7 H2/H4), in this process: one channel, or several like a
multi-axis drive (one process, one clock, one node id)."""

from __future__ import annotations

import argparse
from pathlib import Path

from brahma.errors import UsageError
from brahma.hil.plan import ChannelPlan, DevicePlan
from brahma.host.link_options import add_link_auth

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

# per-channel options (ChannelPlan's fields but the channel): (dest, type, help); each given
# 0, 1 or one time per --channel
_PER_CHANNEL: tuple[tuple[str, type, str], ...] = (
    ("seed", int, "seed of the unit's tolerance draw and of the sensor noise"),
    ("finger", str, "finger of the finger load (as in the hybrid rig)"),
    ("joint", str, "joint of the finger load, theta3..theta6 (as in H4)"),
    ("substep_s", float, "model integration sub-step"),
)


def register(sub: argparse._SubParsersAction) -> None:
    d = DevicePlan  # every default is the plan's
    p = sub.add_parser("device", help="run a device node (a simulated physical motor)",
                       description=_DESCRIPTION,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--node-id", type=int, required=True, help="this node's id on the link")
    p.add_argument("--listen", action="append", default=[],
                   help="endpoint to listen on, e.g. tcp/127.0.0.1:7448 (repeatable)")
    p.add_argument("--connect", action="append", default=[],
                   help="endpoint of a peer to connect to (repeatable)")
    p.add_argument("--rig", default=d.rig, help="rig name (the key prefix brahma/<rig>/)")
    p.add_argument("--channel", type=int, action="append", default=None,
                   help="device channel: the DAC channel it drives from (0..15) and its "
                   "topics device/<channel>/...; repeatable: one node serving several "
                   f"channels (default: one channel, {ChannelPlan.channel})")
    for dest, kind, text in _PER_CHANNEL:
        p.add_argument("--" + dest.replace("_", "-"), dest=dest, type=kind, action="append",
                       default=None, help=f"{text} (default {getattr(ChannelPlan, dest)}); "
                       "once, or once per --channel")
    p.add_argument("--mode", default=d.mode, help="free | lockstep (default %(default)s)")
    p.add_argument("--period-s", type=float, default=d.period_s,
                   help="own loop period, or the period advanced per frame in lockstep "
                   "(default %(default)s)")
    p.add_argument("--unit", default=d.unit,
                   help="named unit parameter set: bench-1 | nominal (default %(default)s)")
    p.add_argument("--exact-unit", action="store_true",
                   help="use the named unit as is, without the seeded tolerance draw")
    p.add_argument("--load", default=d.load,
                   help="finger (a finger joint: inertia + gravity) | inertia (default "
                   "%(default)s)")
    p.add_argument("--load-inertia", type=float, default=d.load_inertia,
                   help="inertia of the 'inertia' load, kg*m^2 (default %(default)s)")
    p.add_argument("--encoder-jitter-counts", type=float, default=d.encoder_jitter_counts,
                   help="encoder edge jitter, std in counts (default %(default)s)")
    p.add_argument("--current-noise-v", type=float, default=d.current_noise_v,
                   help="current monitor noise at the ADC, V std (default %(default)s)")
    p.add_argument("--watchdog-s", type=float, default=d.watchdog_s,
                   help="free mode: no DAC frame for this long disables the amplifier "
                   "(default %(default)s)")
    p.add_argument("--heartbeat-s", type=float, default=d.heartbeat_s,
                   help="heartbeat period (default %(default)s)")
    p.add_argument("--idle-timeout-s", type=float, default=d.idle_timeout_s,
                   help="exit (code 3) after this long without DAC frames or commands "
                   "(default %(default)s: never)")
    p.add_argument("--params", dest="hand", type=Path, default=d.hand, metavar="HAND.toml",
                   help="hand parameter file (default: the built-in BRAHMA hand)")
    add_link_auth(p)
    p.add_argument("--no-rt", dest="rt", action="store_false",
                   help="no real-time settings (default: SCHED_FIFO for the loop and the link's "
                   "threads, mlockall, collector frozen)")
    p.add_argument("--fifo-priority", type=int, default=d.fifo_priority,
                   help="SCHED_FIFO priority of the loop and the link's threads (default "
                   "%(default)s: under the target's executive, 80, over the controller node, "
                   "70)")
    p.set_defaults(func=run)


def per_channel(args: argparse.Namespace) -> tuple[ChannelPlan, ...]:
    """Each --channel with its own --seed, --finger, --joint, --substep-s: an option given once
    (or not at all: its default) holds for every channel, one given as many times as --channel
    pairs with the channels in order; any other count is refused, naming the option."""
    channels = args.channel or [ChannelPlan.channel]  # (distinct, in range: NodeConfig's check)
    out: list[dict[str, object]] = [{"channel": k} for k in channels]
    for dest, _, _ in _PER_CHANNEL:
        given = getattr(args, dest)
        values = [getattr(ChannelPlan, dest)] if given is None else given
        if len(values) == 1:
            values = values * len(channels)
        elif len(values) != len(channels):
            raise UsageError(
                f"--{dest.replace('_', '-')} given {len(values)} times ({values}) for "
                f"{len(channels)} --channel values {channels}: give it once (for every "
                "channel) or once per --channel, in the same order")
        for item, v in zip(out, values, strict=True):
            item[dest] = v
    return tuple(ChannelPlan(**item) for item in out)


def run(args: argparse.Namespace) -> int:
    from brahma.hil.nodes.device import run as run_node

    return run_node(DevicePlan.from_args(args, channels=per_channel(args)))
