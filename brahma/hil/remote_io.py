"""The target's side of a rig's remote nodes (spec §0, §6; thesis Fig. 5.1, 5.2, 5.24).

Classical HIL (H3): the controller runs on a controller node ("control hardware",
`brahma.hil.controller_node`). `RemoteController` takes the place of the target's local
controller task: at every controller tick it publishes the IP-Quadrature readings, and at every
base tick it latches the newest DAC codes received onto the simulated IP220 pins, so the node
on the other side sees exactly what the Industry Pack boards carry.

Hybrid HIL (H4): `RigBoardSet` is the target's board set with the physical joints' channels on
device nodes (`brahma.hil.device_board`: the same driver interface), and `HybridCoupling` feeds
each device's measured motor angle into the simulated finger (docs/rig.md, "hybrid coupling").

Protocol with the controller node (keys `brahma/<rig>/<topic>`, bodies of `brahma.hil.schema`):
    SENSORS_TOPIC  "ctl/sensors"   target -> controller  SensorsIn(counts of the m channels);
                                   tick k: the base tick whose plant state the counts show
    COMMANDS_TOPIC "ctl/dac"       controller -> target  DacOut(m codes); tick: the tick k of the
                                   sensor frame it answers
    PARAMS_TOPIC   "ctl/param"     target -> controller  ParamWrite of every change of the
                                   controller's parameters; tick: the tick it took effect at
    ACKS_TOPIC     "ctl/ack"       controller -> target  ParamAck per ParamWrite
    STATUS_TOPIC   "ctl/status"    controller -> target  Status (code `ControllerCode`); the
                                   LINK_REPORT text is the node's receive statistics as JSON
    HEARTBEAT_TOPIC "ctl/heartbeat"
    COMMAND_TOPIC  "command"       START / STOP / RESET / ESTOP (shared with the devices)
    TARGET_STATUS_TOPIC "target/status"  target -> anyone: Status of each watchdog event
                                   (`WatchdogCode`; tick: the tick it happened at)

Watchdog (`CommandWatchdog`, rule in docs/rig.md): with W = rig.watchdog_periods and D the
controller divisor, the outputs go to 0 V at the W D-th on-time base tick after the tick a the
newest command was applied at: at a + W D, W controller periods after the last command took
effect, unless the target itself ran late in between (those ticks are not the controller's).
"""

from __future__ import annotations

import enum
import json
import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from brahma.errors import BrahmaError, ConfigError
from brahma.hil.boards import SimBoardSet
from brahma.hil.device_board import (
    COMMAND_TOPIC,
    DeviceDac,
    DeviceQuadrature,
)
from brahma.hil.link import Link
from brahma.hil.linkstats import LatencyRecorder
from brahma.hil.rig import Rig
from brahma.hil.scenario import Scenario, reference_value
from brahma.hil.schema import (
    Command,
    CommandCode,
    DacOut,
    NodeState,
    ParamAck,
    ParamWrite,
    SensorsIn,
    Severity,
    Status,
)
from brahma.io.counter import CountsUnwrapper
from brahma.io.dac import DacBoard
from brahma.io.driver import LifecycleState
from brahma.io.encoder import EncoderModel
from brahma.io.quadrature import QuadratureBoard
from brahma.rt.params import ParamServer, ParamSnapshot
from brahma.rt.taps import Tap, TapSet
from brahma.rt.timing import now_ns

SENSORS_TOPIC = "ctl/sensors"
COMMANDS_TOPIC = "ctl/dac"
PARAMS_TOPIC = "ctl/param"
ACKS_TOPIC = "ctl/ack"
STATUS_TOPIC = "ctl/status"
HEARTBEAT_TOPIC = "ctl/heartbeat"
TARGET_STATUS_TOPIC = "target/status"  # the target's own reports (watchdog), for any host
POLICIES = ("stop", "degrade")
REMOTE_TAPS = ("command_tick", "safe_hold")
REMOTE_TAP_UNITS = {"command_tick": "tick", "safe_hold": "flag"}
REMOTE_TAP_DOC = {
    "command_tick": "tick of the sensor frame whose command is on the DAC pins (-1: none yet)",
    "safe_hold": "1 while the outputs are held at 0 V (watchdog or E-stop), else 0",
}
ZERO_CODE = DacBoard.converter.zero_code

if TYPE_CHECKING:  # the plant's modules are heavy (scipy, Pinocchio): not for the node
    from brahma.hil.plant_node import PlantNode, PlantNodeState


