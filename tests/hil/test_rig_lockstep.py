"""Classical HIL with the controller node in its own process, in lockstep (as fast as
possible, each controller tick waiting for its command): the run is the in-process target's,
sample for sample. That checks the whole path: counts out over the link, the node's ServoNode
with the parameters the target sent, the codes back onto the IP220 pins at the same tick."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest

from brahma.hil.nodes.target import RigTarget
from brahma.hil.plan import TargetPlan
from brahma.hil.rig import load_rig
from brahma.hil.scenario import scenario_for
from brahma.hil.spawn import ChildProcess
from brahma.hil.target import Target, TargetOptions
from brahma.logs import read_log
from brahma.rt import RtSettings
from brahma.wire.link import free_local_port

DURATION_S = 1.2


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("lockstep")
    rig = load_rig("classical")
    local = Target(scenario_for(rig), TargetOptions(realtime=False, rt=RtSettings.none(),
                                                    log_path=d / "local.mcap"))
    local_result = local.run(DURATION_S)
    port = free_local_port()
    node = ChildProcess(  # `brahma controller`; killed at the end if it is still there
        [sys.executable, "-m", "brahma.host.node_command", "controller", "--rig", "classical",
         "--connect", f"tcp/127.0.0.1:{port}", "--no-rt", "--log", str(d / "node.mcap")],
        "controller", stop_signals=())
    try:
        rt = RigTarget(TargetPlan(
            rig="classical", listen=f"tcp/127.0.0.1:{port}", token="t", ready_timeout_s=30,
            duration_s=DURATION_S, realtime=False, rt=False, log=d / "remote.mcap"), rig=rig)
        try:
            rt.connect()
            rt.start(DURATION_S)
            remote_result = rt.wait(60)
            summary = rt.summary()
        finally:
            rt.close()
        node.wait(30)
    finally:
        code = node.stop()
    return local_result, remote_result, summary, d, code, node.output(), node.stderr()


def test_lockstep_run_equals_the_in_process_run(runs):
    local_result, remote_result, summary, d, _code, _out, err = runs
    assert local_result.ok and remote_result.ok, (summary, err[-2000:])
    assert summary["link"]["remote"]["counts"]["sync_timeouts"] == 0
    a, b = read_log(d / "local.mcap").signals, read_log(d / "remote.mcap").signals
    for name in ("joint_angle", "motor_angle", "voltage", "dac_code", "counts", "error"):
        assert np.array_equal(a[name].ticks, b[name].ticks), name
        assert np.array_equal(a[name].values, b[name].values), name
    # the loop did something: the steps of Eq. 4.17 were followed
    assert np.abs(a["voltage"].values).max() > 1.0
    assert np.abs(b["joint_angle"].values[-1] - b["reference"].values[-1]).max() < 0.1


def test_the_node_saw_every_frame_and_stopped_on_command(runs):
    *_, d, code, out, err = runs
    assert code == 0, err[-2000:]
    lines = [json.loads(line) for line in out.splitlines() if line.startswith("{")]
    assert lines[0]["ready"] is True
    summary = lines[-1]
    frames = round(DURATION_S * 250)
    assert summary["counts"]["frames"] == summary["counts"]["commands"] == frames
    assert summary["counts"]["missed_frames"] == 0 and summary["exit_reason"] == "STOP command"
    assert summary["target_to_controller"]["lost"] == 0
    node = read_log(d / "node.mcap")
    local = read_log(d / "local.mcap").signals
    # the node's own view is the in-process servo's (whose log ends with the safe state)
    steps = local["dac_code"].ticks < round(DURATION_S * 1000)
    assert np.array_equal(node.signals["dac_code"].ticks, local["dac_code"].ticks[steps])
    assert np.array_equal(node.signals["dac_code"].values, local["dac_code"].values[steps])
    initial = {p.name for p in node.params if p.version == 1 and p.tick == 0}
    assert {"K", "reference.kind", "reference.amplitude", "output.enable"} <= initial
