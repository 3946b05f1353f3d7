"""`brahma dashboard`: the browser dashboard for a running target (External Mode)."""

from __future__ import annotations

import argparse
from pathlib import Path

from brahma.errors import UsageError
from brahma.host.commands.ext import add_connection_options, connect
from brahma.host.scopes import DEFAULT_SCOPES, Scope


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("dashboard", help="browser dashboard: live scopes, parameters, run "
                       "control, E-stop", description="Serve the External Mode dashboard of a "
                       "running target at http://HOST:PORT/ (open it with ?token=... once, or "
                       "type the token in the page).")
    add_connection_options(p)
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=8050)
    p.add_argument("--allow-remote", action="store_true",
                   help="allow binding to a non-loopback address")
    p.add_argument("--model", type=Path,
                   help="linear model .npz of the plant, for the eigenvalue-set gain change")
    p.add_argument("--gain-param", default="K", help="the gain parameter (default K)")
    p.add_argument("--scope", action="append", default=[], metavar="TITLE:SIG[,SIG][:UNIT]",
                   help="a plot (repeatable); default: "
                   + "; ".join(f"{s.title}:{','.join(s.signals)}" for s in DEFAULT_SCOPES))
    p.add_argument("--update-hz", type=float, default=20.0, help="page updates per second")
    p.add_argument("--sample-hz", type=float, default=50.0, help="samples per second per signal")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from brahma.host.dashboard import DashboardHub, serve

    if args.model is not None and not args.model.is_file():
        raise UsageError(f"--model: no such file {args.model}")
    scopes = tuple(Scope.parse(s) for s in args.scope) if args.scope else DEFAULT_SCOPES
    client = connect(args)
    try:
        hub = DashboardHub(client, token=client.token or None, scopes=scopes, model=args.model,
                           gain_param=args.gain_param, update_hz=args.update_hz,
                           sample_hz=args.sample_hz)
        return serve(hub, args.host, args.port, allow_remote=args.allow_remote)
    finally:
        client.close()
