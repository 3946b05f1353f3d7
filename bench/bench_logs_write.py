"""Cost of `RunLogWriter` on the caller's side (the real-time loop) and its throughput.

Two loads, each with zstd, lz4 and no chunk compression:
- paced: a 1 kHz loop (sleep to the next ms) writing --signals samples of --fields floats
  per tick for --seconds: cost per write_sample call and per tick (all signals), p50/p99/max;
  includes waiting for the GIL held by the writer thread.
- burst: --burst write_sample calls back to back: per-call cost, the rate the caller achieves,
  how many samples the writer dropped (queue bound max_pending=100 000) and how long close()
  took to drain the rest; with overflow="block" the rate is the writer thread's throughput.

    .venv/bin/python bench/bench_logs_write.py --seconds 3
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from brahma.logs import RunLogWriter, read_log


def percentiles(ns: np.ndarray) -> str:
    us = ns / 1e3
    return f"{np.percentile(us, 50):7.2f} {np.percentile(us, 99):7.2f} {us.max():8.1f}"


def paced(path: Path, compression: str, seconds: float, n_signals: int, n_fields: int) -> list:
    per_call, per_tick = [], []
    values = np.arange(n_fields, dtype=float)
    with RunLogWriter(path, {"bench": "paced"}, compression=compression) as w:
        sigs = [w.add_signal(f"s{i}", n_fields) for i in range(n_signals)]
        n_ticks = int(seconds * 1000)
        due = time.monotonic()
        for tick in range(n_ticks):
            t = tick * 1e-3
            t0 = time.perf_counter_ns()
            for s in sigs:
                a = time.perf_counter_ns()
                w.write_sample(s, tick, t, values)
                per_call.append(time.perf_counter_ns() - a)
            per_tick.append(time.perf_counter_ns() - t0)
            due += 1e-3
            time.sleep(max(0.0, due - time.monotonic()))
        dropped = w.dropped
    log = read_log(path)
    stored = sum(s.ticks.size for s in log.signals.values())
    return [np.array(per_call), np.array(per_tick), dropped, stored, path.stat().st_size]


def burst(path: Path, compression: str, overflow: str, n: int, n_fields: int) -> list:
    per_call = np.empty(n, dtype=np.int64)
    values = np.arange(n_fields, dtype=float)
    w = RunLogWriter(path, {"bench": "burst"}, compression=compression, overflow=overflow)
    sig = w.add_signal("s", n_fields)
    start = time.perf_counter()
    for i in range(n):
        a = time.perf_counter_ns()
        w.write_sample(sig, i, i * 1e-3, values)
        per_call[i] = time.perf_counter_ns() - a
    elapsed = time.perf_counter() - start
    c0 = time.perf_counter()
    w.close()
    drain = time.perf_counter() - c0
    return [per_call, n / elapsed, w.dropped, drain, path.stat().st_size]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--signals", type=int, default=10)
    ap.add_argument("--fields", type=int, default=4)
    ap.add_argument("--burst", type=int, default=200_000)
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench_logs_"))
    print(f"paced: 1 kHz x {args.signals} signals x {args.fields} float64 fields, "
          f"{args.seconds:g} s; times in us")
    print(f"{'compression':<12} {'call p50':>8} {'p99':>7} {'max':>8}   {'tick p50':>8} "
          f"{'p99':>7} {'max':>8}  {'dropped':>7} {'stored':>7} {'B/sample':>8}")
    for comp in ("zstd", "lz4", "none"):
        calls, ticks, dropped, stored, size = paced(tmp / f"paced_{comp}.mcap", comp,
                                                    args.seconds, args.signals, args.fields)
        print(f"{comp:<12} {percentiles(calls)}   {percentiles(ticks)}  {dropped:>7} "
              f"{stored:>7} {size / max(stored, 1):8.1f}")
    print()
    print(f"burst: {args.burst} write_sample calls back to back, {args.fields} fields; "
          "times in us")
    print(f"{'compression':<12} {'overflow':<8} {'call p50':>8} {'p99':>7} {'max':>8}  "
          f"{'calls/s':>9} {'dropped':>8} {'close s':>7} {'B/sample':>8}")
    for comp, overflow in (("zstd", "drop"), ("lz4", "drop"), ("none", "drop"),
                           ("zstd", "block")):
        calls, rate, dropped, drain, size = burst(tmp / f"burst_{comp}_{overflow}.mcap", comp,
                                                  overflow, args.burst, args.fields)
        stored = args.burst - dropped
        print(f"{comp:<12} {overflow:<8} {percentiles(calls)}  {rate:9.0f} {dropped:>8} "
              f"{drain:7.2f} {size / max(stored, 1):8.1f}")
    print()
    print("Loss on kill -9: at most the 50 ms flush interval plus scheduling delay "
          "(tests/logs/test_logs_crash.py).")


if __name__ == "__main__":
    main()
