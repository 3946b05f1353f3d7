"""The "physical" motor of H2 and H4: a `brahma device` process on a free loopback port, reached
through the DeviceDac / DeviceQuadrature boards over the Zenoh link, as the target reaches it.

    spec = DeviceSpec(mode="lockstep", period_s=0.004, load="inertia")
    with DeviceProcess(spec) as dev:
        dev.dac.write(u, 0); dev.quad.read_counts(0)
    dev.summary                         # the node's JSON summary (counters, loop timing, link)

`DeviceSpec.model()` builds the same device model in this process (same unit draw, same load),
for `DeviceModel.differences()` and for offline replicas of a run.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import uuid
from dataclasses import dataclass
from typing import Any

import numpy as np

from brahma.hil import device_model as dm
from brahma.hil.device_board import COMMAND_TOPIC, DeviceDac, DeviceQuadrature, sensors_topic
from brahma.model.params import HandModel
from brahma.wire.link import Link, free_local_port
from brahma.wire.schema import Command, CommandCode, SensorsIn

START_TIMEOUT_S = 30.0
TARGET_NODE_ID = 1


@dataclass(frozen=True)
class DeviceSpec:
    """The `brahma device` options the experiments use (see `brahma device --help`)."""

    mode: str  # "free" (own clock) | "lockstep" (one period per DAC frame)
    period_s: float
    unit: str = "bench-1"
    seed: int = 0
    load: str = "finger"
    finger: str = "IV"
    joint: str = "theta5"
    load_inertia: float = 1e-5
    node_id: int = 21
    channel: int = 0
    watchdog_s: float = 0.1

    def args(self) -> list[str]:
        return ["--node-id", str(self.node_id), "--channel", str(self.channel), "--mode",
                self.mode, "--period-s", repr(self.period_s), "--unit", self.unit, "--seed",
                str(self.seed), "--load", self.load, "--finger", self.finger, "--joint",
                self.joint, "--load-inertia", repr(self.load_inertia), "--watchdog-s",
                repr(self.watchdog_s)]

    def model(self, hand: HandModel) -> tuple[dm.DeviceModel, np.random.SeedSequence]:
        """The node's model and noise seed, built here as the node builds them."""
        return dm.build_named(self.unit, seed=self.seed, load=self.load, finger=self.finger,
                              joint=self.joint, load_inertia=self.load_inertia, hand=hand)


class DeviceProcess:
    """A device node process and this side's link and boards (activated on enter)."""

    def __init__(self, spec: DeviceSpec, sync_timeout_s: float = 1.0,
                 stale_after: int = 500, record: int = 0) -> None:
        """`record` > 0 keeps up to that many of the node's samples (`samples`). `stale_after`:
        reads without a new sample before the stream counts as dead (default 500: 2 s of 4 ms
        reads, so a node that the shared machine stalls for a while is not taken for dead)."""
        self.spec = spec
        self.rig = f"hil-{uuid.uuid4().hex[:8]}"  # a rig of its own: no crosstalk
        port = free_local_port()
        self.link = Link.open(TARGET_NODE_ID, rig=self.rig, listen=[f"tcp/127.0.0.1:{port}"])
        self._stderr = tempfile.TemporaryFile(mode="w+")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "brahma.host.cli", "device", *spec.args(), "--connect",
             f"tcp/127.0.0.1:{port}", "--rig", self.rig, "--idle-timeout-s", "30"],
            stdout=subprocess.PIPE, stderr=self._stderr, text=True)
        self._record = (self.link.subscribe(sensors_topic(spec.channel), SensorsIn,
                                            queue_size=record) if record > 0 else None)
        self.dac = DeviceDac(self.link)
        self.quad = DeviceQuadrature(self.link, self.dac)
        self.dac.configure()
        self.quad.configure({"mode": spec.mode, "sync_timeout_s": sync_timeout_s,
                             "stale_after": stale_after, "activate_timeout_s": START_TIMEOUT_S})
        self.summary: dict[str, Any] | None = None

    def __enter__(self) -> DeviceProcess:
        try:
            self.dac.activate()
            self.quad.activate()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def samples(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The recorded samples so far (drained): the node's send stamps (ns, link clock), its
        ticks and its absolute encoder counts, in arrival order."""
        if self._record is None:
            raise RuntimeError("DeviceProcess(record=...) was not asked to record")
        msgs = self._record.drain()
        return (np.array([m.stamp_ns for m in msgs], dtype=np.int64),
                np.array([m.tick for m in msgs], dtype=np.int64),
                np.array([m.body.counts[0] for m in msgs], dtype=np.int64))

    def close(self) -> None:
        """STOP the node, keep its summary, release the boards and the link."""
        out = None
        if self.proc.poll() is None:
            try:
                self.link.publish(COMMAND_TOPIC, Command(CommandCode.STOP), tick=0)
                out, _ = self.proc.communicate(timeout=START_TIMEOUT_S)
            except Exception:
                self.proc.kill()
                self.proc.communicate()
        else:
            out = self.proc.stdout.read() if self.proc.stdout else None
        for board in (self.quad, self.dac):
            board.release()
        self.link.close()
        if out:
            self.summary = json.loads(out.strip().splitlines()[-1])
        self._stderr.seek(0)
        self.stderr = self._stderr.read()
        self._stderr.close()
