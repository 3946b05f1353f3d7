"""The rig's board set (spec §0, thesis Fig. 5.24): the simulated IP boards with the physical
joints' channels on device nodes, and the hybrid coupling that feeds each device's measured
motor angle into the simulated finger (docs/rig.md, "hybrid coupling").

`RigBoardSet` has the interface of `SimBoardSet` (`brahma.blocks.boards.BoardSet`): the
controller cannot tell which channels are simulated and which are served by a device node.
"""

from __future__ import annotations

from collections import deque
from typing import TYPE_CHECKING

import numpy as np

from brahma.blocks.sim_boards import SimBoardSet
from brahma.errors import ConfigError
from brahma.hil.defaults import ACTIVATE_TIMEOUT_S, STALE_AFTER, SYNC_TIMEOUT_S
from brahma.hil.device_board import DeviceDac, DeviceQuadrature
from brahma.io.dac import DacBoard
from brahma.io.driver import LifecycleState
from brahma.io.encoder import EncoderModel
from brahma.io.quadrature import QuadratureBoard
from brahma.wire.link import Link

ZERO_CODE = DacBoard.converter.zero_code

if TYPE_CHECKING:  # the plant's modules are heavy (scipy, Pinocchio): not for the node
    from brahma.blocks.plant_node import PlantNode, PlantNodeState


