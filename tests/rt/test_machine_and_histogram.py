"""The timing certificate's pieces: the latency histogram's bins, and the machine facts read
from /proc (load average, steal, memory) around a window."""

from __future__ import annotations

import numpy as np

from brahma.rt.machine import MachineWindow, cpu_times, proc_status, process_memory
from brahma.rt.stats import LATENCY_EDGES_S, TimingRecorder, latency_histogram


def test_each_latency_falls_in_its_bin_with_the_lower_edge_inclusive():
    us = 1000  # ns
    samples = [-5 * us, 0, 49 * us, 50 * us, 999 * us, 1000 * us, 7999 * us, 8000 * us,
               99_999 * us, 100_000 * us, 10**12]
    h = latency_histogram(np.array(samples))
    assert len(h) == len(LATENCY_EDGES_S) and sum(h) == len(samples)
    edges_us = [round(e * 1e6) for e in LATENCY_EDGES_S]
    expect = dict.fromkeys(edges_us, 0)
    for lo in (0, 0, 0, 50, 500, 1000, 4000, 8000, 32000, 100000, 100000):
        expect[lo] += 1
    assert dict(zip(edges_us, h, strict=True)) == expect
    assert latency_histogram(np.zeros(0, dtype=np.int64)) == (0,) * len(LATENCY_EDGES_S)


def test_a_task_summary_carries_the_histogram_of_its_kept_latencies():
    rec = TimingRecorder(capacity=4)
    for lat in (10_000, 60_000, 9_000_000, 20_000, 30_000, 40_000):
        rec.add(1000, lat)
    s = rec.latency_summary()
    assert s.count == 6 and sum(s.histogram) == 4  # over the kept (last 4) samples
    # the ring kept 30, 40, 9000, 20 us (10 and 60 were overwritten)
    assert s.histogram[0] == 3 and s.histogram[LATENCY_EDGES_S.index(8e-3)] == 1


def test_the_machine_window_reads_load_steal_and_memory():
    status = proc_status()
    assert status["VmRSS"] > 0 and "VmLck" in status
    mem = process_memory()
    assert mem["resident"] == status["VmRSS"] * 1024 and mem["peak_resident"] >= mem["resident"]
    steal, total = cpu_times()
    assert 0 <= steal <= total and total > 0
    window = MachineWindow.start()
    sum(range(200_000))  # a little CPU time passes
    facts = window.stop()
    assert facts["window_s"] > 0 and len(facts["load_avg_end"]) == 3
    assert facts["steal_pct"] is None or 0.0 <= facts["steal_pct"] <= 100.0
    assert proc_status(pid=2**31 - 1) == {} and process_memory(pid=2**31 - 1) == {}
