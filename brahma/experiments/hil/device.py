"""The "physical" motor of H2 and H4: a device node process on a free loopback port, reached
over the Zenoh link by the rig's board set, as the rig's target reaches its device nodes. The
node runs from its typed plan (`brahma.hil.plan.DevicePlan`, written to a temporary file) as
`python -m brahma.hil.nodes.device --plan FILE`, started by `brahma.hil.spawn.ChildProcess`,
as the rig launcher starts it.

    spec = DeviceSpec(mode="lockstep", period_s=0.001, load="inertia")
    with DeviceProcess(spec) as dev:
        boards = dev.board_set(n_joints=2, joint=1)    # a RigBoardSet: joint 1 on the device
        ...                                            # run a diagram or a Target with it
    dev.summary                         # the node's JSON summary (counters, loop timing, link)

`DeviceSpec.model()` builds the same device model in this process as the node does
(`brahma.hil.nodes.device.build_axes`: same unit draw, same load), for
`DeviceModel.differences()` and for offline replicas of a run.
"""

from __future__ import annotations

import sys
import tempfile
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from brahma.hil.defaults import BASE_PERIOD_S, OFFLINE_SYNC_TIMEOUT_S, TARGET_ID
from brahma.hil.device_board import COMMAND_TOPIC, sensors_topic
from brahma.hil.nodes.device import build_axes
from brahma.hil.plan import ChannelPlan, DevicePlan, TargetPlan
from brahma.hil.rig_boards import RigBoardSet
from brahma.hil.spawn import ChildProcess
from brahma.io.encoder import EncoderModel
from brahma.io.sim import bench_motor as dm
from brahma.model.params import HandModel
from brahma.rt import RtSettings
from brahma.rt.rtsetup import apply_thread, restore_thread
from brahma.wire.link import Link, free_local_port
from brahma.wire.schema import Command, CommandCode, SensorsIn

START_TIMEOUT_S = 30.0  # for the node's first sample, and for its end after STOP
IDLE_TIMEOUT_S = 30.0  # the node exits after this long without DAC frames or commands
LINK_PRIORITY = TargetPlan.link_priority  # SCHED_FIFO of the link's threads, as the rig's target
NODE_MODULE = "brahma.hil.nodes.device"
# the model does not depend on the node's endpoints; a plan needs one
_NO_ENDPOINT = "tcp/127.0.0.1:0"


@contextmanager
def link_threads_priority(priority: int | None) -> Iterator[None]:
    """The calling thread at SCHED_FIFO `priority` (None: as it is) while the link's threads
    are made, which inherit it: as the rig's target opens its link, so that a real-time
    executive's threads do not starve the receiving threads of the device's samples."""
    if priority is None:
        yield
        return
    _, restore = apply_thread(RtSettings.none(), priority)
    try:
        yield
    finally:
        restore_thread(restore)


@dataclass(frozen=True)
class DeviceSpec:
    """The device node options the experiments use (`DevicePlan`'s and `ChannelPlan`'s, with
    their defaults, see `brahma device --help`): one channel."""

    mode: str  # "free" (own clock) | "lockstep" (one period per DAC frame)
    period_s: float
    unit: str = DevicePlan.unit
    seed: int = ChannelPlan.seed
    load: str = DevicePlan.load
    finger: str = ChannelPlan.finger
    joint: str = ChannelPlan.joint
    load_inertia: float = DevicePlan.load_inertia
    node_id: int = 21
    channel: int = ChannelPlan.channel
    watchdog_s: float = DevicePlan.watchdog_s

    def plan(self, connect: str, rig: str, idle_timeout_s: float = IDLE_TIMEOUT_S
             ) -> DevicePlan:
        """The node's plan: connecting to `connect`, on `rig`'s key prefix."""
        return DevicePlan(
            node_id=self.node_id, connect=(connect,), rig=rig,
            channels=(ChannelPlan(self.channel, seed=self.seed, finger=self.finger,
                                  joint=self.joint),),
            mode=self.mode, period_s=self.period_s, unit=self.unit, load=self.load,
            load_inertia=self.load_inertia, watchdog_s=self.watchdog_s,
            idle_timeout_s=idle_timeout_s)

    def model(self, hand: HandModel) -> tuple[dm.DeviceModel, dm.DeviceState]:
        """The node's model and initial state (its noise seeded), built here as the node
        builds them."""
        models, states = build_axes(self.plan(_NO_ENDPOINT, DevicePlan.rig), hand)
        return models[0], states[0]


