"""`brahma run`: run a rig, every node a separate process on loopback (spec §0, §6-§8;
`brahma.hil.launcher`, docs/rig.md), and write its log and HTML report."""

from __future__ import annotations

import argparse
import json
import secrets
import shutil
import sys
import time
from datetime import datetime
from pathlib import Path
from typing import Any

from brahma.errors import BrahmaError, ConfigError, UsageError
from brahma.hil.defaults import DEVICE_MODES
from brahma.hil.plan import LaunchOptions

_DESCRIPTION = """\
Run a rig for the reference scenario (the servo of fingers III, IV, V against the steps of
Eq. 4.17): the default 'classical' rig starts the target (plant and boards at 1 kHz), the
controller node (the "control hardware", 250 Hz) and the dashboard, each its own process on
127.0.0.1, prints the dashboard's address and the progress, and at the end writes the run
directory (default runs/<timestamp>/ here): target.mcap and controller.mcap (the run logs),
report.html (figures, timing, link latency and loss, watchdog events), summary.json, and each
process's output (<name>.out, <name>.err).

Rigs: sil (controller in the target), classical, hybrid (IV_theta5's actuator on a device node),
prototyping (every actuator of finger IV on device nodes), or a rig TOML file.

Watchdog: without a command from the controller node for the rig's watchdog_periods controller
periods the target drives its outputs to 0 V until commands return; if none comes within the
rig's halt_periods more periods (default 5), the run stops with a fault (--degrade: it never
stops, it goes on at 0 V until the commands return). Ctrl-C stops the rig cleanly
(the target first). Exit code 0 if the run completed and every node ended cleanly."""


def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds, got {text!r}") from None
    if not 0 < v < float("inf"):
        raise argparse.ArgumentTypeError(f"expected a positive number of seconds, got {text!r}")
    return v


def register(sub: argparse._SubParsersAction) -> None:
    d = LaunchOptions  # the defaults are the launch options'
    p = sub.add_parser("run", help="run a rig (target, controller, devices, dashboard as "
                       "processes) and write its log and report", description=_DESCRIPTION,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--rig", default="classical",
                   help="sil, classical (default), hybrid, prototyping, or a rig TOML file")
    p.add_argument("--duration", type=_positive, default=d.duration_s, metavar="S",
                   help="seconds of run (default %(default)s)")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="run directory (default runs/<timestamp>/ in the current directory)")
    p.add_argument("--headless", action="store_true", help="no dashboard")
    p.add_argument("--token", default=None,
                   help="External Mode / dashboard write token (default: generated, printed)")
    p.add_argument("--degrade", action="store_true",
                   help="after the watchdog fired, go on at 0 V until commands return, never "
                        "halting (for experiments)")
    p.add_argument("--no-rt", action="store_true",
                   help="no real-time settings (SCHED_FIFO, mlockall) in target and controller")
    p.add_argument("--afap", action="store_true",
                   help="as fast as possible, in lockstep with the controller node (and the "
                        "device nodes: needs --device-mode lockstep)")
    p.add_argument("--device-mode", choices=DEVICE_MODES, default=d.device_mode,
                   help="device nodes on their own clock (default), or advancing one period "
                        "per DAC frame, in step with the plant")
    p.add_argument("--sync-wait-s", type=float, default=d.sync_wait_s, metavar="S",
                   help="each controller tick waits up to S for its command, so the plant step "
                        "of the same tick uses it (default 0: a command acts from the tick "
                        "after it arrives, as separate hardware)")
    p.add_argument("--params", type=Path, default=None, metavar="FILE",
                   help="parameter values and timed changes (see brahma target --help)")
    p.add_argument("--hand", type=Path, default=None, metavar="HAND.toml",
                   help="hand parameter file (default: the built-in BRAHMA hand)")
    p.add_argument("--ready-timeout-s", type=_positive, default=d.ready_timeout_s,
                   metavar="S", help="seconds for every node to come up (default %(default)s)")
    p.add_argument("--stale-after", type=int, default=d.stale_after, metavar="N",
                   help="device nodes: N on-time ticks without a sample is a stale stream "
                        "(safe state; default %(default)s)")
    p.add_argument("--max-lag-ms", type=float, default=d.max_lag_s * 1e3, metavar="MS",
                   help="the target's lag guard: a tick this far behind real time puts the "
                        "outputs at 0 V, then stops the run (--degrade: until caught up); 0: "
                        "no guard (default %(default)g)")
    p.add_argument("--inject", default=None, metavar="SPEC",
                   help="link faults on the publishers of the target and the controller node "
                        "(brahma.wire.faults spec, e.g. drop=0.05,delay=2ms,nodes=controller; "
                        "docs/reliability.md)")
    p.add_argument("--no-report", action="store_true", help="skip the HTML report")
    p.set_defaults(func=run)