class ControllerCode(enum.IntEnum):
    """Status codes of a controller node."""

    STARTED = 1
    LINK_REPORT = 2  # text: JSON of the node's receive statistics (target -> controller)
    TARGET_LOST = 3  # no sensor frame for the node's timeout: it sent 0 V and stops
    ESTOP = 4
    RESET = 5
    STEP_FAULT = 6  # a sensor frame could not be processed (text says why); 0 V sent
    STOPPED = 7


class WatchdogCode(enum.IntEnum):
    """Status codes of the target's watchdog (on TARGET_STATUS_TOPIC)."""

    TRIP = 1  # outputs at 0 V: no command for W controller periods
    RESUME = 2  # commands again (degrade policy): the outputs follow them
    NO_FIRST_COMMAND = 3  # no command at all within the start allowance
    LAG = 4  # outputs at 0 V: the target runs more than the max lag behind real time
    LAG_END = 5  # caught up (degrade policy): the outputs follow the commands again


class WatchdogTripError(BrahmaError):
    """The controller node's commands stopped: the outputs are at 0 V and the run ends."""


class RealtimeLostError(WatchdogTripError):
    """The target fell more than the max lag behind real time: 0 V and the run ends."""


def scenario_for(rig: Rig, **choices: Any) -> Scenario:
    """The target's scenario for `rig` (fingers, coupling, rates; other choices by keyword)."""
    return Scenario(fingers=",".join(rig.fingers), coupling=rig.coupling,
                    base_rate_hz=float(rig.base_hz), controller_divisor=rig.controller_divisor,
                    **choices)


def reference_of(snap: ParamSnapshot, t: float) -> np.ndarray:
    """theta_ref(t) from the reference.* parameters (`brahma.hil.target_params`)."""
    return reference_value(snap["reference.kind"], snap["reference.amplitude"], t,
                           t0=snap["reference.t0"], period=snap["reference.period"],
                           duty=snap["reference.duty"], omega=snap["reference.omega"])


# ----------------------------------------------------------------------------- watchdog

@dataclass
class WatchdogEvent:
    kind: str  # "trip" | "resume" | "no_first_command"
    tick: int  # base tick it happened at
    applied_tick: int  # tick the newest command was applied at before it (-1: none)
    command_tick: int  # that command's own tick (-1: none)
    late_ticks: int = 0  # ticks since then that ran late (catch-up) and were not counted

    def as_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "tick": self.tick, "applied_tick": self.applied_tick,
                "command_tick": self.command_tick, "late_ticks": self.late_ticks}


class CommandWatchdog:
    """The target's command watchdog (docs/rig.md). `fed(tick, command_tick)` at each command
    applied; `check(tick, late)` at every base tick returns the event of that tick (a trip, or
    the start timeout) or None. It trips at the W*D-th tick after the newest command's that ran
    on time: a tick run late (the executive catching up after an overrun, faster than real time)
    is not counted, since no command could have arrived for it; with no late tick between, that
    is the tick applied_tick + W*D. A target that stays late cannot put it off for ever: it
    also trips once `hard_limit_s` of real time (default 4 W D base periods) passed since the
    command was applied. After a trip only `fed` re-arms it (the degrade policy)."""

    def __init__(self, periods: int, divisor: int, first_command_ticks: int,
                 base_period_s: float = 1e-3, hard_limit_s: float | None = None) -> None:
        if periods < 1 or divisor < 1 or first_command_ticks < 1:
            raise ConfigError(f"watchdog: periods, divisor and first_command_ticks must be "
                              f">= 1, got {periods}, {divisor}, {first_command_ticks}")
        self.limit_ticks = periods * divisor
        self.first_command_ticks = first_command_ticks
        limit_s = 4 * self.limit_ticks * base_period_s if hard_limit_s is None else hard_limit_s
        self.hard_limit_ns = limit_s * 1e9
        self._applied_ns = 0
        self.applied_tick = -1
        self.command_tick = -1
        self.tripped = False
        self.events: list[WatchdogEvent] = []
        self._counted = 0  # on-time ticks since the newest command was applied
        self._late = 0  # late ticks since then
        self._last = -1  # the last tick checked

    def fed(self, tick: int, command_tick: int, now_ns: int = 0) -> WatchdogEvent | None:
        """A command (of `command_tick`) was applied at `tick` (at clock `now_ns`); a "resume"
        event after a trip."""
        event = None
        if self.tripped:
            self.tripped = False
            event = WatchdogEvent("resume", tick, self.applied_tick, self.command_tick,
                                  self._late)
            self.events.append(event)
        self.applied_tick, self.command_tick = tick, command_tick
        self._applied_ns = now_ns
        self._counted = self._late = 0
        return event

    def check(self, tick: int, late: bool = False, now_ns: int = 0) -> WatchdogEvent | None:
        """`late`: this tick runs late; the ticks since the previous check count with it (ticks
        the executive skipped have passed in real time). `now_ns`: the clock of `fed`'s."""
        gap = tick - max(self._last, self.applied_tick)
        self._last = max(self._last, tick)
        if self.tripped:
            return None
        if self.applied_tick < 0:
            if tick < self.first_command_ticks:
                return None
            kind = "no_first_command"
        else:
            if gap > 0:
                if late:
                    self._late += gap
                else:
                    self._counted += gap
            if (self._counted < self.limit_ticks
                    and now_ns - self._applied_ns < self.hard_limit_ns):
                return None
            kind = "trip"
        self.tripped = True
        event = WatchdogEvent(kind, tick, self.applied_tick, self.command_tick, self._late)
        self.events.append(event)
        return event


