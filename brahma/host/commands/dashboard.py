"""`brahma dashboard`: the browser dashboard for a running target (External Mode)."""

from __future__ import annotations

import argparse
from pathlib import Path

from brahma.errors import UsageError
from brahma.host.commands.ext import add_connection_options, connect

_SCOPE_HELP = "a plot (repeatable); default: "


class _HelpFormatter(argparse.HelpFormatter):
    """Completes --scope's help with the default scopes when the help is shown: they are
    `brahma.host.dashboard.DEFAULT_SCOPES`, objects of a module that imports Starlette, uvicorn
    and the External Mode client, so only `brahma dashboard --help` imports it."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = super()._get_help_string(action)
        if action.dest != "scope" or text != _SCOPE_HELP:
            return text
        from brahma.host.dashboard import DEFAULT_SCOPES

        return text + "; ".join(f"{s.title}:{','.join(s.signals)}" for s in DEFAULT_SCOPES)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("dashboard", help="browser dashboard: live scopes, parameters, run "
                       "control, E-stop", description="Serve the External Mode dashboard of a "
                       "running target at http://HOST:PORT/ (open it with ?token=... once, or "
                       "type the token in the page).", formatter_class=_HelpFormatter)
    add_connection_options(p)
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=8050)
    p.add_argument("--allow-remote", action="store_true",
                   help="allow binding to a non-loopback address")
    p.add_argument("--model", type=Path,
                   help="linear model .npz of the plant, for the eigenvalue-set gain change")
    p.add_argument("--gain-param", default="K", help="the gain parameter (default K)")
    p.add_argument("--scope", action="append", default=[], metavar="TITLE:SIG[,SIG][:UNIT]",
                   help=_SCOPE_HELP)
    p.add_argument("--update-hz", type=float, default=20.0, help="page updates per second")
    p.add_argument("--sample-hz", type=float, default=50.0, help="samples per second per signal")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from brahma.host.dashboard import DEFAULT_SCOPES, DashboardHub, Scope, serve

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