class DeviceProcess:
    """A device node process and this side's link (module docstring)."""

    def __init__(self, spec: DeviceSpec, sync_timeout_s: float = OFFLINE_SYNC_TIMEOUT_S,
                 stale_after: int = 500, record: int = 0,
                 link_priority: int | None = None) -> None:
        """`record` > 0 keeps up to that many of the node's samples (`samples`). For the board
        sets: `sync_timeout_s` (lockstep: how long a read waits for the reply to the last DAC
        frame) and `stale_after` (reads without a new sample before the stream counts as dead;
        default 500, so a node that the shared machine stalls for a while is not taken for
        dead). `link_priority`: SCHED_FIFO of the link's threads (`link_threads_priority`)."""
        self.spec = spec
        self.sync_timeout_s, self.stale_after = sync_timeout_s, stale_after
        self.link_priority = link_priority
        self.rig = f"hil-{uuid.uuid4().hex[:8]}"  # a rig of its own: no crosstalk
        port = free_local_port()
        with link_threads_priority(link_priority):
            self.link = Link.open(TARGET_ID, rig=self.rig,
                                  listen=[f"tcp/127.0.0.1:{port}"])
            self._record = (self.link.subscribe(sensors_topic(spec.channel), SensorsIn,
                                                queue_size=record) if record > 0 else None)
        self._dir = tempfile.TemporaryDirectory(prefix="brahma-device-")
        try:
            path = spec.plan(f"tcp/127.0.0.1:{port}", self.rig).write(
                Path(self._dir.name) / "device.plan.json")
            self.node = ChildProcess([sys.executable, "-m", NODE_MODULE, "--plan", str(path)],
                                     "device", role="device")
        except BaseException:
            self.link.close()
            self._dir.cleanup()
            raise
        self.proc = self.node.proc
        self.summary: dict[str, Any] | None = None
        self.stderr = ""
        self._closed = False

    def __enter__(self) -> DeviceProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def board_set(self, n_joints: int, joint: int, encoder: EncoderModel) -> RigBoardSet:
        """The rig's board set of `n_joints` channels with `joint` on this device (its channel,
        its mode), as `brahma.hil.nodes.target` builds it; activated by its `bring_up`."""
        free = self.spec.mode == "free"  # wall time counts too (`DeviceQuadrature`)
        with link_threads_priority(self.link_priority):  # its subscriptions' threads
            return RigBoardSet(n_joints, encoder, link=self.link,
                               devices={joint: self.spec.channel}, device_mode=self.spec.mode,
                               stale_after=self.stale_after,
                               stale_after_s=self.stale_after * BASE_PERIOD_S if free else 0.0,
                               activate_timeout_s=START_TIMEOUT_S,
                               sync_timeout_s=self.sync_timeout_s)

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
        """STOP the node and wait for it (then the staged stop, if it is still there), keep
        its summary (its last JSON message) and its stderr, close the link (a board set on it
        is shut down first, by its run). Idempotent."""
        if self._closed:
            return
        self._closed = True
        try:
            if self.node.returncode is None:
                try:
                    self.link.publish(COMMAND_TOPIC, Command(CommandCode.STOP), tick=0)
                except Exception:
                    pass  # the staged stop ends it
                else:
                    self.node.wait(START_TIMEOUT_S)
            self.node.stop()
        finally:
            self.link.close()
            self._dir.cleanup()
        self.summary = self.node.last_message
        self.stderr = self.node.stderr()

