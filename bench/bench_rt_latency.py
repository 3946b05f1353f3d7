"""Wake-up latency, execution time, overruns and CPU share of the executive at 1 kHz.

A plant task (36-state linear model, x = A x + B u) every tick and a controller task
(u = -K x, K 12x36) every 4th tick, which talk through mailboxes: the thesis's split of
simulation and control (spec §6). Each configuration (mode x SCHED_FIFO on/off) runs for
--seconds; one table row per task (and, in synchronous mode, per tick).

    .venv/bin/python bench/bench_rt_latency.py --seconds 10
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

from brahma.rt import (
    Executive,
    ExecutiveConfig,
    Mailbox,
    OverrunPolicy,
    RtSettings,
    RunResult,
)
from brahma.rt.result import TABLE_HEAD, table_row


class Plant:
    name = "plant"

    def __init__(self, u: Mailbox, y: Mailbox) -> None:
        rng = np.random.default_rng(0)
        self.A = np.eye(36) + 1e-3 * rng.standard_normal((36, 36))
        self.B = 1e-3 * rng.standard_normal((36, 12))
        self.x = np.ones(36)
        self.u, self.y = u, y

    def step(self, tick: int, t: float) -> None:
        self.x = self.A @ self.x + self.B @ self.u.read_at(tick).value
        self.y.write(self.x, tick)


class Controller:
    name = "control"

    def __init__(self, u: Mailbox, y: Mailbox) -> None:
        self.K = np.random.default_rng(1).standard_normal((12, 36)) * 0.1
        self.u, self.y = u, y

    def step(self, tick: int, t: float) -> None:
        self.u.write(np.clip(-self.K @ self.y.read_at(tick).value, -10.0, 10.0), tick)


def one(mode: str, fifo: bool, seconds: float, rate: float, spin_us: float,
        trace: int) -> tuple[RunResult, Mailbox]:
    u, y = Mailbox("u", np.zeros(12)), Mailbox("y", np.zeros(36))
    rt = RtSettings() if fifo else RtSettings(fifo_priority=None)
    ex = Executive(ExecutiveConfig(base_rate_hz=rate, mode=mode, rt=rt, spin_s=spin_us * 1e-6,
                                   overrun=OverrunPolicy("skip"), trace_capacity=trace))
    ex.add_task(Plant(u, y))
    ex.add_task(Controller(u, y), divisor=4)
    return ex.run(duration_s=seconds), y


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seconds", type=float, default=60.0, help="per configuration (default 60)")
    p.add_argument("--rate", type=float, default=1000.0, help="base tick rate, Hz")
    p.add_argument("--spin-us", type=float, default=ExecutiveConfig().spin_s * 1e6,
                   help="spin before each release, µs")
    p.add_argument("--modes", default="synchronous,multitask")
    p.add_argument("--fifo", choices=["both", "on", "off"], default="both")
    p.add_argument("--trace", default="", help="write the last run's Chrome trace JSON here")
    a = p.parse_args()
    fifos = {"both": [False, True], "on": [True], "off": [False]}[a.fifo]
    print(f"base rate {a.rate:g} Hz, {a.seconds:g} s per configuration, spin {a.spin_us:g} us, "
          f"overrun policy skip; plant every tick, control every 4th\n")
    print(f"load average before: {load()} (other processes share the 2 cores)")
    print(f"{'mode':<12}{'fifo':<6}{TABLE_HEAD}{'cpu s':>8}")
    notes = []
    last = None
    for mode in a.modes.split(","):
        for fifo in fifos:
            r, y = one(mode, fifo, a.seconds, a.rate, a.spin_us, 200_000 if a.trace else 0)
            last = r
            for rep in r.reports():
                cpu = f"{rep.cpu_s:.2f}" if rep.cpu_s is not None else "-"
                print(f"{mode:<12}{'on' if fifo else 'off':<6}{table_row(rep)}{cpu:>8}")
            lag = y.lag_summary()
            notes.append(f"{mode}, fifo {'on' if fifo else 'off'}: status {r.status.value}, "
                         f"process cpu share {r.cpu_share:.3f} (of one core), "
                         f"lag of the plant state read by control (ticks: count) "
                         f"{lag.histogram if lag else '-'}")
            applied = [f"{n}: {'ok' if t.sched_fifo.ok else 'no'}"
                       for n, t in r.rt.threads.items()]
            notes.append(f"    SCHED_FIFO {', '.join(applied)}; mlockall "
                         f"{'ok' if r.rt.mlockall.ok else 'no'}; gc freeze "
                         f"{'ok' if r.rt.gc_freeze.ok else 'no'}")
    print()
    print("\n".join(notes))
    print(f"load average after: {load()}")
    if a.trace and last is not None and last.trace is not None:
        print(f"\ntrace of the last run: {last.trace.write_json(a.trace)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