class RigBoardSet:
    """The target's boards: simulated IP220/IP-Quadrature for every joint (`SimBoardSet`), with
    the physical joints' DAC codes also sent to, and their counters read from, device nodes.

    `devices` maps joint index -> device channel (the DAC channel the `brahma device --channel`
    node drives from; by default the joint's own channel, index % 16). The DAC codes of a
    physical joint go to the device *and* to its simulated channel (the simulated motor carries
    the joint between two device readings, `HybridCoupling`). Free-running devices get each
    DAC image when it is written; lockstep devices one per plant step (`dac_volts`), each
    advancing one period with it, so a run as fast as possible is one synchronous loop over
    the processes. Outputs can be held at 0 V
    (`inhibit`, e.g. E-stop or watchdog): then every write is zeros, and `enforce` zeroes the
    pins at the next tick. Same interface as `SimBoardSet` otherwise.
    """

    def __init__(self, n_joints: int, encoder: EncoderModel, *, link: Link | None = None,
                 devices: dict[int, int] | None = None, device_mode: str = "free",
                 stale_after: int = STALE_AFTER, stale_after_s: float = 0.0,
                 activate_timeout_s: float = ACTIVATE_TIMEOUT_S,
                 sync_timeout_s: float = SYNC_TIMEOUT_S) -> None:
        self.sim = SimBoardSet(n_joints, encoder)
        self.n_joints = n_joints
        self.encoder = encoder
        devices = dict(devices or {})
        if devices and link is None:
            raise ConfigError("device channels need the rig link")
        bad = [j for j in devices if not 0 <= j < min(n_joints, DacBoard.n_channels)]
        if bad:
            raise ConfigError(f"physical joints {bad}: a device channel must be a joint of the "
                              f"first IP220 (index 0..{min(n_joints, 16) - 1})")
        if len(set(devices.values())) != len(devices):
            raise ConfigError(f"device channels {devices}: two joints on one device channel")
        self.physical = np.array(sorted(devices), dtype=np.int64)
        self.device_channels = np.array([devices[j] for j in self.physical], dtype=np.int64)
        self.device_dac: DeviceDac | None = None
        self.device_quads: dict[int, DeviceQuadrature] = {}  # counter board index -> board
        self._served: list[tuple[int, int, int]] = []  # (joint, quad board index, channel)
        if devices:
            self.device_dac = DeviceDac(link, "device-IP220")
            self.device_dac.configure()
            per = QuadratureBoard.n_channels
            boards: dict[int, dict[int, int]] = {}
            for j in self.physical.tolist():
                boards.setdefault(j // per, {})[j % per] = devices[j]
                self._served.append((j, j // per, j % per))
            for b, channels in boards.items():
                quad = DeviceQuadrature(link, self.device_dac, f"device-IP-Quadrature#{b}")
                quad.configure({"channels": channels, "mode": device_mode,
                                "stale_after": stale_after, "stale_after_s": stale_after_s,
                                "sync_timeout_s": sync_timeout_s,
                                "activate_timeout_s": activate_timeout_s})
                self.device_quads[b] = quad
        self.lockstep = device_mode == "lockstep"
        self._device_counts = np.zeros(len(self.physical), dtype=np.int64)
        self._counts = np.zeros(n_joints, dtype=np.int64)
        self._inhibit: set[str] = set()
        self._zeros = np.full(n_joints, ZERO_CODE, dtype=np.int64)

    # ---- description (the run log's metadata)
    @property
    def boards(self) -> list:
        extra = [] if self.device_dac is None else [self.device_dac, *self.device_quads.values()]
        return [*self.sim.boards, *extra]

    def slots(self) -> dict[str, str]:
        out = self.sim.slots()
        out.update({b.name: "link" for b in self.boards[len(self.sim.boards):]})
        return out

    def channel_map(self) -> dict[str, list[list]]:
        cmap = self.sim.channel_map()
        for (j, b, c), d in zip(self._served, self.device_channels.tolist(), strict=True):
            cmap["dac"][j] = [self.device_dac.name, d]
            cmap["encoder"][j] = [self.device_quads[b].name, c]
        return cmap

    # ---- lifecycle
    def activate_devices(self) -> None:
        """Activate the device boards: waits for a first sample of every device channel
        (raises `DeviceLinkError` naming the missing channels). Idempotent."""
        boards = [] if self.device_dac is None else [self.device_dac,
                                                      *self.device_quads.values()]
        for b in boards:
            if b.state is LifecycleState.CONFIGURED:
                b.activate()

    def silent_joints(self) -> list[int]:
        """Physical joints whose device has sent no sample yet."""
        return [j for j, b, c in self._served if self.device_quads[b].latest_sensors(c) is None]

    def bring_up(self) -> None:
        self.sim.bring_up()
        self.activate_devices()
        if len(self.physical):
            self.read_devices()

    def safe_state(self, reason: str | None = None) -> None:
        self.sim.safe_state(reason)
        for b in self.boards[len(self.sim.boards):]:
            if b.state is LifecycleState.ACTIVE:
                b.deactivate() if reason is None else b.fault(reason)

    def shut_down(self) -> None:
        self.sim.shut_down()
        for b in self.boards[len(self.sim.boards):]:
            if b.state is not LifecycleState.RELEASED:
                b.release()

    # ---- holding the outputs at 0 V
    @property
    def inhibited(self) -> frozenset[str]:
        return frozenset(self._inhibit)

    def inhibit(self, reason: str) -> None:
        """Hold every output at 0 V for `reason` (any thread; `enforce` applies it)."""
        self._inhibit.add(reason)

    def release(self, reason: str) -> None:
        """Drop one hold; the outputs follow the next write once no hold is left."""
        self._inhibit.discard(reason)

    def enforce(self) -> None:
        """Loop thread, every tick: zero the pins if a hold is on and they are not zero."""
        if self._inhibit and np.any(self.sim.dac_codes() != ZERO_CODE):
            self.write_codes(self._zeros)

    # ---- controller side
    def read_counts(self) -> np.ndarray:
        """Counter readings, one per joint; physical joints: the devices' last `read_devices`."""
        self._counts[:] = self.sim.read_counts()
        if len(self.physical):
            self._counts[self.physical] = self._device_counts
        return self._counts

    def write_codes(self, codes: np.ndarray) -> None:
        if self._inhibit:
            codes = self._zeros
        self.sim.write_codes(codes)
        if not self.lockstep:  # free-running devices take each new image as it is written
            self._send_devices()

    def _send_devices(self) -> None:
        if self.device_dac is not None and self.device_dac.state is LifecycleState.ACTIVE:
            self.device_dac.write_codes(self.sim.dac_codes()[self.physical],
                                        self.device_channels)

    def read_devices(self) -> np.ndarray:
        """Read every device counter once (call once per base tick: a read without a new
        sample counts towards the stale-stream limit, `DeviceQuadrature`); their counts, in
        `physical` order."""
        for i, (_, b, c) in enumerate(self._served):
            self._device_counts[i] = self.device_quads[b].read_counts(c)[0]
        return self._device_counts

    # ---- plant side
    def dac_volts(self) -> np.ndarray:
        """The pins as the plant samples them for its step. Lockstep devices get the same
        sample, one frame per step: each advances one period with it, in step with the plant."""
        if self.lockstep:
            self._send_devices()
        return self.sim.dac_volts()

    def dac_codes(self) -> np.ndarray:
        return self.sim.dac_codes()

    def set_motor_angles(self, angles: np.ndarray) -> None:
        self.sim.set_motor_angles(angles)


class HybridCoupling:
    """Boundary hook (every base tick, before the plant steps): the physical joints' motors in
    the simulated plant follow the devices' encoders (docs/rig.md, "hybrid coupling").

    Flexible coupling: the motor angle theta_m of each physical joint is set to the device's
    encoder angle and omega_m to its rate over the last `window` ticks; the coupling
    tau_c = Kc (theta_m/eta - theta_c) + Bc (omega_m/eta - theta_c') (Fig. 5.21) then moves the
    simulated finger, which keeps its dynamic coupling to the other joints. Rigid coupling: the
    joint angle and rate are set to theta_m / eta and omega_m / eta. Between two ticks the
    plant's own motor model, driven by the same DAC voltage, carries the state. One-way: the
    simulated finger's reaction does not reach the physical shaft (that needs a torque actuator
    on it); the device's own load model is what its motor carries."""

    def __init__(self, boards: RigBoardSet, plant: PlantNode, state: PlantNodeState,
                 base_period_s: float, window: int = 4) -> None:
        if not len(boards.physical):
            raise ConfigError("hybrid coupling: the board set has no device channels")
        self.boards, self.plant, self.state = boards, plant, state
        self.joints = boards.physical
        L = plant.model.layout
        eta = plant.model.drive.ratio
        if L.theta_m is not None:  # flexible: the motor states
            self._angle = np.arange(L.theta_m.start, L.theta_m.stop)[self.joints]
            self._rate = np.arange(L.omega_m.start, L.omega_m.stop)[self.joints]
            self._scale = 1.0
        else:  # rigid: the joint states, theta_c = theta_m / eta
            self._angle = np.arange(L.q.start, L.q.stop)[self.joints]
            self._rate = np.arange(L.v.start, L.v.stop)[self.joints]
            self._scale = 1.0 / eta
        self.rad_per_count = boards.encoder.rad_per_count  # motor shaft
        self.window = window
        self.dt = base_period_s
        self._history: deque[np.ndarray] = deque(maxlen=window + 1)
        self.last_angles = np.zeros(len(self.joints))  # device motor angles (rad)

    def __call__(self, tick: int) -> None:
        # every tick reads, late or not: catching up, the reads find no new sample and hold
        # the last one; the stale limit also counts wall time, so they do not end the run,
        # and a target that is late on every tick still finds a dead device
        theta = self.boards.read_devices() * self.rad_per_count
        h = self._history
        h.append(theta)
        rate = (theta - h[0]) / (self.dt * (len(h) - 1)) if len(h) > 1 else np.zeros_like(theta)
        x = self.state.x
        x[self._angle] = theta * self._scale
        x[self._rate] = rate * self._scale
        self.last_angles = theta


