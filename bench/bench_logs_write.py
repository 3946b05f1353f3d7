"""Cost of `RunLogWriter` on the caller's side (the real-time loop), its throughput and its CPU
per sample (caller and writer thread).

Three loads (paced and burst with zstd, lz4 and no chunk compression):
- paced: a 1 kHz loop (sleep to the next ms) writing --signals samples of --fields floats
  per tick for --seconds: cost per write_sample call and per tick (all signals), p50/p99/max;
  includes waiting for the GIL held by the writer thread.
- burst: --burst write_sample calls back to back: per-call cost, the rate the caller achieves,
  how many samples the writer dropped (queue bound max_pending=100 000) and how long close()
  took to drain the rest; with overflow="block" the rate is the writer thread's throughput.
- cpu: --cpu-samples samples of --signals signals, as the log pump hands them over, either one
  write_sample call per sample (the pump before block writes) or one write_samples call per
  signal and block of --blocks samples (20: a 1 kHz tap drained every 20 ms), overflow="block":
  CPU time per sample of the calling thread (thread_time) and of the writer thread (process
  CPU minus the caller's), and the share of one core both take at 6 000 samples/s (the rig's
  log rate; pure Python, so about the GIL time they take from the real-time loop).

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


def cpu_cost(path: Path, compression: str, n: int, n_signals: int, n_fields: int,
             block: int) -> tuple[float, float]:
    """(caller, writer thread) CPU seconds for n samples; block 0: one write_sample per
    sample, in the same interleaving as blocks of 20."""
    per = n // n_signals
    ticks = np.arange(per, dtype=np.int64)
    times, values = ticks * 1e-3, np.tile(np.arange(n_fields, dtype=float), (per, 1))
    step = block or 20
    p0, c0 = time.process_time(), time.thread_time()
    w = RunLogWriter(path, {"bench": "cpu"}, compression=compression, overflow="block")
    sigs = [w.add_signal(f"s{i}", n_fields) for i in range(n_signals)]
    for a in range(0, per, step):
        b = min(a + step, per)
        for s in sigs:
            if block:
                w.write_samples(s, ticks[a:b], times[a:b], values[a:b])
            else:  # what the pump did per sample
                for i in range(a, b):
                    w.write_sample(s, int(ticks[i]), float(times[i]), values[i])
    w.close()
    caller = time.thread_time() - c0
    writer = time.process_time() - p0 - caller
    stored = sum(sig.ticks.size for sig in read_log(path).signals.values())
    assert stored == per * n_signals and w.dropped == 0, (stored, w.dropped)
    return caller / stored, writer / stored


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--signals", type=int, default=10)
    ap.add_argument("--fields", type=int, default=4)
    ap.add_argument("--burst", type=int, default=200_000)
    ap.add_argument("--cpu-samples", type=int, default=120_000)
    ap.add_argument("--blocks", default="20,200", help="block sizes, comma-separated")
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
    print(f"cpu: {args.cpu_samples} samples, {args.signals} signals x {args.fields} fields, "
          "overflow=block; CPU us per sample, % of one core at 6 000 samples/s")
    print(f"{'compression':<12} {'calls':<20} {'caller':>7} {'writer':>7} {'total':>7} "
          f"{'% core':>7}")
    for comp in ("zstd", "none"):
        for block in (0, *(int(b) for b in args.blocks.split(","))):
            caller, writer = cpu_cost(tmp / f"cpu_{comp}_{block}.mcap", comp,
                                      args.cpu_samples, args.signals, args.fields, block)
            calls = f"write_samples x{block}" if block else "write_sample"
            total = caller + writer
            print(f"{comp:<12} {calls:<20} {caller * 1e6:7.2f} {writer * 1e6:7.2f} "
                  f"{total * 1e6:7.2f} {total * 6000 * 100:7.1f}")
    print()
    print("Loss on kill -9: at most the 50 ms flush interval plus scheduling delay "
          "(tests/logs/test_logs_crash.py).")


if __name__ == "__main__":
    main()
