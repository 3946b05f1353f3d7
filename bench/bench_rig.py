"""Rig benchmark: a rig's nodes as separate processes on loopback (`brahma.hil.launcher`), and
what the classical HIL loop costs and takes.

    .venv/bin/python bench/bench_rig.py [--rig classical] [--seconds 10] [--no-rt] [--stop]
                                        [--no-probe]

Measured:
- end to end, sensor to command: the target publishes the counts of tick k, the controller
  node answers with the DAC codes for tick k, the target latches them on the IP220 pins at its
  next tick boundary: the time from the frame's send to the latch (us) and the ticks between
  k and the tick they are latched at (the executive's own lag included);
- one-way latency and loss per direction (target -> controller, controller -> target), each
  from the receiver's LinkStats (one host, CLOCK_MONOTONIC);
- the watchdog: trips per second of run (default --degrade, so the run goes on) and the
  target's late (catch-up) ticks;
- the target's task timing (exec, wake-up latency, overruns);
- CPU use of each node's process, from /proc/<pid>/stat (user + system over the run);
- unless --no-probe, the native probe (bench/probe.py) in the same window, beside the rig: the
  periodic wake-up probe at the rig's base rate (SCHED_FIFO as the target's, when real-time
  settings are on and allowed) and the UDP ping-pong at the controller rate, and the ratios
  rig / probe: the target's wake-up latency vs the probe's, sensor-to-command time vs the UDP
  round trip, watchdog trips per minute vs the probe's wake-ups later than the watchdog
  deadline (watchdog_periods controller periods) per minute.
"""

from __future__ import annotations

import argparse
import io
import os
import sys
import tempfile
import time
from pathlib import Path

from probe import (
    DEADLINES_MS,
    ProbeError,
    ProbeJob,
    ProbeResult,
    compile_probe,
    start_periodic,
    start_pingpong,
    table,
)

from brahma.hil.launcher import Launcher, LaunchOptions, plan_rig
from brahma.hil.rig import Rig, load_rig
from brahma.host.client import ExternalModeClient
from brahma.logs import read_log
from brahma.rt import RtSettings

