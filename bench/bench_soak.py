"""Soak benchmark: the classical rig (`brahma run --rig classical --degrade`) for a long run, with
its memory, timing drift, overruns, watchdog trips and link loss sampled from outside.

    .venv/bin/python bench/bench_soak.py [--minutes 30] [--variant steady|load]
                                         [--writes-per-s 20] [--sample-s 5] [--bound-mb 5]

steady: headless (target and controller node only). load: with the dashboard, a WebSocket page
client reading its frames, and an External Mode client writing `reference.amplitude` (the
initial amplitudes and 0.95 of them, alternately: a valid loop either way) `--writes-per-s`
times a second.

Sampled every `--sample-s` from outside the rig: VmRSS (/proc/<pid>/status) and CPU time
(/proc/<pid>/stat) of every node and of the launcher; via External Mode `status`: tick, task
overruns and skipped activations. After a warm-up (2 min, or 20 % of a shorter run) per node:
RSS at warm-up end and at the end, growth (MB), least-squares slope (MB/h), PASS/FAIL against
`--bound-mb`. Timing drift = wall time elapsed - ticks x base period, between the first and the
last sample of the running target. From the run's summary.json: watchdog trips, link loss per
direction. Exit code 1 if a node's growth exceeds the bound or the run did not complete.
The samples go to soak.csv in the run directory (kept; its path is printed), with meta.json
(the options, the wall time, the load average, and the load clients' statistics), so that
`--report-only RUN_DIR` prints the same report again from them. `--save FILE` also writes the
report to FILE (docs/soak/<variant>.txt: `bench/reliability_table.py` puts those files into
docs/reliability.md).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from bench_rig import cpu_seconds
from websockets.sync.client import connect as ws_connect

from brahma.hil.rig import load_rig
from brahma.host.client import ExternalModeClient
from brahma.rt.machine import proc_status

TOKEN = "soak-token"
PARAM = "reference.amplitude"


def rss_mb(pid: int) -> float | None:
    """VmRSS of a live process (MB = 2**20 bytes), None once it is gone."""
    kib = proc_status(pid).get("VmRSS")
    return None if kib is None else kib / 1024


def children(ppid: int) -> dict[int, list[str]]:
    """The live child processes of `ppid`: pid -> command line."""
    out = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text().rsplit(")", 1)[1].split()
            if int(stat[1]) == ppid:
                out[int(d.name)] = (d / "cmdline").read_bytes().decode().split("\0")[:-1]
        except (OSError, IndexError, ValueError):
            continue
    return out


def node_pids(run: subprocess.Popen, plan: dict) -> dict[str, int]:
    """Each node of plan.json matched to the launcher's child with its command line."""
    kids = children(run.pid)
    out = {}
    for p in plan["processes"]:
        for pid, argv in kids.items():
            if argv[1:] == p["argv"][1:]:  # the interpreter path may differ by a symlink
                out[p["name"]] = pid
    return out


@dataclass
class Writer:
    """Load variant: `reference.amplitude` written `rate_hz` times a second until stopped."""

    client: ExternalModeClient
    rate_hz: float
    sent: int = 0
    acked: int = 0
    rejected: int = 0
    timeouts: int = 0
    errors: list[str] = field(default_factory=list)
    ack_s: list[float] = field(default_factory=list)
    stop: threading.Event = field(default_factory=threading.Event)

    def run(self) -> None:
        base = np.asarray(self.client.get(PARAM), dtype=float)
        period = 1.0 / self.rate_hz
        due = time.monotonic()
        while not self.stop.is_set():
            value = base * (0.95 if self.sent % 2 == 0 else 1.0)
            t0 = time.monotonic()
            self.sent += 1
            try:
                self.client.set(PARAM, value)
                self.acked += 1
                self.ack_s.append(time.monotonic() - t0)
            except TimeoutError:
                self.timeouts += 1
            except Exception as e:  # a refusal is counted and named, the soak goes on
                self.rejected += 1
                if len(self.errors) < 3:
                    self.errors.append(f"{type(e).__name__}: {e}")
            due += period
            self.stop.wait(max(0.0, due - time.monotonic()))


