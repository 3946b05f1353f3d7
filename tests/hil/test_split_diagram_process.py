"""One diagram split across two real processes over the link (Zenoh on loopback): each runs
its node's part (`helpers.split_node`). In lockstep the two halves give the one-process run's
samples exactly; at 1 kHz in real time each reads the newest sample and its lag is recorded.
Waits have deadlines; nothing is asserted about time."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import helpers_env
from helpers.split_diagram import TAPS, example_builder

from brahma.blocks.runner import run_diagram
from brahma.rt import ExecutiveConfig, RtSettings
from brahma.wire.link import free_local_port

ROOT = Path(__file__).resolve().parents[2]
TICKS = 400


def run_split(tmp_path: Path, *extra: str) -> dict[str, dict]:
    rig = f"split{os.getpid()}"
    ports = {"a": free_local_port(), "b": free_local_port()}
    procs = {}
    for node, other in (("a", "b"), ("b", "a")):
        procs[node] = subprocess.Popen(
            [sys.executable, "-m", "helpers.split_node", "--node", node, "--rig", rig,
             "--listen", f"tcp/127.0.0.1:{ports[node]}",
             "--connect", f"tcp/127.0.0.1:{ports[other]}", "--ticks", str(TICKS),
             "--out", str(tmp_path / f"{node}.npz"), *extra],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
            env=helpers_env())
    try:
        errs = {node: p.communicate(timeout=120)[1] for node, p in procs.items()}
        for node, p in procs.items():
            assert p.returncode == 0, (f"node {node} exited {p.returncode}: "
                                       + "; ".join(f"{n}: {e[-1500:]}" for n, e in errs.items()))
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
    return {node: dict(np.load(tmp_path / f"{node}.npz")) for node in procs}


def test_a_diagram_split_over_two_processes_in_lockstep_equals_the_one_process_run(tmp_path):
    out = run_split(tmp_path)
    whole = example_builder().build()  # on the same executive, so t is computed alike
    run_diagram(whole, ExecutiveConfig(base_rate_hz=1000.0, realtime=False,
                                       rt=RtSettings.none()), TICKS)
    got = out["a"] | out["b"]
    for name in TAPS:
        ref = whole.taps[name].read_since(0)
        assert np.array_equal(got[f"{name}.ticks"], ref.ticks), name
        assert np.array_equal(got[f"{name}.values"], ref.values), name  # bit for bit
    lags_a = json.loads(str(out["a"]["lags"]))
    assert {int(k) for k in lags_a["edge/lp/y -> gain.u"]} == {1, 2, 3, 4}  # as in one process


@pytest.mark.timeout(180)
def test_a_split_diagram_in_real_time_reads_the_newest_sample_and_records_its_lag(tmp_path):
    out = run_split(tmp_path, "--realtime")
    b = out["b"]
    steps = b["echo.ticks"]
    assert steps.size > 0 and np.all(steps % 4 == 0)  # (a late machine skips activations)
    lags = json.loads(str(b["lags"]))
    for dst in ("lp.u", "echo.u"):  # every slow step read the edge
        assert sum(lags[f"edge/src/y -> {dst}"].values()) == steps.size
    # what b read is a sample a sent: its second signal names the source tick s, the first is
    # the source's value at s, bit for bit; and each read is no older than the one before
    stamps = np.rint(b["echo.values"][:, 1]).astype(int)
    received = stamps[stamps > 0]
    assert received.size > 0, "b never received a sample"
    src = example_builder().block("src").f
    for s, v in zip(stamps, b["echo.values"], strict=True):
        if s > 0:
            assert np.array_equal(v, src(s * (1_000_000 * 1e-9))), s  # t as the loop has it
    assert np.all(np.diff(received) >= 0)
    assert out["a"]["gain.ticks"].size > 0