CLK_TCK = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float | None:
    """utime + stime of a live process (s), None once it is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def us(summary: dict | None, key: str) -> str:
    v = None if not summary else summary.get(key)
    return "-" if v is None else f"{v * 1e6:9.0f}"


def ratio(rig: float | None, probe: float) -> str:
    """rig / probe, 10 wide ("-": no rig figure or both 0, "inf": only the probe's is 0)."""
    if rig is None or (probe <= 0 and rig <= 0):
        return f"{'-':>10}"
    return f"{'inf':>10}" if probe <= 0 else f"{rig / probe:10.1f}"


def start_probes(rig: Rig, seconds: float, rt: bool) -> tuple[ProbeJob, ProbeJob, float]:
    """The periodic probe at the base rate and the ping-pong at the controller rate, in the
    background for `seconds`; and the watchdog deadline (ms) they count late wake-ups against."""
    watchdog_ms = round(1e3 * rig.watchdog_periods * rig.controller_period, 6)
    deadlines = tuple(sorted({*DEADLINES_MS, watchdog_ms}))
    fifo = RtSettings().fifo_priority if rt and os.geteuid() == 0 else None
    return (start_periodic(rig.base_hz, seconds, fifo=fifo, deadlines_ms=deadlines),
            start_pingpong(1.0 / rig.controller_period, seconds, deadlines_ms=deadlines),
            watchdog_ms)


def print_probe(wake: ProbeResult, udp: ProbeResult, watchdog_ms: float, tasks: dict,
                rtt: dict | None, trips: int | None, seconds: float) -> None:
    """The probe's table and the rig's figures beside it, with the ratio rig / probe."""
    print("\nnative probe, same window (us; '>N ms': samples later than N ms)")
    print(table([(f"periodic {wake.rate_hz:g} Hz (wake-up)", wake),
                 (f"UDP ping-pong {udp.rate_hz:g} Hz (RTT)", udp)]))
    for n in wake.notes:
        print(f"note: periodic probe {n}")
    base = max(tasks, key=lambda n: tasks[n]["activations"])  # a base-rate task
    lat = tasks[base]["latency"] or {}
    print(f"\nrig vs probe{'':32}{'rig':>10}{'probe':>10}{'rig/probe':>10}")
    rows: list[tuple[str, float | None, float]] = [
        (f"wake-up latency {q} (us), task {base}", lat.get(f"{k}_s"), getattr(wake, f"{k}_us"))
        for q, k in (("p50", "p50"), ("p99", "p99"), ("p99.9", "p999"), ("max", "max"))]
    if rtt:
        rows += [(f"sensor->command {q} vs UDP RTT (us)", rtt.get(f"{k}_s"),
                  getattr(udp, f"{k}_us")) for q, k in (("p50", "p50"), ("p99", "p99"))]
    for label, rig_s, probe_us in rows:
        rig_us = None if rig_s is None else rig_s * 1e6
        shown = "-" if rig_us is None else f"{rig_us:.0f}"
        print(f"{label:44}{shown:>10}{probe_us:10.0f}{ratio(rig_us, probe_us)}")
    if trips is not None:
        rig_min, probe_min = trips * 60.0 / seconds, wake.late_per_min(watchdog_ms)
        print(f"{f'watchdog trips vs wakes > {watchdog_ms:g} ms (/min)':44}{rig_min:10.1f}"
              f"{probe_min:10.1f}{ratio(rig_min, probe_min)}")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--rig", default="classical")
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--no-rt", action="store_true", help="no real-time settings")
    p.add_argument("--stop", action="store_true",
                   help="watchdog policy stop (default degrade: count the trips)")
    p.add_argument("--out", type=Path, default=None, help="keep the run directory here")
    p.add_argument("--no-probe", action="store_true",
                   help="no native probe beside the rig (bench/probe.py)")
    args = p.parse_args()
    if not args.no_probe:
        try:
            compile_probe()  # before the run: not in its window
        except ProbeError as e:
            p.error(f"{e}\n(--no-probe runs without it)")
    run_dir = args.out or Path(tempfile.mkdtemp(prefix="bench_rig_"))
    opts = LaunchOptions(token="bench", duration_s=args.seconds, headless=True,
                         rt=not args.no_rt, degrade=not args.stop, grace_s=3.0,
                         status_every_s=0)
    rig = load_rig(args.rig)
    plan = plan_rig(rig, run_dir, opts)
    launcher = Launcher(plan, out=io.StringIO(), connect=ExternalModeClient.connect)
    t0 = time.monotonic()
    launcher.start()
    started = time.monotonic() - t0
    launcher.connect_client(timeout_s=30)
    pids = {n: node.pid for n, node in launcher.nodes.items()}
    cpu0 = {n: cpu_seconds(pid) for n, pid in pids.items()}
    wall0 = time.monotonic()
    probes = None if args.no_probe else start_probes(rig, args.seconds, rt=not args.no_rt)
    launcher.start_run()
    last = dict(cpu0)
    last_wall = dict.fromkeys(pids, wall0)
    target = launcher.nodes[plan.target.name]
    while target.returncode is None:  # sample until each process is gone: its last figure
        for n, pid in pids.items():
            c = cpu_seconds(pid)
            if c is not None:
                last[n], last_wall[n] = c, time.monotonic()
        time.sleep(0.2)
    outcome = launcher.supervise(deadline_s=60)
    log = read_log(run_dir / "target.mcap")
    link = next(r for r in reversed(log.timing) if r.get("kind") == "link")
    summary = next(r for r in reversed(log.timing) if r.get("kind") == "summary")
    remote = link.get("remote") or {}
    ctl = link.get("controller") or {}
    if (run_dir / "controller.mcap").is_file():  # the node's final figures, not its last report
        done = [r for r in read_log(run_dir / "controller.mcap").timing
                if r.get("kind") == "summary"]
        ctl = done[-1] if done else ctl
    print(f"rig {args.rig}: {args.seconds:g} s, real-time settings "
          f"{'off' if args.no_rt else 'on'}, watchdog policy "
          f"{'stop' if args.stop else 'degrade'}; start-up {started:.1f} s; run "
          f"{outcome.target_summary.get('status')} after {summary['ticks']} ticks; "
          f"load average {os.getloadavg()[0]:.2f}")
    if remote:
        rtt = remote["rtt"]
        hist = {int(k): v for k, v in remote["command_delay_ticks"].items()}
        n = sum(hist.values())
        cum, p50_t, p99_t = 0, None, None
        for k in sorted(hist):
            cum += hist[k]
            if p50_t is None and cum >= 0.5 * n:
                p50_t = k
            if p99_t is None and cum >= 0.99 * n:
                p99_t = k
        print("\nsensor -> command (frame of tick k sent -> its codes on the pins)")
        print(f"{'':28}{'n':>8}{'p50':>10}{'p99':>10}{'p99.9':>10}{'max':>10}")
        print(f"{'time (us)':28}{rtt['count']:>8}{us(rtt, 'p50_s')}{us(rtt, 'p99_s')} "
              f"{us(rtt, 'p999_s')}{us(rtt, 'max_s')}")
        print(f"{'ticks (latched - k)':28}{n:>8}{p50_t:>10}{p99_t:>10}{'':>10}{max(hist):>10}")
        print("\none-way latency (us) and loss per direction")
        print(f"{'stream':34}{'messages':>9}{'lost':>6}{'p50':>10}{'p99':>10}{'max':>10}")
        for what, s in (("target -> controller (counts)", ctl.get("target_to_controller")),
                        ("controller -> target (codes)", remote.get("controller_to_target"))):
            if s:
                lat = s["latency"]
                print(f"{what:34}{s['received']:>9}{s['lost']:>6}{us(lat, 'p50_s')} "
                      f"{us(lat, 'p99_s')}{us(lat, 'max_s')}")
        resp = ctl.get("response")
        if resp:
            print(f"{'controller node: frame -> codes sent':34}{resp['count']:>9}{'':>6}"
                  f"{us(resp, 'p50_s')} {us(resp, 'p99_s')}{us(resp, 'max_s')}")
    trips = None
    if remote:
        trips = sum(1 for e in remote["watchdog"]["events"] if e["kind"] == "trip")
        print(f"\nwatchdog trips: {trips} ({trips / args.seconds:.2f}/s); target ticks late "
              f"(catching up): {remote['late_ticks']} of {summary['ticks']}")
    print("\ntarget tasks (us)")
    print(f"{'task':12}{'runs':>7}{'ovr':>6}{'exec mean':>10}{'p99':>9}{'max':>9}"
          f"{'lat p50':>9}{'p99':>9}{'max':>9}")
    for name, t in summary["tasks"].items():
        ex, lat = t["exec"] or {}, t["latency"] or {}
        print(f"{name:12}{t['activations']:>7}{t['overruns']:>6}{us(ex, 'mean_s'):>10}"
              f"{us(ex, 'p99_s')}{us(ex, 'max_s')}{us(lat, 'p50_s')}{us(lat, 'p99_s')}"
              f"{us(lat, 'max_s')}")
    print("\nCPU per node (user + system over the run, % of one core)")
    for n in pids:
        if cpu0[n] is None or last[n] is None:
            continue
        span = max(1e-9, last_wall[n] - wall0)
        print(f"{n:24}{100 * (last[n] - cpu0[n]) / span:7.1f} %   ({plan.process(n).role})")
    if probes:
        wake_job, udp_job, watchdog_ms = probes
        print_probe(wake_job.result(timeout=60), udp_job.result(timeout=60), watchdog_ms,
                    summary["tasks"], remote.get("rtt"), trips, args.seconds)
    print(f"\nrun directory: {run_dir}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