# the run logs' size: 11 MB for a 20 s classical run (12 joints; target 9.4 MB, controller
# node 1.6 MB) on 2026-12-20, about 46 kB per joint and second; checked with a margin of 2
LOG_BYTES_PER_JOINT_S = 46_000
SPACE_MARGIN = 2.0
SPACE_RESERVE_BYTES = 20_000_000  # reports, summaries, the processes' output


def check_free_space(run_dir: Path, joints: int, duration_s: float) -> None:
    """UsageError unless the file system of `run_dir` has room for the run's logs (a run that
    fills the disk faults when its log can no longer be written: better not to start it)."""
    where = run_dir
    while not where.exists():
        where = where.parent
    free = shutil.disk_usage(where).free
    estimate = LOG_BYTES_PER_JOINT_S * joints * duration_s
    need = SPACE_MARGIN * estimate + SPACE_RESERVE_BYTES
    if free < need:
        raise UsageError(f"--out: {where.resolve()} has {free / 1e6:.1f} MB free; a "
                         f"{duration_s:g} s run of {joints} joints logs about "
                         f"{estimate / 1e6:.1f} MB (with the margin, {need / 1e6:.1f} MB "
                         f"needed): free some space, or a shorter --duration")


def run_dir_for(out: Path | None) -> Path:
    if out is not None:
        return out
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    path = Path("runs") / stamp
    n = 1
    while path.exists():
        n += 1
        path = Path("runs") / f"{stamp}-{n}"
    return path


