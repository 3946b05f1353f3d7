"""`brahma target`: run the plant and the servo controller in real time, with the simulated
boards between them (spec §5.3-5.4, §6; `brahma.hil.target`)."""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
from pathlib import Path
from typing import TYPE_CHECKING, Any

from brahma.errors import ConfigError, UsageError
from brahma.hil.scenario_choices import INTEGRATORS, REFERENCE_KINDS
from brahma.host.client_defaults import TOKEN_ENV
from brahma.model.choices import ARMATURES, COUPLINGS

if TYPE_CHECKING:
    from brahma.hil.target import Target

_DESCRIPTION = """\
Run the target: the simulated fingers with their drives (plant, every 1 ms) and the servo
controller (every 4 ms) on the real-time executive. The controller reads quadrature counts from
simulated IP-Quadrature boards and writes codes to a simulated IP220 DAC; the plant reads the DAC
pins and turns the encoder shafts. Default: fingers III, IV, V (12 joints), flexible coupling,
gain K by eigenstructure assignment of {-40x12, -50x12, -60x12} on the rigid, reduced-armature
linear model, against the steps of Eq. 4.17 at t = 0.5 s.

Without --duration it runs until Ctrl-C (SIGINT) or SIGTERM. Any end (also a fault) drives the
DAC outputs to 0 V and closes the log. At exit it prints the timing summary per task and the
real-time settings that took effect. Exit code 0: completed or stopped; 1: fault or overrun.

--params FILE (TOML, or JSON): initial parameter values and timed changes; see
`brahma.hil.target_params` (K, reference.kind, reference.amplitude, reference.t0,
reference.period, reference.duty, reference.omega, output.enable).

--ext tcp/127.0.0.1:PORT serves External Mode while it runs (`brahma ext`, `brahma dashboard`;
`hil.external.target_control`): parameters, signals, live timing, E-stop (outputs latched at 0 V
until reset), reset (re-arm, outputs held at 0 V), start (outputs live again), stop (ends the
run). It prints one JSON line {"ready": true, ...} on stdout when the server listens."""


def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not (v > 0 and v < float("inf")):
        raise argparse.ArgumentTypeError(f"expected a positive finite number, got {text!r}")
    return v


def _non_negative(text: str) -> float:
    if text.strip() in ("0", "0.0"):
        return 0.0
    return _positive(text)