@dataclass
class Page:
    """Load variant: a dashboard page on the WebSocket, reading its data frames."""

    url: str
    frames: int = 0
    nbytes: int = 0
    max_gap_s: float = 0.0
    error: str | None = None
    ended_at: float | None = None  # monotonic time the connection ended by itself
    stop: threading.Event = field(default_factory=threading.Event)

    def run(self) -> None:
        try:
            with ws_connect(self.url, max_size=None, open_timeout=30) as ws:
                json.loads(ws.recv(timeout=30))  # init
                last = None
                while not self.stop.is_set():
                    try:
                        text = ws.recv(timeout=1.0)
                    except TimeoutError:
                        continue
                    if json.loads(text).get("type") != "data":
                        continue
                    now = time.monotonic()
                    if last is not None:
                        self.max_gap_s = max(self.max_gap_s, now - last)
                    last = now
                    self.frames += 1
                    self.nbytes += len(text)
        except Exception as e:  # the dashboard closes it at the end of the run, too
            if not self.stop.is_set():
                self.ended_at, self.error = time.monotonic(), f"{type(e).__name__}: {e}"


@dataclass
class Sample:
    mono: float  # time.monotonic()
    t: float  # s since the run's start gate (approximately: the first RUNNING status)
    rss: dict[str, float | None]
    cpu: dict[str, float | None]
    state: str
    tick: int | None
    overruns: int | None
    skipped: int | None


def status_of(client: ExternalModeClient) -> tuple[str, int | None, int | None, int | None]:
    try:
        r = client.status()
    except Exception:  # a missed status is a gap in the samples, not an error
        return "NO ANSWER", None, None, None
    return (r.state.name, r.tick, sum(t.overruns for t in r.tasks),
            sum(t.skipped for t in r.tasks))


