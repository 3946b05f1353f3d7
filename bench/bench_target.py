"""Per-task execution time, overruns and CPU share of the default target (`brahma target`).

The default scenario (fingers III, IV, V; flexible coupling; imex_midpoint plant at 1 kHz; servo
at 250 Hz behind the simulated IP220/IP-Quadrature boards; MCAP log of every tap) runs in-process
for --seconds per configuration, with the real-time settings requested (SCHED_FIFO 80,
mlockall, gc freeze; late ticks caught up). Rows: one per task (and the synchronous tick);
then the CPU share, the overruns, wall over simulated time (1.0: kept up with the clock) and,
per read, the tick of the plant state behind the counts the controller got minus its own tick
(always 0 in synchronous mode; 0 or 1 in multi-task mode, whichever thread ran first).

    .venv/bin/python bench/bench_target.py --seconds 10

The 60 s acceptance run, `brahma target --duration 60 --log /tmp/run.mcap --trace
/tmp/trace.json`, ran on the 2-core shared VM while other sessions' work ran (load average 2.4
before, 4.4 after). Its printed summary is `ACCEPTANCE_RUN_60S` below (the bench prints it
too): all 60 000 ticks ran (wall 60.04 s); 1214 ticks (2.0 %) ended past their deadline and
the ticks after them ran late, back to back (the latency columns count that lateness: p99
1.9 ms, p99.9 10 ms, max 18 ms, from stalls of the VM); plant step 264 us mean / 672 us p99,
controller step 187 / 398 us; CPU share 0.62; every requested real-time setting took effect;
the controller always read the plant state of its own tick; the log (28 MB) kept all 330 002
samples. An earlier 60 s run under the skip policy (an earlier version, whose plant stepped
the skipped ticks in a boundary hook; load 4.3) skipped 516 ticks (0.86 %), with a tick
latency of p99 0.16 ms, p99.9 0.57 ms: skipping keeps the latency short, catching up keeps
every tick.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from brahma.hil.scenario import Scenario
from brahma.hil.target import Target, TargetOptions, TargetResult
from brahma.rt.result import TABLE_HEAD, table_row

ACCEPTANCE_RUN_60S = """\
brahma target: completed after 60000 ticks (60.000 s simulated, wall 60.037 s); synchronous, real time; plant 1000 Hz (imex_midpoint, 1 substep(s)), controller 250 Hz
task       div    runs   ovr  skip    exec min/mean/p99/max (us)    latency p50/p99/p99.9/max (us)
controller   4   15000    84     0       79.4/186.8/397.7/9105.7        7.0/1996.1/10176.9/17592.0
plant        1   60000  1195     0     134.4/263.8/672.2/14551.1         7.9/1984.3/9973.8/18170.0
<tick>       1   60000  1214     0     138.7/324.8/834.0/14566.3         0.0/1914.7/9970.4/17552.8
status completed, 60000 ticks, wall 60.037 s, cpu share 0.623
mlockall: ok (VmLck 810376 kB)
gc freeze/disable: ok (134607 objects frozen, collector disabled)
[executive] SCHED_FIFO: ok (read back policy 1, priority 80); affinity: off (not requested); timer slack: ok (read back 0 ns)
[log writer, log pump threads] SCHED_FIFO: ok (read back policy 1, priority 1)
state behind the counts the controller read, its tick minus the controller's (0: its own tick, 1: the plant had stepped first, < 0: the plant was behind; ticks: reads): {0: 15000}
tracking at the end: max |ref - measured| 0.000156 rad, max |ref - joint| 0.0223 rad (max |ref| 1 rad)
log /tmp/run.mcap: 330002 samples, 0 lost (overwritten in a tap), 0 dropped (writer behind), 0 parameter changes after the initial values
trace /tmp/trace.json (steps dropped from the ring: {'controller': 5000, 'plant': 50000})
"""  # noqa: E501

CONFIGS = (("synchronous", "imex_midpoint"), ("multitask", "imex_midpoint"),
           ("synchronous", "rk4"))


def run_one(mode: str, integrator: str, seconds: float, log_dir: Path | None) -> TargetResult:
    log = None if log_dir is None else log_dir / f"{mode}-{integrator}.mcap"
    target = Target(Scenario(integrator=integrator),
                    TargetOptions(mode=mode, log_path=log, status_every_s=0))
    return target.run(duration_s=seconds)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=5.0, help="run length per configuration")
    ap.add_argument("--no-log", action="store_true", help="run without the MCAP log")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        results = [(mode, integ, run_one(mode, integ, args.seconds,
                                         None if args.no_log else Path(tmp)))
                   for mode, integ in CONFIGS]
    print(f"{'mode':<12}{'plant':<18}{TABLE_HEAD}")
    for mode, integ, r in results:
        label = f"{integ} x{r.substeps}"
        for rep in r.run.reports():
            print(f"{mode:<12}{label:<18}{table_row(rep)}")
    print()
    for mode, integ, r in results:
        plant = r.run.tasks["plant"]
        sim = r.run.ticks * r.run.base_period_s
        offsets = r.offsets()
        cpu = ", ".join(f"{t.name} {t.cpu_s:.2f} s" for t in r.run.reports()
                        if t.cpu_s is not None)
        print(f"{mode}, {integ}: status {r.run.status.value}, cpu share "
              f"{r.run.cpu_share:.3f}{' (threads: ' + cpu + ')' if cpu else ''}; plant "
              f"overruns {plant.overruns}/{plant.activations} "
              f"({100 * plant.overruns / max(1, plant.activations):.2f} %, at most "
              f"{plant.max_consecutive_overruns} in a row), wall/simulated time "
              f"{r.run.wall_s / sim:.3f}; log {r.log_samples} samples, {r.log_lost} lost, "
              f"{r.log_dropped} dropped; state offset of the counts read (ticks: reads) "
              f"{offsets}")
    rt = results[0][2].run.rt
    print("real-time settings (synchronous run): " + "; ".join(rt.lines()))
    print("\nrecorded 60 s acceptance run of `brahma target` (module docstring):")
    print(ACCEPTANCE_RUN_60S, end="")


if __name__ == "__main__":
    main()