def _count(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return v


def _substeps(text: str) -> int | None:
    return None if text == "auto" else _count(text)


def _priority(text: str) -> int:
    v = _count(text)
    if v > 99:
        raise argparse.ArgumentTypeError(f"SCHED_FIFO priorities are 1..99, got {v}")
    return v


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("target", help="run plant and controller in real time (HIL target)",
                       description=_DESCRIPTION,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--duration", type=_positive, default=None, metavar="S",
                   help="seconds to run (default: until Ctrl-C / SIGTERM)")
    p.add_argument("--log", type=Path, default=None, metavar="RUN.mcap",
                   help="MCAP run log: every tap, every parameter change, timing statistics")
    p.add_argument("--trace", type=Path, default=None, metavar="TRACE.json",
                   help="Perfetto / chrome://tracing task trace")
    p.add_argument("--trace-steps", type=_count, default=10_000, metavar="N",
                   help="steps per task kept in the trace, the last ones (default 10000)")
    p.add_argument("--fingers", default="III,IV,V",
                   help="comma list of fingers I..V, or 'all' (default III,IV,V as in §4)")
    p.add_argument("--coupling", choices=COUPLINGS, default="flexible",
                   help="plant coupling (default flexible; the design is always rigid)")
    p.add_argument("--armature", choices=ARMATURES, default="reduced",
                   help="plant armature model (default reduced)")
    p.add_argument("--reference", choices=REFERENCE_KINDS, default="step",
                   help="step (Eq. 4.17), pulse, half-wave sine or zero (default step)")
    p.add_argument("--eigs", default="nominal",
                   help="closed-loop eigenvalues of the design: nominal, set1, set2, set3 or "
                        "a list like -40x12,-50x12,-60x12 (default nominal)")
    p.add_argument("--mode", choices=("synchronous", "multitask"), default="synchronous",
                   help="one thread, or a thread per task as in §6 (default synchronous)")
    p.add_argument("--overrun", choices=("catch_up", "skip", "stop"), default="catch_up",
                   help="after a step ends past its deadline: run the missed ticks back to "
                        "back (default), skip them (lost to plant and controller alike), or "
                        "stop the run")
    p.add_argument("--no-rt", action="store_true",
                   help="request no real-time settings (no SCHED_FIFO, mlockall, gc freeze)")
    p.add_argument("--afap", action="store_true",
                   help="as fast as possible, no clock (synchronous; needs --duration)")
    p.add_argument("--params", type=Path, default=None, metavar="FILE",
                   help="parameter values and timed changes (TOML or JSON)")
    p.add_argument("--hand", type=Path, default=None, metavar="HAND.toml",
                   help="hand parameter file (default: the built-in BRAHMA hand)")
    p.add_argument("--integrator", choices=INTEGRATORS, default="imex_midpoint",
                   help="fixed-step method of the plant (default imex_midpoint, the "
                        "integrator study's real-time choice)")
    p.add_argument("--substeps", type=_substeps, default=None, metavar="N|auto",
                   help="plant substeps per 1 ms tick (default auto: stable for the method)")
    p.add_argument("--fifo-priority", type=_priority, default=None, metavar="P",
                   help="SCHED_FIFO priority of the fastest task (default: that of "
                        "brahma.rt.RtSettings)")
    p.add_argument("--status-every", type=_non_negative, default=2.0, metavar="S",
                   help="seconds between status lines on stderr (0: none; default 2)")
    p.add_argument("--ext", default=None, metavar="tcp/127.0.0.1:PORT",
                   help="serve External Mode at this endpoint (loopback unless --allow-remote)")
    p.add_argument("--token", default=None,
                   help="token for External Mode writes and commands (default: env "
                        f"{TOKEN_ENV}; neither: a generated one, printed)")
    p.add_argument("--allow-remote", action="store_true",
                   help="let --ext listen on a non-loopback address (the token crosses in clear)")
    p.set_defaults(func=run)


def _check(args: argparse.Namespace) -> None:
    from brahma.hil.external.target_control import check_endpoint
    from brahma.model.plant import resolve_fingers

    if args.afap and args.duration is None:
        raise UsageError("--afap needs --duration (as fast as possible never waits, so it "
                         "would not stop by itself)")
    if args.afap and args.mode != "synchronous":
        raise UsageError("--afap runs in synchronous mode only (separate task threads without "
                         "a clock have no defined order); drop --mode multitask")
    if (args.token is not None or args.allow_remote) and args.ext is None:
        raise UsageError("--token and --allow-remote go with --ext")
    if args.ext is not None:
        check_endpoint(args.ext, args.allow_remote)
    if args.no_rt and args.fifo_priority is not None:
        raise UsageError("--fifo-priority and --no-rt contradict each other")
    try:
        resolve_fingers(args.fingers)
    except (ConfigError, KeyError) as exc:
        raise UsageError(f"--fingers: {exc}") from None
    for opt in ("log", "trace"):
        path = getattr(args, opt)
        if path is not None and not path.parent.is_dir():
            raise UsageError(f"--{opt}: directory {path.parent} does not exist")


def build_target(args: argparse.Namespace, task_wrapper: Any = None) -> Target:
    """The Target of the parsed options (`task_wrapper`: see `Target`)."""
    from brahma.hil.scenario import Scenario
    from brahma.hil.target import Target, TargetOptions
    from brahma.hil.target_params import load_params_file, param_specs
    from brahma.model.params import load_hand
    from brahma.model.plant import resolve_fingers
    from brahma.rt import OverrunPolicy, RtSettings

    hand = load_hand(args.hand)
    scenario = Scenario(fingers=args.fingers, coupling=args.coupling, armature=args.armature,
                        eigenvalues=args.eigs, reference=args.reference,
                        integrator=args.integrator, substeps=args.substeps)
    rt = (RtSettings.none() if args.no_rt else RtSettings() if args.fifo_priority is None
          else RtSettings(fifo_priority=args.fifo_priority))
    options = TargetOptions(mode=args.mode, realtime=not args.afap, rt=rt,
                            overrun=OverrunPolicy(args.overrun), log_path=args.log,
                            trace_path=args.trace, trace_steps=args.trace_steps,
                            status_every_s=args.status_every)
    params_file = None
    if args.params is not None:
        m = sum(len(hand.fingers[f].joints) for f in resolve_fingers(args.fingers))
        params_file = load_params_file(args.params, param_specs(m))
    return Target(scenario, options, hand=hand, params_file=params_file, out=sys.stderr,
                  task_wrapper=task_wrapper)


def run(args: argparse.Namespace) -> int:
    from brahma.hil.external.target_control import TargetControl, run_external

    _check(args)
    stop = threading.Event()
    holder: dict[str, Any] = {}

    def on_signal(signum: int, frame: Any) -> None:
        if stop.is_set():  # a second signal: give up waiting for a clean stop
            raise KeyboardInterrupt
        stop.set()
        target = holder.get("target")
        if target is not None:
            target.request_stop()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        control = TargetControl() if args.ext else None
        target = holder["target"] = build_target(args, control and control.wrap)
        if stop.is_set():
            target.request_stop()
        sc = target.scenario
        span = f"for {args.duration:g} s" if args.duration else "until Ctrl-C"
        print(f"brahma target: running fingers {','.join(target.plant.model.fingers)} "
              f"({len(target.joint_names)} joints), {sc.coupling} coupling, {sc.armature} "
              f"armature, {sc.reference} reference; {args.mode}, "
              f"{'as fast as possible' if args.afap else 'real time'}; plant {sc.integrator} "
              f"x{target.plant.substeps}; "
              f"{span}",
              file=sys.stderr, flush=True)
        if control is None:
            result = target.run(duration_s=args.duration)
        else:
            result = run_external(target, control, args.ext,
                                  args.token or os.environ.get(TOKEN_ENV) or None,
                                  duration_s=args.duration, allow_remote=args.allow_remote)
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
    print(result.summary(), flush=True)
    return 0 if result.ok else 1
