"""Bench of the device node (brahma.io.sim.bench_motor / device_node, brahma.hil.device_board).

Run: .venv/bin/python bench/bench_device.py [--seconds 5] [--frames 2000]   (prints tables)

1. Model step: cost of one control period of the device model (sub-steps of 0.1 ms), and of one
   sensor reading (encoder count + current code).
2. Free-running node (`brahma device` process, 1 kHz own clock) while this process writes DAC
   frames every 2 ms: the node's loop timing (wake-up latency, step time, overruns, skipped
   periods) and the one-way latency of its count stream to this process.
3. Lockstep node: round trip DAC frame -> count reply over loopback, as the target sees it
   (`DeviceDac.write_codes` then `DeviceQuadrature.read_counts` waiting for the reply).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time

import numpy as np

from brahma.hil.device_board import COMMAND_TOPIC, DeviceDac, DeviceQuadrature, sensors_topic
from brahma.io.codes import volts_to_code
from brahma.io.sim import bench_motor as dm
from brahma.wire.link import Link, free_local_port
from brahma.wire.schema import Command, CommandCode


def percentiles_us(samples_s: np.ndarray) -> tuple[float, float, float, float]:
    """(p50, p99, p99.9, max) in microseconds."""
    p50, p99, p999 = np.percentile(samples_s, [50, 99, 99.9])
    return p50 * 1e6, p99 * 1e6, p999 * 1e6, float(np.max(samples_s)) * 1e6


def model_rows(repeat: int) -> list[tuple]:
    model, seed = dm.build_named("bench-1")
    state = dm.initial_state(model, seed)
    dm.set_dac_code(model, state, int(volts_to_code(3.0)))
    rows = []
    for period in (1e-3, 4e-3):
        n = round(period / model.substep_s)
        times = np.empty(repeat)
        for i in range(repeat):
            t0 = time.perf_counter()
            dm.advance(model, state, period)
            times[i] = time.perf_counter() - t0
        rows.append((f"advance {period * 1e3:g} ms ({n} sub-steps)", *percentiles_us(times)))
    times = np.empty(repeat)
    for i in range(repeat):
        t0 = time.perf_counter()
        dm.read_counts(model, state)
        dm.read_current_code(model, state)
        times[i] = time.perf_counter() - t0
    rows.append(("read counts + current code", *percentiles_us(times)))
    return rows


class Node:
    """A `brahma device` process connected to this process's link."""

    def __init__(self, mode: str, rig: str) -> None:
        port = free_local_port()
        self.link = Link.open(1, rig=rig, listen=[f"tcp/127.0.0.1:{port}"])
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "brahma.host.cli", "device", "--node-id", "11", "--connect",
             f"tcp/127.0.0.1:{port}", "--rig", rig, "--mode", mode, "--idle-timeout-s", "120",
             "--watchdog-s", "0.5"], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
            text=True)
        self.dac = DeviceDac(self.link)
        self.quad = DeviceQuadrature(self.link, self.dac)
        self.dac.configure()
        self.quad.configure({"mode": mode, "sync_timeout_s": 1.0, "activate_timeout_s": 30.0,
                             "stale_after": 1000})
        self.dac.activate()
        self.quad.activate()

    def stop(self) -> dict:
        self.link.publish(COMMAND_TOPIC, Command(CommandCode.STOP), tick=0)
        out, _ = self.proc.communicate(timeout=30)
        snapshot = self.link.snapshot()
        for board in (self.quad, self.dac):
            board.release()
        self.link.close()
        return {"node": json.loads(out), "target": snapshot}


def free_rows(seconds: float) -> list[tuple]:
    node = Node("free", "bench-free")
    code = int(volts_to_code(2.0))
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        node.dac.write_codes([code, 4095 - code][int(time.monotonic()) % 2], 0)
        node.quad.read_counts(0)
        time.sleep(2e-3)
    result = node.stop()
    loop = result["node"]["loop"]
    lat, ex = loop["latency"], loop["exec"]
    stream = result["target"]["received"][sensors_topic(0)]["streams"]["11"]
    one_way = stream["latency"]
    us = 1e6
    return [
        ("node wake-up latency", lat["p50_s"] * us, lat["p99_s"] * us, lat["p999_s"] * us,
         lat["max_s"] * us, f"{lat['count']} ticks"),
        ("node step (advance+publish+poll)", ex["mean_s"] * us, ex["p99_s"] * us, float("nan"),
         ex["max_s"] * us, f"mean in the p50 column; overruns {loop['overruns']}, "
         f"skipped {loop['skipped']}"),
        ("count one-way node -> target", one_way["p50_s"] * us, one_way["p99_s"] * us,
         one_way["p999_s"] * us, one_way["max_s"] * us,
         f"lost {stream['lost']} of {stream['received'] + stream['lost']}"),
    ]


def lockstep_rows(frames: int) -> list[tuple]:
    node = Node("lockstep", "bench-lock")
    rtt = np.empty(frames)
    codes = [int(volts_to_code(4.0 * np.sin(2 * np.pi * k / 500))) for k in range(frames)]
    for k, c in enumerate(codes):
        t0 = time.perf_counter()
        node.dac.write_codes(c, 0)
        node.quad.read_counts(0)
        rtt[k] = time.perf_counter() - t0
    result = node.stop()
    ex = result["node"]["loop"]["exec"]
    late = int(np.sum(rtt > 0.9))  # reads that hit the sync timeout (no reply)
    return [("DAC frame -> count reply (target)", *percentiles_us(rtt),
             f"{frames} frames, {late} timeouts"),
            ("node work per frame", ex["mean_s"] * 1e6, ex["p99_s"] * 1e6, float("nan"),
             ex["max_s"] * 1e6, "mean in the p50 column")]


def table(title: str, rows: list[tuple]) -> None:
    print(f"\n{title}")
    print(f"{'':38s} {'p50':>9s} {'p99':>9s} {'p99.9':>9s} {'max':>9s}   (us)")
    for name, *vals in rows:
        nums, note = vals[:4], vals[4] if len(vals) > 4 else ""
        cells = " ".join("        -" if np.isnan(v) else f"{v:9.1f}" for v in nums)
        print(f"{name:38s} {cells}   {note}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seconds", type=float, default=5.0, help="free-running phase length")
    p.add_argument("--frames", type=int, default=2000, help="lockstep round trips")
    p.add_argument("--repeat", type=int, default=5000, help="model step repetitions")
    args = p.parse_args()
    table("device model (unit bench-1~0, finger load IV_theta5)", model_rows(args.repeat))
    table(f"free-running node, 1 kHz own clock, {args.seconds:g} s, frames every 2 ms",
          free_rows(args.seconds))
    table("lockstep node, 1 ms per frame, over loopback", lockstep_rows(args.frames))


if __name__ == "__main__":
    main()