def start_rig(args: argparse.Namespace, run_dir: Path) -> tuple[subprocess.Popen, list[str]]:
    cmd = [str(Path(sys.executable).with_name("brahma")), "run", "--rig", "classical",
           "--degrade", "--duration", str(args.minutes * 60), "--out", str(run_dir),
           "--token", TOKEN, "--no-report"]
    if args.variant == "steady":
        cmd.append("--headless")
    if args.no_rt:
        cmd.append("--no-rt")
    run = subprocess.Popen(cmd, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    lines: list[str] = []

    def pump() -> None:
        with open(run_dir.parent / f"{run_dir.name}.launcher.log", "w") as log:
            for line in run.stderr:
                lines.append(line.rstrip())
                log.write(line)
    threading.Thread(target=pump, daemon=True).start()
    return run, lines


def wait_up(run: subprocess.Popen, lines: list[str], timeout_s: float = 120) -> None:
    deadline = time.monotonic() + timeout_s
    while not any("all nodes up" in s for s in lines):
        if run.poll() is not None or time.monotonic() > deadline:
            tail = "\n".join(lines[-15:])
            raise SystemExit(f"bench_soak: the rig did not come up:\n{tail}")
        time.sleep(0.1)


def sample_loop(run: subprocess.Popen, pids: dict[str, int], client: ExternalModeClient,
                every_s: float) -> list[Sample]:
    samples: list[Sample] = []
    t_start = None
    while run.poll() is None:
        t = time.monotonic()
        state, tick, ovr, skp = status_of(client)
        if t_start is None and state == "RUNNING":
            t_start = t - max(tick or 0, 0) / 1000.0
        samples.append(Sample(t, t - (t_start or t), {n: rss_mb(p) for n, p in pids.items()},
                              {n: cpu_seconds(p) for n, p in pids.items()}, state, tick, ovr,
                              skp))
        next_t = t + every_s
        while run.poll() is None and time.monotonic() < next_t:
            time.sleep(0.1)
    return samples


def memory_rows(samples: list[Sample], names: list[str], warmup_s: float,
                bound_mb: float) -> tuple[list[str], bool]:
    run = [s for s in samples if s.state == "RUNNING"]
    rows, ok = [], True
    for n in names:
        pts = [(s.t, s.rss[n]) for s in run if s.rss.get(n) is not None]
        after = [(t, m) for t, m in pts if t >= warmup_s]
        if len(after) < 2:
            rows.append(f"{n:22}{'too few samples after the warm-up':>52}   FAIL")
            ok = False
            continue
        t, m = np.array(after).T
        growth = m[-1] - m[0]
        slope = np.polyfit(t / 3600, m, 1)[0]
        verdict = "PASS" if growth <= bound_mb else "FAIL"
        ok &= verdict == "PASS"
        rows.append(f"{n:22}{pts[0][1]:9.1f}{m[0]:10.1f}{m[-1]:9.1f}{m.max():9.1f}"
                    f"{growth:+9.2f}{slope:+10.2f}   {verdict}")
    return rows, ok


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--minutes", type=float, default=30.0)
    p.add_argument("--variant", choices=("steady", "load"), default="steady")
    p.add_argument("--writes-per-s", type=float, default=20.0)
    p.add_argument("--sample-s", type=float, default=5.0)
    p.add_argument("--bound-mb", type=float, default=5.0, help="allowed RSS growth per node")
    p.add_argument("--no-rt", action="store_true", help="no real-time settings")
    p.add_argument("--out", type=Path, default=None, help="run directory (must not exist)")
    p.add_argument("--save", type=Path, default=None, help="also write the report to this file")
    p.add_argument("--report-only", type=Path, default=None, metavar="RUN_DIR",
                   help="print the report of an earlier soak run from its soak.csv/meta.json")
    args = p.parse_args()
    if args.report_only is not None:
        return report_again(args.report_only, args.save)
    if args.minutes <= 0 or args.writes_per_s <= 0 or args.sample_s <= 0:
        p.error("--minutes, --writes-per-s and --sample-s must be positive")
    duration_s = args.minutes * 60
    warmup_s = min(120.0, 0.2 * duration_s)
    run_dir = args.out or Path(tempfile.mkdtemp(prefix="bench_soak_")) / "run"
    base_hz = load_rig("classical").base_hz
    wall0 = time.monotonic()
    run, lines = start_rig(args, run_dir)
    try:
        wait_up(run, lines)
        plan = json.loads((run_dir / "plan.json").read_text())
        pids = {"launcher": run.pid, **node_pids(run, plan)}
        missing = [x["name"] for x in plan["processes"] if x["name"] not in pids]
        if missing:
            raise SystemExit(f"bench_soak: no process found for node(s) {missing}")
        target_ep = plan["endpoints"][plan["processes"][0]["name"]]
        client = ExternalModeClient.connect(target_ep, TOKEN, rig="classical", timeout_s=30)
        client.timeout_s = 2.0
        workers: list[Writer | Page] = []
        if args.variant == "load":
            writer_client = ExternalModeClient.connect(target_ep, TOKEN, rig="classical",
                                                       timeout_s=30)
            writer_client.timeout_s = 2.0
            port = plan["endpoints"]["host"].rsplit(":", 1)[1]
            workers = [Writer(writer_client, args.writes_per_s),
                       Page(f"ws://127.0.0.1:{port}/ws")]
        threads = [threading.Thread(target=w.run, daemon=True) for w in workers]
        for th in threads:
            th.start()
        samples = sample_loop(run, pids, client, args.sample_s)
        for w in workers:
            w.stop.set()
        for th in threads:
            th.join(timeout=10)
        client.close()
        if args.variant == "load":
            workers[0].client.close()
    finally:
        if run.poll() is None:
            run.terminate()
        run.wait(timeout=120)
    wall = time.monotonic() - wall0
    names = list(pids)
    write_csv(run_dir / "soak.csv", samples, names)
    meta = {"minutes": args.minutes, "variant": args.variant, "writes_per_s": args.writes_per_s,
            "sample_s": args.sample_s, "bound_mb": args.bound_mb, "warmup_s": warmup_s,
            "base_hz": base_hz, "wall_s": wall, "loadavg": list(os.getloadavg()),
            "date": time.strftime("%Y-%m-%d %H:%M"), "cpus": os.cpu_count(),
            "returncode": run.returncode, "load": load_stats(workers, samples)}
    (run_dir / "meta.json").write_text(json.dumps(meta, indent=1))
    return report_again(run_dir, args.save)


def load_stats(workers: list, samples: list[Sample]) -> dict[str, Any] | None:
    """The load clients' numbers, JSON-ready (None: the steady variant)."""
    if not workers:
        return None
    w, pg = workers
    acks = np.array(w.ack_s) * 1e3 if w.ack_s else np.zeros(1)
    running = [s for s in samples if s.state == "RUNNING"]
    closed_at_end = bool(pg.error and running and pg.ended_at is not None
                         and pg.ended_at > running[-1].mono)
    return {"sent": w.sent, "acked": w.acked, "rejected": w.rejected, "timeouts": w.timeouts,
            "errors": w.errors, "ack_ms": {"p50": float(np.percentile(acks, 50)),
                                           "p99": float(np.percentile(acks, 99)),
                                           "max": float(acks.max())},
            "page": {"frames": pg.frames, "bytes": pg.nbytes, "max_gap_s": pg.max_gap_s,
                     "error": pg.error, "closed_at_end": closed_at_end}}


def read_csv(path: Path) -> tuple[list[Sample], list[str]]:
    lines = path.read_text().splitlines()
    head = lines[0].split(",")
    names = [h[:-len("_rss_mb")] for h in head if h.endswith("_rss_mb")]

    def num(v: str, kind: type = float) -> Any:
        return None if v == "" else kind(v)

    samples = []
    for line in lines[1:]:
        row = dict(zip(head, line.split(","), strict=True))
        t = float(row["t_s"])
        samples.append(Sample(t, t, {n: num(row[f"{n}_rss_mb"]) for n in names},
                              {n: num(row[f"{n}_cpu_s"]) for n in names}, row["state"],
                              num(row["tick"], int), num(row["overruns"], int),
                              num(row["skipped"], int)))
    return samples, names


def report_again(run_dir: Path, save: Path | None) -> int:
    """Print (and save) the report of the soak run in `run_dir`; the exit status of the run."""
    samples, names = read_csv(run_dir / "soak.csv")
    meta = json.loads((run_dir / "meta.json").read_text())
    summary = json.loads((run_dir / "summary.json").read_text())
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        report(meta, run_dir, summary, samples, names)
    text = out.getvalue()
    print(text, end="")
    if save is not None:
        save.parent.mkdir(parents=True, exist_ok=True)
        save.write_text(text)
    _, mem_ok = memory_rows(samples, names, meta["warmup_s"], meta["bound_mb"])
    completed = summary.get("status") == "completed" and meta["returncode"] == 0
    return 0 if mem_ok and completed else 1


def write_csv(path: Path, samples: list[Sample], names: list[str]) -> None:
    head = ["t_s", "state", "tick", "overruns", "skipped",
            *(f"{n}_rss_mb" for n in names), *(f"{n}_cpu_s" for n in names)]
    rows = [",".join(head)]
    for s in samples:
        vals = [f"{s.t:.3f}", s.state, s.tick, s.overruns, s.skipped,
                *(s.rss.get(n) for n in names), *(s.cpu.get(n) for n in names)]
        rows.append(",".join("" if v is None else str(v) for v in vals))
    path.write_text("\n".join(rows) + "\n")


def report(meta: dict[str, Any], run_dir: Path, summary: dict, samples: list[Sample],
           names: list[str]) -> None:
    minutes, warmup_s, base_hz = meta["minutes"], meta["warmup_s"], meta["base_hz"]
    bound_mb = meta["bound_mb"]
    target = summary.get("target") or {}
    link = target.get("link") or {}
    remote = link.get("remote") or {}
    ctl = (summary.get("messages") or {}).get("controller") or link.get("controller") or {}
    # tick -1: RUNNING before the first tick (the start gate): not a point of the tick clock
    running = [s for s in samples if s.state == "RUNNING" and s.tick is not None and s.tick >= 0]
    print(f"soak ({meta.get('date', 'date not recorded')}, {meta.get('cpus', '?')} CPUs): rig "
          f"classical --degrade, variant {meta['variant']}, {minutes:g} min "
          f"({minutes * 60:g} s run), warm-up {warmup_s:g} s, sample every "
          f"{meta['sample_s']:g} s, {len(samples)} samples ({len(running)} while running); run "
          f"{summary.get('status')} after {target.get('ticks')} ticks"
          + (f" ({summary.get('fault')})" if summary.get("fault") else "")
          + f"; wall {meta['wall_s']:.0f} s incl. start/stop; load average at the end "
          + " ".join(f"{x:.2f}" for x in meta["loadavg"]))
    print(f"\nmemory (VmRSS, MB; bound: growth <= {bound_mb:g} MB after the warm-up)")
    print(f"{'process':22}{'first':>9}{'warm-up':>10}{'end':>9}{'max':>9}{'growth':>9}"
          f"{'MB/h':>10}   verdict")
    rows, _ = memory_rows(samples, names, warmup_s, bound_mb)
    print("\n".join(rows))
    print("\nCPU (user + system while running, % of one core)")
    if len(running) >= 2:
        a, b = running[0], running[-1]
        for n in names:
            if a.cpu.get(n) is not None and b.cpu.get(n) is not None:
                print(f"{n:22}{100 * (b.cpu[n] - a.cpu[n]) / max(b.t - a.t, 1e-9):7.1f} %")
    print("\ntiming")
    if len(running) >= 2:
        a, b = running[0], running[-1]
        drift = [(s.t - a.t) - (s.tick - a.tick) / base_hz for s in running]
        print(f"  drift (wall - ticks x {1e3 / base_hz:g} ms) over {b.t - a.t:.0f} s: "
              f"{drift[-1] * 1e3:+.1f} ms at the end ({drift[-1] / (b.t - a.t) * 6e4:+.2f} "
              f"ms/min), range {min(drift) * 1e3:+.1f} .. {max(drift) * 1e3:+.1f} ms "
              f"(each sample +- one status round trip)")
        print(f"  overruns {b.overruns}, skipped activations {b.skipped} (all tasks, "
              f"last status at tick {b.tick}); during the warm-up: "
              f"{max((s.overruns for s in running if s.t <= warmup_s), default=0)}")
    else:
        print("  too few status samples while running")
    trips = [e for e in (remote.get("watchdog") or {}).get("events", [])
             if e.get("kind") == "trip"]
    print(f"  watchdog trips {len(trips)} ({len(trips) / (minutes * 60):.2f}/s; policy "
          f"degrade); target late (catch-up) ticks {remote.get('late_ticks', '-')}")
    lag = remote.get("lag")
    if lag:
        print(f"  largest lag behind real time {lag['max_seen_ms']:.1f} ms; lag guard at "
              f"{lag['max_lag_ms']:g} ms: {lag['events']} times 0 V until caught up")
    print("\nlink (from summary.json)")
    print(f"  {'stream':34}{'received':>10}{'lost':>8}{'lost %':>9}")
    for what, s in (("target -> controller (counts)", ctl.get("target_to_controller")),
                    ("controller -> target (codes)", remote.get("controller_to_target"))):
        if s:
            n = s["received"] + s["lost"]
            print(f"  {what:34}{s['received']:>10}{s['lost']:>8}"
                  f"{100 * s['lost'] / max(n, 1):>8.3f}%")
        else:
            print(f"  {what:34}{'not reported':>27}")
    w = meta.get("load")
    if w is not None:
        acks, pg = w["ack_ms"], w["page"]
        print(f"\nload: {PARAM} writes at {meta['writes_per_s']:g}/s: sent {w['sent']}, acked "
              f"{w['acked']}, rejected {w['rejected']}, timed out {w['timeouts']}; ack p50 "
              f"{acks['p50']:.1f} ms, p99 {acks['p99']:.1f} ms, max {acks['max']:.1f} ms"
              + (f"; first errors {w['errors']}" if w["errors"] else ""))
        rate = pg["frames"] / (minutes * 60)
        if pg["closed_at_end"]:
            end = "closed by the dashboard after the last running sample (the run's end)"
        else:
            end = f"ERROR while running: {pg['error']}" if pg["error"] else "open to the end"
        print(f"      dashboard page: {pg['frames']} data frames ({rate:.1f}/s), "
              f"{pg['bytes'] / 1e6:.1f} MB, longest gap {pg['max_gap_s'] * 1e3:.0f} ms; {end}")
    print(f"\nrun directory: {run_dir} (soak.csv: the samples)")


if __name__ == "__main__":
    sys.exit(main())
