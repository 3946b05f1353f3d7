"""Bench of External Mode and the dashboard, each part in its own process: the demo target
(1 kHz plant, 250 Hz controller), `brahma dashboard`, and this script as the WebSocket page and the
Python client.

Run: .venv/bin/python bench/bench_dashboard.py [--seconds 10] [--writes 300]
Prints a table (no assertions):
  - what a page receives: data frames/s, samples/s, bytes/s and the gaps between frames;
  - parameter-write round trips: request -> validated -> applied at a tick boundary -> ack, from
    the Python client, and from a page through the dashboard (page -> host -> target -> page);
  - status-read round trips.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from websockets.sync.client import connect as ws_connect

from brahma.hil.spawn import ReadyProcess
from brahma.host.client import ExternalModeClient
from brahma.wire.link import free_local_port

TOKEN = "bench-token"


def stats_ms(samples_s: list[float]) -> str:
    a = np.asarray(samples_s) * 1e3
    return (f"{len(a):>6}  {np.percentile(a, 50):8.2f}  {np.percentile(a, 99):8.2f}  "
            f"{a.max():8.2f}")


def page_rate(url: str, seconds: float) -> dict[str, float]:
    frames = samples = nbytes = 0
    gaps, last = [], None
    with ws_connect(url.replace("http", "ws") + "ws", max_size=None) as ws:
        json.loads(ws.recv())  # init
        t_end = time.monotonic() + seconds
        t0 = time.monotonic()
        while (left := t_end - time.monotonic()) > 0:
            try:
                text = ws.recv(timeout=left)
            except TimeoutError:
                break
            m = json.loads(text)
            if m["type"] != "data":
                continue
            now = time.monotonic()
            if last is not None:
                gaps.append(now - last)
            last = now
            frames += 1
            nbytes += len(text)
            samples += sum(len(s["k"]) for s in m["samples"].values())
        wall = time.monotonic() - t0
    return {"frames_s": frames / wall, "samples_s": samples / wall, "bytes_s": nbytes / wall,
            "gaps": gaps}


def client_writes(client: ExternalModeClient, n: int) -> list[float]:
    out = []
    for i in range(n):
        t0 = time.perf_counter()
        client.set("kp", 0.85 + 0.01 * (i % 2))
        out.append(time.perf_counter() - t0)
    return out


def page_writes(url: str, n: int) -> list[float]:
    out = []
    with ws_connect(url.replace("http", "ws") + "ws", max_size=None) as ws:
        ws.recv()
        for i in range(n):
            t0 = time.perf_counter()
            ws.send(json.dumps({"op": "set", "id": i, "name": "kp",
                                "value": 0.85 + 0.01 * (i % 2), "token": TOKEN}))
            while True:
                m = json.loads(ws.recv(timeout=10))
                if m["type"] == "reply" and m["id"] == i:
                    break
            if not m["ok"]:
                raise SystemExit(f"page write refused: {m['text']}")
            out.append(time.perf_counter() - t0)
    return out


def main() -> int:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from helpers.demo_target import DemoTargetProcess  # test scaffolding, in tests/helpers

    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seconds", type=float, default=10.0, help="page-rate measurement length")
    p.add_argument("--writes", type=int, default=300, help="parameter writes per path")
    p.add_argument("--update-hz", type=float, default=20.0)
    p.add_argument("--sample-hz", type=float, default=50.0)
    args = p.parse_args()
    with DemoTargetProcess(TOKEN, "--autostart") as target:
        port = free_local_port()
        with ReadyProcess([sys.executable, "-m", "brahma.host.cli", "dashboard", "--connect",
                           target.endpoint, "--token", TOKEN, "--port", str(port),
                           "--update-hz", str(args.update_hz),
                           "--sample-hz", str(args.sample_hz)]) as dash:
            url = dash.ready["url"]
            time.sleep(1.0)  # let the stream settle
            rate = page_rate(url, args.seconds)
            with ExternalModeClient.connect(target.endpoint, token=TOKEN) as client:
                signals = len(client.signals())
                writes = client_writes(client, args.writes)
                reads = []
                for _ in range(args.writes):
                    t0 = time.perf_counter()
                    client.status()
                    reads.append(time.perf_counter() - t0)
                via_page = page_writes(url, args.writes)
                status = client.status()
    print(f"dashboard: update_hz {args.update_hz:g}, sample_hz {args.sample_hz:g}, 5 scope "
          f"signals of {signals}; measured over {args.seconds:g} s")
    print(f"  frames/s {rate['frames_s']:.1f}   samples/s {rate['samples_s']:.0f}   "
          f"kB/s {rate['bytes_s'] / 1e3:.1f}")
    print(f"{'round trip (ms)':<44}{'n':>6}  {'p50':>8}  {'p99':>8}  {'max':>8}")
    print(f"{'gap between page frames':<44}{stats_ms(rate['gaps'])}")
    print(f"{'parameter write, Python client (applied+ack)':<44}{stats_ms(writes)}")
    print(f"{'parameter write, page -> dashboard -> target':<44}{stats_ms(via_page)}")
    print(f"{'status read, Python client':<44}{stats_ms(reads)}")
    plant = {t.name: t for t in status.tasks}["plant"]
    print(f"target during the bench: {plant.runs} plant steps, {plant.overruns} overruns, "
          f"{plant.skipped} skipped; counters {dict(status.counters)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
