"""Native timing probe: what this machine allows (wake-up latency, loopback UDP round trip).

    .venv/bin/python bench/bench_probe.py [--seconds 10]

Rows, one after the other, each for --seconds: the periodic probe at 1 kHz without and (as
root) with SCHED_FIFO + mlockall; the UDP ping-pong at 250 Hz and closed loop (the next
datagram as soon as the reply is back: the floor). Latencies in us; ">N ms": samples later
than N ms; load: 1-minute load average at the end of the row's window; steal: CPU steal over
the window (% of all CPU time).
"""

from __future__ import annotations

import argparse
import os
import sys

from probe import ProbeResult, fifo_applied, run_periodic, run_pingpong, table

from brahma.rt import RtSettings


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--rate", type=float, default=1000.0, help="periodic probe rate (Hz)")
    p.add_argument("--udp-rate", type=float, default=250.0, help="ping-pong rate (Hz)")
    args = p.parse_args()
    rows: list[tuple[str, ProbeResult]] = [
        (f"periodic {args.rate:g} Hz", run_periodic(args.rate, args.seconds))]
    notes = []
    if os.geteuid() == 0:
        prio = RtSettings().fifo_priority
        r = run_periodic(args.rate, args.seconds, fifo=prio)
        label = f"periodic {args.rate:g} Hz SCHED_FIFO {prio}"
        rows.append((label if fifo_applied(r) else f"{label} (refused)", r))
        notes += [f"{label}: {n}" for n in r.notes]
    else:
        notes.append("not root: no SCHED_FIFO row")
    rows.append((f"UDP ping-pong {args.udp_rate:g} Hz (RTT)",
                 run_pingpong(args.udp_rate, args.seconds)))
    rows.append(("UDP closed loop (RTT)", run_pingpong(args.udp_rate, args.seconds, closed=True)))
    print(f"native probe: {args.seconds:g} s per row, {os.cpu_count()} CPUs (us)")
    print(table(rows))
    for n in notes:
        print(f"note: {n}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
