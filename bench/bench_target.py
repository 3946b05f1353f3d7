"""Per-task execution time, overruns and CPU share of the default target (`brahma target`).

The default scenario (fingers III, IV, V; flexible coupling; imex_midpoint plant at 1 kHz; servo
at 250 Hz behind the simulated IP220/IP-Quadrature boards; MCAP log of every tap) runs in-process
for --seconds per configuration, with the real-time settings requested (SCHED_FIFO 80,
mlockall, gc freeze). Rows: one per task (and the synchronous tick); then the CPU share, the
skipped ticks and, per read, the tick of the plant state behind the counts the controller got
minus its own tick (0 in synchronous mode unless ticks were skipped).

    .venv/bin/python bench/bench_target.py --seconds 10

The 60 s acceptance run, `brahma target --duration 60 --log /tmp/run.mcap --trace
/tmp/trace.json`, ran on the 2-core shared VM while other sessions' work ran (load average 4.3
before, 3.8 after). Its printed summary is `ACCEPTANCE_RUN_60S` below (the bench prints it
too): 516 of 60 000 ticks (0.86 %) skipped after overruns, each stepped late by the plant so
its taps hold every tick; the controller missed 90 of 15 000 samples; plant step 268 us mean /
570 us p99; tick wake-up latency p99 0.16 ms, p99.9 0.57 ms, max 9.5 ms; CPU share 0.63; every
requested real-time setting took effect; the log (28 MB) kept all 329 462 samples.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from brahma.hil.scenario import Scenario
from brahma.hil.target import Target, TargetOptions, TargetResult
from brahma.rt.result import TABLE_HEAD, table_row

ACCEPTANCE_RUN_60S = """\
brahma target: completed after 60000 ticks (60.000 s simulated, wall 60.041 s); synchronous, real time; plant 1000 Hz (imex_midpoint, 1 substep(s)), controller 250 Hz
task       div    runs   ovr  skip    exec min/mean/p99/max (us)    latency p50/p99/p99.9/max (us)
controller   4   14910     9    90      105.5/182.1/309.5/1605.5           8.3/214.1/1595.0/7915.7
plant        1   59484   268   516     142.2/267.7/570.1/13011.9          9.5/351.4/1570.9/25188.5
<tick>       1   59484   271   516     161.2/332.6/770.1/25790.1            0.0/157.3/572.4/9463.0
status completed, 60000 ticks, wall 60.041 s, cpu share 0.630
mlockall: ok (VmLck 810384 kB)
gc freeze/disable: ok (134612 objects frozen, collector disabled)
[executive] SCHED_FIFO: ok (read back policy 1, priority 80); affinity: off (not requested); timer slack: ok (read back 0 ns)
[log writer, log pump threads] SCHED_FIFO: ok (read back policy 1, priority 1)
plant ticks stepped late, after the executive skipped them: 516 (in the boundary hook: their time counts in <tick>)
state behind the counts the controller read, its tick minus the controller's (0: its own tick, 1: the plant had stepped first, < 0: the plant was behind; ticks: reads): {0: 14910}
tracking at the end: max |ref - measured| 0.000156 rad, max |ref - joint| 0.0223 rad (max |ref| 1 rad)
log /tmp/run.mcap: 329462 samples, 0 lost (overwritten in a tap), 0 dropped (writer behind), 0 parameter changes after the initial values
trace /tmp/trace.json (steps dropped from the ring: {'controller': 4910, 'plant': 49484})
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
        total = plant.activations + plant.skipped
        offsets = r.offsets()
        cpu = ", ".join(f"{t.name} {t.cpu_s:.2f} s" for t in r.run.reports()
                        if t.cpu_s is not None)
        print(f"{mode}, {integ}: status {r.run.status.value}, cpu share "
              f"{r.run.cpu_share:.3f}{' (threads: ' + cpu + ')' if cpu else ''}; plant ticks "
              f"skipped {plant.skipped}/{total} ({100 * plant.skipped / max(1, total):.2f} %); "
              f"log {r.log_samples} samples, {r.log_lost} lost, {r.log_dropped} dropped; "
              f"state offset of the counts read (ticks: reads) {offsets}")
    rt = results[0][2].run.rt
    print("real-time settings (synchronous run): " + "; ".join(rt.lines()))
    print("\nrecorded 60 s acceptance run of `brahma target` (module docstring):")
    print(ACCEPTANCE_RUN_60S, end="")


if __name__ == "__main__":
    main()
