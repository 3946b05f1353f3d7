"""`brahma ext ...`: External Mode from the command line (list, get, set, run control, stream,
status, eigenvalue-set gain upload) against a running target."""

from __future__ import annotations

import argparse
import json
import os
import re
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from brahma.errors import UsageError
from brahma.hil.external.defaults import DEFAULT_PORT
from brahma.host.client_defaults import TOKEN_ENV

if TYPE_CHECKING:
    from brahma.hil.external.protocol import Ack, ParamInfo, RunReport
    from brahma.host.client import ExternalModeClient

CONNECT_ENV = "BRAHMA_CONNECT"


def default_connect() -> str:
    """The target endpoint --connect defaults to (the External Mode port on loopback)."""
    return f"tcp/127.0.0.1:{DEFAULT_PORT}"


def add_connection_options(p: argparse.ArgumentParser) -> None:
    """--connect, --token, --rig, --timeout (shared with `brahma dashboard`)."""
    default = default_connect()
    p.add_argument("--connect", default=os.environ.get(CONNECT_ENV, default),
                   help=f"target endpoint (default: env {CONNECT_ENV} or {default})")
    p.add_argument("--token", default=None,
                   help="token for writes and commands (default: env "
                        f"{TOKEN_ENV}, the better way: a command line is visible to every "
                        "local user)")
    p.add_argument("--rig", default="default", help="rig name of the link (default: default)")
    p.add_argument("--timeout", type=float, default=5.0, help="seconds to wait for answers")


def connect(args: argparse.Namespace) -> ExternalModeClient:
    from brahma.host.client import ExternalModeClient, ExternalModeError

    try:
        return ExternalModeClient.connect(args.connect, args.token, rig=args.rig,
                                          timeout_s=args.timeout)
    except TimeoutError as e:
        raise ExternalModeError(str(e)) from None


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("ext", help="External Mode: tune and watch a running target",
                       description="External Mode client: parameters, signals, run control and "
                       "streams of a running target (spec §6).")
    add_connection_options(p)
    cmds = p.add_subparsers(dest="ext_command", metavar="ACTION", required=True)

    def add(name: str, help_: str, fn: Callable[[ExternalModeClient, argparse.Namespace], int]
            ) -> argparse.ArgumentParser:
        q = cmds.add_parser(name, help=help_)
        q.set_defaults(func=lambda a: _run(a, fn))
        return q

    add("params", "list the parameters (spec, value, version)", _params).add_argument(
        "names", nargs="*", help="only these")
    add("signals", "list the signals (shape, rate)", _signals)
    add("get", "print a parameter's value (JSON)", _get).add_argument("name")
    q = add("set", "change a parameter (VALUE: JSON, e.g. 2.5, [[1,2,3]], true; a bare word "
            "is a string)", _set)
    q._negative_number_matcher = re.compile(r"^-\.?\d")  # "set kp -1" is a value
    q.add_argument("name")
    q.add_argument("value")
    add("set-many", "change several parameters atomically (a JSON object)",
        _set_many).add_argument("values", help='e.g. \'{"kp": 2, "mode": "p"}\'')
    for name in ("start", "stop", "reset", "estop"):
        add(name, f"{name} the run" if name != "estop" else "E-stop: outputs to 0 (latched)",
            _command(name))
    q = add("stream", "print streamed samples: NAME TICK T VALUE", _stream)
    q.add_argument("names", nargs="+")
    q.add_argument("--seconds", type=float, default=2.0)
    q.add_argument("--rate", type=float, default=50.0, help="samples per second per signal")
    add("status", "run state, tick, task timing, server counters", _status)
    q = add("eigs", "design K for an eigenvalue set on a model file and upload it", _eigs)
    q._negative_number_matcher = re.compile(r"^-\.?\d")
    q.add_argument("--model", required=True, type=Path, help="linear model .npz")
    q.add_argument("--eigs", required=True, help='e.g. "-8+8j,-20" (brahma design syntax)')
    q.add_argument("--param", default="K", help="the gain parameter (default K)")


def _run(args: argparse.Namespace,
         fn: Callable[[ExternalModeClient, argparse.Namespace], int]) -> int:
    from brahma.host.client import ExternalModeError

    client = connect(args)
    try:
        return fn(client, args)
    except TimeoutError as e:
        raise ExternalModeError(str(e)) from None
    finally:
        client.close()


def parse_value(text: str) -> Any:
    """JSON if it parses, else the text itself (an enum choice)."""
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def to_json(value: Any) -> Any:
    import numpy as np

    return value.tolist() if isinstance(value, np.ndarray) else value