def run(args: argparse.Namespace) -> int:
    from brahma.hil.launcher import Launcher, LaunchError, describe_exit, plan_rig
    from brahma.hil.rig import load_rig
    from brahma.host.client import ExternalModeClient

    if args.params is not None and not args.params.is_file():
        raise UsageError(f"--params: no such file {args.params}")
    if args.hand is not None and not args.hand.is_file():
        raise UsageError(f"--hand: no such file {args.hand}")
    if args.stale_after < 1:
        raise UsageError(f"--stale-after: expected a positive count, got {args.stale_after}")
    if not (args.max_lag_ms >= 0 and args.max_lag_ms < float("inf")):
        raise UsageError(f"--max-lag-ms: expected a number of ms >= 0, got {args.max_lag_ms}")
    if args.sync_wait_s < 0 or args.sync_wait_s >= 1:
        raise UsageError(f"--sync-wait-s: expected 0 <= S < 1, got {args.sync_wait_s}")
    if args.inject:
        from brahma.wire.faults import as_spec
        as_spec(args.inject)  # a bad spec is refused here, naming the item
    rig = load_rig(args.rig)
    token = args.token or secrets.token_urlsafe(12)
    run_dir = run_dir_for(args.out)
    if run_dir.exists() and any(run_dir.iterdir()):
        raise UsageError(f"--out: {run_dir} exists and is not empty")
    check_free_space(run_dir, len(rig.joint_names), args.duration)
    options = LaunchOptions(token=token, duration_s=args.duration, headless=args.headless,
                            degrade=args.degrade, realtime=not args.afap, rt=not args.no_rt,
                            sync_wait_s=args.sync_wait_s, params=args.params, hand=args.hand,
                            ready_timeout_s=args.ready_timeout_s,
                            stale_after=args.stale_after, device_mode=args.device_mode,
                            max_lag_s=args.max_lag_ms * 1e-3,
                            inject=args.inject)
    try:
        plan = plan_rig(rig, run_dir.resolve(), options)
    except ConfigError as e:
        raise UsageError(str(e)) from None
    out = sys.stderr
    names = ", ".join(f"{p.name} ({p.role})" for p in plan.processes)
    print(f"brahma run: rig {rig.name}: {rig.description}\n  processes: {names}\n"
          f"  run directory: {run_dir}", file=out, flush=True)
    if not args.token:
        print(f"  token (generated): {token}", file=out, flush=True)
    t0 = time.monotonic()
    launcher = Launcher(plan, out=out, progress=_progress(args.duration, out),
                        connect=ExternalModeClient.connect)
    try:
        launcher.start()
    except LaunchError as e:
        print(f"brahma run: error: {e}", file=out, flush=True)
        return 1
    url = plan.dashboard_url
    print(f"brahma run: all nodes up after {time.monotonic() - t0:.1f} s"
          + (f"; dashboard: {url}" if url else "; headless") + "; running", file=out,
          flush=True)
    try:
        launcher.connect_client(timeout_s=30.0)  # the progress lines' client, before the run
        launcher.start_run()
    except (LaunchError, BrahmaError) as e:
        print(f"brahma run: error: {e}", file=out, flush=True)
    outcome = launcher.supervise()
    facts = _facts(rig, plan, launcher, outcome, describe_exit, plan.dashboard_address)
    (run_dir / "summary.json").write_text(json.dumps(
        {**{k: v for k, v in facts.items()}, "target": outcome.target_summary,
         "messages": outcome.messages}, indent=2, default=str))
    report = None
    if not args.no_report and (run_dir / "target.mcap").is_file():
        from brahma.host.report_html import analyze_run, write_report
        try:
            analysis = analyze_run(run_dir)
            report = write_report(run_dir, analysis, facts)
        except Exception as e:  # a log cut short can still be reported partly; say why not
            print(f"brahma run: no report: {type(e).__name__}: {e}", file=out, flush=True)
    for line in facts["processes"]:
        print(f"  {line[0]:<22} {line[1]:<10} {line[3]}", file=out)
    target = outcome.target_summary or {}
    print(f"brahma run: {target.get('status', 'no result')}"
          + (f" ({target['fault']})" if target.get("fault") else "") + holds_text(target)
          + f"; log {run_dir / 'target.mcap'}"
          + (f"; report {report}" if report else ""), file=out, flush=True)
    clean = all(outcome.clean.values()) and bool(target.get("ok"))
    return 0 if clean and not outcome.interrupted else 1


def holds_text(target: dict[str, Any]) -> str:
    """The 0 V holds of a run, for its last line: a run that 'completed' through watchdog trips
    says so ('' without any)."""
    events = (((target.get("link") or {}).get("remote") or {}).get("watchdog") or {}).get(
        "events") or []
    trips = [e for e in events if e.get("kind") == "trip"]
    if not trips:
        return ""
    return (f", with {len(trips)} watchdog trip(s): outputs held at 0 V until commands "
            f"returned (first at tick {trips[0]['tick']})")


def _progress(duration_s: float, out: Any) -> Any:
    def show(launcher: Any) -> None:
        client = launcher.connect_client()
        r = client.status()
        t = max(r.tick, 0) / launcher.plan.rig.base_hz
        print(f"[run] t {t:6.2f} / {duration_s:g} s  {r.state.name:<8} {r.text}", file=out,
              flush=True)
    return show


def _facts(rig: Any, plan: Any, launcher: Any, outcome: Any, describe_exit: Any,
           url: str | None) -> dict[str, Any]:
    target = outcome.target_summary or {}
    return {
        "title": f"brahma run: rig {rig.name}",
        "rig": f"{rig.name}: {rig.description}",
        "status": target.get("status", "no result"),
        "fault": target.get("fault"),
        "ticks": target.get("ticks"),
        "ended": outcome.reason,
        "dashboard": url,
        "processes": [[p.name, p.role, launcher.nodes[p.name].pid if p.name in launcher.nodes
                       else None, describe_exit(outcome.exit_codes.get(p.name))]
                      for p in plan.processes],
        "events": outcome.events,
    }