class TickLateness:
    """Whether a base tick runs late: more than one base period after its release (the
    executive catching up after an overrun, running ticks faster than real time). Releases are
    estimated as origin + tick P with origin = min(now - tick P) over the run, never after the
    true one. Not real time (`realtime` False: as fast as possible, or slower, in lockstep
    with other nodes) no tick is late. One answer per tick (cached), so the hooks that ask
    agree."""

    def __init__(self, base_period_s: float, realtime: bool = True) -> None:
        self.period_ns = round(base_period_s * 1e9)
        self.realtime = realtime
        self._origin: int | None = None
        self._tick, self._late = -1, False
        self.lag_ns = 0  # how far the last tick asked about ran behind its release
        self.late_ticks = 0

    def __call__(self, tick: int) -> bool:
        if tick == self._tick or not self.realtime:
            return self._late
        origin = now_ns() - tick * self.period_ns
        if self._origin is None or origin < self._origin:
            self._origin = origin
        self.lag_ns = origin - self._origin
        self._tick, self._late = tick, self.lag_ns > self.period_ns
        self.late_ticks += self._late
        return self._late


class LagGuard:
    """Real time lost: the target running more than `max_lag_s` behind its schedule.

    Catching up after an overrun, the executive runs ticks faster than real time while the
    controller node answers in real time, so each command acts on more plant ticks than the
    design assumed: a sustained lag is a longer loop delay, and the loop can go unstable (the
    prototyping rig on two overloaded cores did, at lags of 140 to 250 ms). Past `max_lag_s`
    the outputs go to 0 V ("lag" event); with the degrade policy they follow the commands again
    once the lag is back under half of it ("lag_end"). `max_lag_s` 0: no guard."""

    def __init__(self, max_lag_s: float) -> None:
        if not (math.isfinite(max_lag_s) and max_lag_s >= 0):
            raise ConfigError(f"max lag: expected a number of seconds >= 0, got {max_lag_s!r}")
        self.max_lag_ns = round(max_lag_s * 1e9)
        self.lost = False
        self.max_seen_ns = 0

    def check(self, lag_ns: int) -> str | None:
        """The event of this tick, "lag" or "lag_end", or None."""
        self.max_seen_ns = max(self.max_seen_ns, lag_ns)
        if self.max_lag_ns == 0:
            return None
        if not self.lost and lag_ns > self.max_lag_ns:
            self.lost = True
            return "lag"
        if self.lost and lag_ns <= self.max_lag_ns // 2:
            self.lost = False
            return "lag_end"
        return None