def summary(info: ParamInfo) -> str:
    import numpy as np

    v = info.python_value()
    if isinstance(v, np.ndarray):
        if v.size <= 6:
            return json.dumps(v.tolist())
        return f"{'x'.join(map(str, v.shape))} array, norm {np.linalg.norm(v):.6g}"
    return json.dumps(v)


def _params(c: ExternalModeClient, args: argparse.Namespace) -> int:
    rows = [("name", "kind", "shape", "value", "range", "unit", "version")]
    for p in c.params(args.names):
        rng = "" if p.range is None else f"[{p.range[0]:g}, {p.range[1]:g}]"
        if p.choices:
            rng = "|".join(p.choices)
        rows.append((p.name, p.kind, str(p.shape), summary(p), rng, p.unit, str(p.version)))
    _table(rows)
    return 0


def _signals(c: ExternalModeClient, args: argparse.Namespace) -> int:
    rows = [("name", "shape", "rate_hz")]
    rows += [(s.name, str(s.shape), f"{s.rate_hz:g}") for s in c.signals()]
    _table(rows)
    return 0


def _get(c: ExternalModeClient, args: argparse.Namespace) -> int:
    print(json.dumps(to_json(c.get(args.name))))
    return 0


def _print_ack(what: str, ack: Ack) -> None:
    where = f" at tick {ack.tick}" if ack.tick >= 0 else ""
    versions = ", ".join(f"{n} v{v}" for n, v in ack.versions)
    print(f"{what}: {ack.status.name.lower()}{where}" + (f" ({versions})" if versions else "")
          + (f": {ack.text}" if ack.text and ack.text not in ("applied",) else ""))


def _set(c: ExternalModeClient, args: argparse.Namespace) -> int:
    _print_ack(f"{args.name} = {args.value}", c.set(args.name, parse_value(args.value)))
    return 0


def _set_many(c: ExternalModeClient, args: argparse.Namespace) -> int:
    try:
        values = json.loads(args.values)
    except json.JSONDecodeError as e:
        raise UsageError(f"set-many: not JSON ({e})") from None
    if not isinstance(values, dict) or not values:
        raise UsageError('set-many: expected a JSON object like {"kp": 2}')
    _print_ack(", ".join(values), c.set_many(values))
    return 0


def _command(name: str) -> Callable[[ExternalModeClient, argparse.Namespace], int]:
    def run(c: ExternalModeClient, args: argparse.Namespace) -> int:
        _print_ack(name, getattr(c, name)())
        return 0
    return run


def _stream(c: ExternalModeClient, args: argparse.Namespace) -> int:
    import numpy as np

    if not args.seconds > 0 or not args.rate > 0:
        raise UsageError("--seconds and --rate must be > 0")
    end = time.monotonic() + args.seconds
    with c.stream(args.names, sample_hz=args.rate) as s:
        while (left := end - time.monotonic()) > 0:
            frame = s.get(left)
            if frame is None:
                break
            for b in frame.blocks:
                for k, t, v in zip(b.ticks, b.times, b.values, strict=True):
                    print(f"{b.name} {k} {t:.6f} {json.dumps(np.asarray(v).tolist())}")
    return 0


def print_status(r: RunReport) -> None:
    print(f"state {r.state.name.lower()}, tick {r.tick}" + (f", {r.text}" if r.text else ""))
    rows = [("task", "rate_hz", "runs", "overruns", "skipped", "exec mean/p99/max (us)",
             "latency p99 (us)")]
    for t in r.tasks:
        rows.append((t.name, f"{t.rate_hz:g}", str(t.runs), str(t.overruns), str(t.skipped),
                     f"{t.exec_mean_s * 1e6:.1f}/{t.exec_p99_s * 1e6:.1f}/"
                     f"{t.exec_max_s * 1e6:.1f}", f"{t.latency_p99_s * 1e6:.1f}"))
    _table(rows)
    print("counters: " + ", ".join(f"{n} {v}" for n, v in r.counters))


def _status(c: ExternalModeClient, args: argparse.Namespace) -> int:
    print_status(c.status())
    return 0


def _eigs(c: ExternalModeClient, args: argparse.Namespace) -> int:
    up = c.upload_gains_for_eigs(args.model, args.eigs, param=args.param)
    d = up.design
    print(f"designed {args.param} {d.K.shape} for eigenvalues "
          f"{', '.join(f'{z:.6g}' for z in d.eigenvalues)}; cond(V) {d.cond_V:.3g}")
    _print_ack(args.param, up.ack)
    return 0


def _table(rows: list[tuple[str, ...]]) -> None:
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    for r in rows:
        print("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip())