# ----------------------------------------------------------------------------- boards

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
                 stale_after: int = 20, activate_timeout_s: float = 10.0,
                 sync_timeout_s: float = 0.01) -> None:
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
                                "stale_after": stale_after, "sync_timeout_s": sync_timeout_s,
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
        sample counts towards the stale-stream limit); their counts, in `physical` order."""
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
                 base_period_s: float, window: int = 4,
                 lateness: TickLateness | None = None) -> None:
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
        self.lateness = lateness or TickLateness(base_period_s)
        self._read_once = False

    def __call__(self, tick: int) -> None:
        # a late tick (catching up) holds the last reading: a device on its own clock cannot
        # have sent a sample for it, and a read without one counts towards the stale limit
        if self._read_once and self.lateness(tick):
            theta = self.last_angles
        else:
            theta = self.boards.read_devices() * self.rad_per_count
            self._read_once = True
        h = self._history
        h.append(theta)
        rate = (theta - h[0]) / (self.dt * (len(h) - 1)) if len(h) > 1 else np.zeros_like(theta)
        x = self.state.x
        x[self._angle] = theta * self._scale
        x[self._rate] = rate * self._scale
        self.last_angles = theta


# ----------------------------------------------------------------------------- remote controller

class RemoteController:
    """The target's controller task when the controller is a separate node (module doc).

    `step(tick, t)` (controller ticks) relays parameter changes, reads the counters and publishes
    them, and taps the target's view of the loop in the CONTROLLER_TAPS: the reference from the
    target's parameters, the angle the counts mean, the error, and the command on the pins.
    `hook(tick)` (a boundary hook, every base tick) latches the newest command received onto the
    DAC pins, runs the watchdog and taps REMOTE_TAPS. `sync_wait_s` > 0: after publishing, wait
    up to that long for the answer, so that the plant's step of the same tick uses it (lockstep
    with the controller node, as the in-process controller; 0: the command acts from the first
    tick after it arrived, as a separate board would)."""

    name = "controller"

    def __init__(self, link: Link, boards: RigBoardSet, params: ParamServer, taps: TapSet,
                 encoder: EncoderModel, add_tap: Callable[[str, tuple[int, ...], str, str], Tap],
                 *, controller_node: int, divisor: int,
                 base_period_s: float, watchdog_periods: int, policy: str = "stop",
                 sync_wait_s: float = 0.0, first_command_s: float = 2.0,
                 lateness: TickLateness | None = None, max_lag_s: float = 0.1,
                 taps_names: tuple[str, ...] = ("reference", "measured_angle", "error",
                                                "command", "dac_code", "counts")) -> None:
        if policy not in POLICIES:
            raise ConfigError(f"watchdog policy: expected one of {POLICIES}, got {policy!r}")
        if not (0 <= sync_wait_s < 1.0):
            raise ConfigError(f"sync_wait_s: expected 0 <= s < 1, got {sync_wait_s!r}")
        self.link, self.boards, self.params = link, boards, params
        self.controller_node = controller_node
        self.policy, self.sync_wait_s = policy, sync_wait_s
        self.divisor, self.base_period_s = divisor, base_period_s
        m = boards.n_joints
        self.m = m
        self.lateness = lateness or TickLateness(base_period_s)
        self.watchdog = CommandWatchdog(  # no real-time limit in a run that is not real time
            watchdog_periods, divisor, max(1, round(first_command_s / base_period_s)),
            base_period_s, None if self.lateness.realtime else float("inf"))
        self.lag = LagGuard(max_lag_s)
        self.rad_per_count = encoder.rad_per_count / encoder.gear_ratio  # joint side
        self._unwrap = CountsUnwrapper(m)
        self._first = True
        self.reference = np.zeros(m)
        self.measured = np.zeros(m)
        self.error = np.zeros(m)
        self.command = np.zeros(m)
        self.codes = np.full(m, ZERO_CODE, dtype=np.int64)  # the codes of the last command
        self.last_tick = -1  # last controller step
        self.tick = -1  # last base tick seen by the hook
        self._commands = link.subscribe(COMMANDS_TOPIC, DacOut, queue_size=64)
        self.acks = link.subscribe(ACKS_TOPIC, ParamAck, queue_size=1024)
        self.status = link.subscribe(STATUS_TOPIC, Status, queue_size=64)
        self._ctl_taps = [taps[n] for n in taps_names]
        self._remote_taps = [add_tap(n, (), REMOTE_TAP_UNITS[n], REMOTE_TAP_DOC[n])
                             for n in REMOTE_TAPS]
        # E-stop (`brahma.hil.target_external`): True holds the outputs at 0 V from this step
        # and the node's servo in reset; set before each step by the task's gate
        self.hold = False
        self._held = False
        self._param_cursor = 0
        # the send stamps of the last sensor frames, for round trips: tick -> stamp_ns
        self._sent: dict[int, int] = {}
        self.rtt = LatencyRecorder()  # sensor frame sent -> its command received (ns)
        self.delay_ticks: dict[int, int] = {}  # applied tick - command tick: count
        self.counts = {"frames_sent": 0, "commands": 0, "commands_late": 0, "bad_commands": 0,
                       "params_relayed": 0, "params_not_relayed": 0, "sync_timeouts": 0}
        self.events: list[dict[str, Any]] = []  # watchdog and E-stop events, as logged
        self.log_event = None  # callable(dict) that records an event in the run log

    # ---- per base tick
    def hook(self, tick: int) -> None:
        self.tick = tick
        newest = None
        while (msg := self._commands.poll()) is not None:
            if newest is None or msg.tick > newest.tick:
                newest = msg
        if newest is not None and newest.tick > self.watchdog.command_tick:
            self._apply(newest, tick)
        event = self.watchdog.check(tick, self.lateness(tick), now_ns())
        if event is not None:
            self._trip(event)
        lag = self.lag.check(self.lateness.lag_ns) if self.lateness.realtime else None
        if lag is not None:
            self._lag_event(lag, tick)
        self.boards.enforce()
        held = 1.0 if self.boards.inhibited else 0.0
        t = tick * self.base_period_s
        self._remote_taps[0].write(tick, t, float(self.watchdog.command_tick))
        self._remote_taps[1].write(tick, t, held)
        if event is not None and self.policy == "stop":
            raise WatchdogTripError(self._describe(event))
        if lag == "lag" and self.policy == "stop":
            raise RealtimeLostError(self.events[-1]["text"])

    def _apply(self, msg: Any, tick: int) -> None:
        codes = msg.body.codes
        if len(codes) != self.m:
            self.counts["bad_commands"] += 1
            return
        if self.watchdog.tripped and self.policy == "stop":
            return
        arrival = now_ns()
        sent = self._sent.pop(msg.tick, None)
        if sent is not None:
            self.rtt.add(arrival - sent)
        d = tick - msg.tick
        self.delay_ticks[d] = self.delay_ticks.get(d, 0) + 1
        self.counts["commands"] += 1
        if d > self.divisor:
            self.counts["commands_late"] += 1
        event = self.watchdog.fed(tick, msg.tick, arrival)
        if event is not None:
            self.boards.release("watchdog")
            self._record(event.as_dict() | {"policy": self.policy,
                                            "action": "commands again: outputs follow them"})
        self.codes[:] = codes
        self.boards.write_codes(self.codes)

    def _trip(self, event: WatchdogEvent) -> None:
        self.boards.inhibit("watchdog")
        self.boards.enforce()
        action = ("outputs at 0 V; the run stops" if self.policy == "stop" else
                  "outputs at 0 V until commands return")
        self._record(event.as_dict() | {"policy": self.policy, "action": action,
                                        "text": self._describe(event)})

    def _lag_event(self, kind: str, tick: int) -> None:
        lag_ms, limit_ms = self.lateness.lag_ns * 1e-6, self.lag.max_lag_ns * 1e-6
        if kind == "lag":
            self.boards.inhibit("lag")
            self.boards.enforce()
            action = ("outputs at 0 V; the run stops" if self.policy == "stop" else
                      "outputs at 0 V until the target is back within half of it")
            text = (f"real time lost: tick {tick} ran {lag_ms:.1f} ms behind its release "
                    f"(max lag {limit_ms:g} ms); {action}")
        else:
            self.boards.release("lag")
            action = "caught up: outputs follow the commands again"
            text = f"real time back: tick {tick} {lag_ms:.1f} ms behind; {action}"
        self._record({"kind": kind, "tick": tick, "lag_ms": round(lag_ms, 3),
                      "max_lag_ms": limit_ms, "policy": self.policy, "action": action,
                      "text": text})

    def _describe(self, e: WatchdogEvent) -> str:
        W = self.watchdog.limit_ticks // self.divisor
        if e.kind == "no_first_command":
            return (f"watchdog: no command from the controller node (node "
                    f"{self.controller_node}) within {self.watchdog.first_command_ticks} ticks "
                    f"of the start; outputs at 0 V from tick {e.tick}")
        return (f"watchdog: no command from the controller node (node {self.controller_node}) "
                f"for {W} controller periods: the last one (tick {e.command_tick}) was applied "
                f"at tick {e.applied_tick}; outputs at 0 V from tick {e.tick}")

    def _record(self, event: dict[str, Any]) -> None:
        """A watchdog event: in `events`, the run log (`log_event`) and a Status on the link."""
        event = {"kind": "event", "source": "watchdog", **{
            ("event" if k == "kind" else k): v for k, v in event.items()}}
        self.events.append(event)
        if self.log_event is not None:
            self.log_event(event)
        code = {"resume": WatchdogCode.RESUME, "no_first_command": WatchdogCode.NO_FIRST_COMMAND,
                "lag": WatchdogCode.LAG, "lag_end": WatchdogCode.LAG_END}.get(
                    event["event"], WatchdogCode.TRIP)
        trip = code not in (WatchdogCode.RESUME, WatchdogCode.LAG_END)
        self.link.publish(TARGET_STATUS_TOPIC, Status(
            Severity.FAULT if trip else Severity.INFO,
            NodeState.FAULT if trip else NodeState.RUNNING, int(code),
            event.get("text") or event.get("action", "")), tick=event["tick"])

    # ---- per controller tick
    def step(self, tick: int, t: float) -> None:
        if self.hold != self._held:  # the E-stop latch changed: 0 V now, the servo in reset
            self._held = self.hold
            if self.hold:
                self.boards.inhibit("estop")
                self.boards.enforce()
            else:
                self.boards.release("estop")
            self.send_command(CommandCode.ESTOP if self.hold else CommandCode.RESET)
        snap = self.params.snapshot()
        self._relay_params(tick)
        ref = reference_of(snap, t)
        counts = self.boards.read_counts()
        msg = self.link.publish(SENSORS_TOPIC, SensorsIn(tuple(counts.tolist())), tick=tick)
        self._sent[tick] = msg.stamp_ns
        if len(self._sent) > 64:  # commands that never came
            for k in [k for k in self._sent if k < tick - 64 * self.divisor]:
                del self._sent[k]
        self.counts["frames_sent"] += 1
        if self.sync_wait_s > 0:
            self._wait_for(tick)
        # the target's view of the loop
        if self._first:
            self._unwrap.reset(counts)
            self._first = False
        self.reference[:] = ref
        np.multiply(self._unwrap.update(counts), self.rad_per_count, out=self.measured)
        np.subtract(ref, self.measured, out=self.error)
        pins = self.boards.dac_codes()
        self.command[:] = DacBoard.converter.code_to_volts(pins)
        for tap, value in zip(self._ctl_taps, (ref, self.measured, self.error, self.command,
                                               pins, counts), strict=True):
            tap.write(tick, t, value)
        self.last_tick = tick

    def _wait_for(self, tick: int) -> None:
        deadline = time.monotonic() + self.sync_wait_s
        while True:
            msg = self._commands.wait(max(0.0, deadline - time.monotonic()))
            if msg is None:
                self.counts["sync_timeouts"] += 1
                return
            if msg.tick >= tick:
                # newer ones may have queued meanwhile: the hook takes them next tick
                self._apply(msg, tick)
                return

    def _relay_params(self, tick: int) -> None:
        log = self.params.change_log
        end = len(log)
        if self._param_cursor < log.first:  # more changes in one period than the log keeps
            self.counts["params_not_relayed"] += log.first - self._param_cursor
        for rec in log[self._param_cursor:end]:
            self.link.publish(PARAMS_TOPIC, ParamWrite(rec.name, rec.value), tick=rec.tick)
            self.counts["params_relayed"] += 1
        self._param_cursor = end

    def skip_relayed(self) -> None:
        """Do not relay the changes logged so far (the node got them in the initial sync)."""
        self._param_cursor = len(self.params.change_log)

    # ---- run control from other threads
    def send_command(self, code: CommandCode) -> None:
        self.link.publish(COMMAND_TOPIC, Command(code, self.controller_node), tick=self.tick)

    def summary(self) -> dict[str, Any]:
        """Commands, delays, round trips and the controller -> target stream, JSON-ready."""
        stats = self._commands.stats(self.controller_node)
        return {"counts": dict(self.counts), "rtt": self.rtt.summary(),
                "command_delay_ticks": {str(k): v for k, v in sorted(self.delay_ticks.items())},
                "late_ticks": self.lateness.late_ticks,
                "lag": {"max_lag_ms": self.lag.max_lag_ns * 1e-6,
                        "max_seen_ms": self.lag.max_seen_ns * 1e-6,
                        "events": sum(e["event"] == "lag" for e in self.events)},
                "watchdog": {"limit_ticks": self.watchdog.limit_ticks, "policy": self.policy,
                             "events": [e.as_dict() for e in self.watchdog.events]},
                "controller_to_target": None if stats is None else stats.snapshot()}


def controller_link_report(msg: Any) -> dict[str, Any] | None:
    """The JSON of a controller node's LINK_REPORT status, or None for other statuses."""
    body = msg.body
    if body.code != ControllerCode.LINK_REPORT:
        return None
    try:
        return json.loads(body.text)
    except json.JSONDecodeError:
        return None
