"""H3/H4 rig (thesis §5.5, Fig. 5.21-5.27): one finger (IV: theta3..theta6) with the flexible
coupling between each motor and its joint (Fig. 5.21), the multivariable servo (Eq. 4.4-4.7,
K by eigenstructure assignment for the nominal set) at 4 ms, the plant at 1 kHz, and the
simulated IP220 / IP-Quadrature boards between them; optionally (H4, hybrid) the theta5 actuator
is a device node: its motor, driven by the controller's theta5 DAC code, turns the simulated
joint through the simulated coupling.

Hybrid coupling. At every plant tick the theta5 motor state of the plant (theta_m, omega_m) is
set from the latest device sample the simulation holds: the angle of its count, and the rate
from the last two samples; the coupling torque Kc (theta_m/eta - theta_c) + Bc (...) then moves
the simulated joint. (The plant's own theta5 motor equation only carries the state through the
1 ms step and is overwritten at the next tick: the physical motor replaces it.) The device's
own load model stands in for the joint's reaction on the motor (one-way coupling).

Where the device is read, and so how old the simulation's sample is, is the scheduling:
- "synchronous" (device in lockstep): the plant task exchanges one frame per tick, in the
  executive's single thread: at tick k it sends the held theta5 code (the DAC's sample and hold,
  as the simulated motors see it), steps the plant with the device's state at k, and waits for
  the reply, the device at k + 1. Deterministic; the simulation's sample is never old.
- "separate tasks" (the thesis, §6: simulation one task, encoder read and control another;
  device free-running on its own 1 ms clock): the controller task reads the device's newest
  count at its ticks and writes its code; the plant task uses the controller's last reading.
  The simulation's sample is then as old as the controller's read (0-3 ticks of the sample and
  hold, more when the controller runs late) plus the sample's age when it was read (link delay
  and the device's own clock phase); the device applies a new code at its next own tick.
A Mailbox between the two measures the first part (its lag histogram, in ticks); the send stamps
of the device's messages measure the second.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from brahma.blocks.plant_node import PlantNode, PlantNodeState
from brahma.blocks.servo_node import ServoNode, ServoNodeState
from brahma.blocks.sim_boards import SimBoardSet
from brahma.control.design import GainDesign, design_gain
from brahma.errors import BrahmaError
from brahma.experiments._hil_device import DeviceProcess, DeviceSpec
from brahma.hil.device_board import DeviceDac, DeviceQuadrature
from brahma.io.codes import IP_BIPOLAR_10V_12BIT
from brahma.io.counter import CountsUnwrapper
from brahma.io.encoder import EncoderModel
from brahma.model.params import HandModel
from brahma.model.plant import PlantModel, build_plant
from brahma.rt import (
    Executive,
    ExecutiveConfig,
    LagSummary,
    Mailbox,
    OverrunPolicy,
    RtSettings,
    RunResult,
)

BASE_HZ = 1000.0
DIVISOR = 4
H = 1.0 / BASE_HZ
FINGER = "IV"
PHYSICAL = "IV_theta5"
EXECUTIVE_MODES = ("synchronous", "multitask")


class References(Protocol):
    """Joint references on a time grid: (len(t), 4) rad (e.g. `_hil_signals.TestSignals`)."""

    def sampled(self, t: np.ndarray) -> np.ndarray: ...


class RunFaultError(BrahmaError):
    """A run of the rig ended in a fault (its task raised: e.g. a stale device stream)."""


@dataclass(frozen=True)
class FingerSetup:
    """What every H3/H4 run shares: the plant, the gain and the test signals."""

    plant: PlantModel
    design: GainDesign
    encoder: EncoderModel
    signals: References

    @property
    def joints(self) -> tuple[str, ...]:
        return self.plant.joint_names

    @property
    def physical_index(self) -> int:
        return self.joints.index(PHYSICAL)


def finger_setup(hand: HandModel, signals: References) -> FingerSetup:
    plant = build_plant(hand, FINGER, coupling="flexible", armature="reduced")
    return FingerSetup(plant, design_gain(hand, FINGER, "nominal"),
                       EncoderModel.from_actuator(hand.actuator), signals)


@dataclass(frozen=True)
class RunSpec:
    """One H3/H4 run: classical (device None) or hybrid, the executive's mode and clock.

    A lockstep device is exchanged by the plant task every tick ("synchronous" scheduling with
    the synchronous executive); a free-running device is read by the controller task at its
    ticks (the thesis's separate encoder-read/control task), under either executive mode."""

    label: str
    executive: str  # "synchronous" (one thread) | "multitask" (a thread per task)
    realtime: bool
    device: DeviceSpec | None = None

    def __post_init__(self) -> None:
        if self.executive not in EXECUTIVE_MODES:
            raise ValueError(f"executive must be one of {EXECUTIVE_MODES}, got "
                             f"{self.executive!r}")
        if self.executive == "multitask" and not self.realtime:
            raise ValueError("multitask runs in real time (threads need a clock)")
        d = self.device
        if d is None:
            return
        if abs(d.period_s - H) > 1e-12:
            raise ValueError(f"the device runs at the plant's period {H} s, got {d.period_s}")
        if d.mode == "lockstep" and self.executive != "synchronous":
            raise ValueError("a lockstep device is exchanged in the synchronous executive")
        if d.mode == "free" and not self.realtime:
            raise ValueError("a free-running device needs a real-time run")

    @property
    def lockstep(self) -> bool:
        return self.device is not None and self.device.mode == "lockstep"


@dataclass
class FingerTrace:
    """Per tick (plant, state at t and the volts held after t) and per controller sample."""

    t: np.ndarray
    q: np.ndarray  # joint angles theta_c (rad)
    theta_m: np.ndarray  # motor angles (rad; theta5's = the device sample used, hybrid)
    volts: np.ndarray  # DAC volts the plant's motors see
    device_tick: np.ndarray  # hybrid: tick label of the device sample the plant used
    device_stamp_ns: np.ndarray  # hybrid: the node's send stamp of that sample
    device_own_tick: np.ndarray  # hybrid: the node's own tick of that sample
    tc: np.ndarray
    reference: np.ndarray
    measured: np.ndarray  # joint angles the controller computed from the counts
    u: np.ndarray  # V
    device_age_s: np.ndarray  # free device: age of its newest sample at the controller's read
    read_ns: np.ndarray  # free device: when the controller read it (executive clock)

    @classmethod
    def empty(cls, n: int, nc: int, m: int) -> FingerTrace:
        def f(*shape: int) -> np.ndarray:
            return np.full(shape, np.nan)
        def i(k: int) -> np.ndarray:
            return np.full(k, -1, dtype=np.int64)
        return cls(f(n), f(n, m), f(n, m), f(n, m), i(n), i(n), i(n), f(nc), f(nc, m),
                   f(nc, m), f(nc, m), f(nc), i(nc))


@dataclass(frozen=True)
class DeviceReading:
    register: int  # the counter register as read (signed 24 bit, zeroed at activation)
    count: int  # unwrapped
    tick: int  # the tick it stands for (lockstep: the device state's; free: the read's)
    stamp_ns: int  # the node's send stamp of the sample (link clock: CLOCK_MONOTONIC)
    own_tick: int  # the node's own tick of the sample (free: its period index)


class DeviceCoupling:
    """The hybrid theta5: the device boards, the reading the simulation holds (a Mailbox), and
    the plant-state override (module docstring)."""

    def __init__(self, setup: FingerSetup, dac: DeviceDac, quad: DeviceQuadrature,
                 lockstep: bool, trace: FingerTrace) -> None:
        self.dac, self.quad, self.lockstep, self.trace = dac, quad, lockstep, trace
        L = setup.plant.layout
        j = setup.physical_index
        assert L.theta_m is not None and L.omega_m is not None
        self.j, self.i_theta, self.i_omega = j, L.theta_m.start + j, L.omega_m.start + j
        self.rad_per_count = setup.encoder.rad_per_count
        self.reading: Mailbox[DeviceReading] = Mailbox(
            "device theta5 sample", initial=DeviceReading(0, 0, 0, 0, -1), initial_tick=0)
        self._unwrap = CountsUnwrapper(1)
        self._unwrap.reset(np.zeros(1, dtype=np.int64))
        self._seq = 0
        self._cur = self._prev = DeviceReading(0, 0, 0, 0, -1)
        self.code = int(IP_BIPOLAR_10V_12BIT.zero_code)  # 0 V until the first sample
        self.mismatches = 0
        self.round_trip_ns: list[int] = []
        self._sent_ns = 0

    # ---- the device side of a tick or a controller sample
    def _read(self, tick: int) -> DeviceReading:
        reg = int(self.quad.read_counts(0)[0])
        count = int(self._unwrap.update(np.array([reg]))[0])
        latest = self.quad.latest_sensors(0)
        if latest is None:
            return DeviceReading(reg, count, tick, 0, -1)
        return DeviceReading(reg, count, tick, latest.stamp_ns, latest.tick)

    def send(self) -> None:
        """Lockstep, plant task: the held code to the device, one frame per tick."""
        self._sent_ns = time.monotonic_ns()
        self.dac.write_codes(self.code, 0)

    def receive(self, tick: int) -> None:
        """Lockstep, plant task: wait for the reply (the device at `tick`) and hold it."""
        r = self._read(tick)
        self.round_trip_ns.append(time.monotonic_ns() - self._sent_ns)
        latest = self.quad.latest_sensors(0)
        if latest is None or latest.tick != self.dac.last_tick:
            self.mismatches += 1
        self.reading.write(r, tick)

    def controller_register(self, tick: int, k: int) -> int:
        """The theta5 counter reading the controller uses at sample k (tick `tick`)."""
        if self.lockstep:
            s = self.reading.read()  # written for this tick by the plant, at the tick before
            if s.tick != tick:
                self.mismatches += 1
            return s.value.register
        r = self._read(tick)
        now = time.monotonic_ns()
        self.trace.read_ns[k] = now
        if r.stamp_ns:
            self.trace.device_age_s[k] = (now - r.stamp_ns) * 1e-9
        self.reading.write(r, tick)
        return r.register

    def controller_write(self, code: int) -> None:
        self.code = int(code)
        if not self.lockstep:
            self.dac.write_codes(self.code, 0)

    # ---- the plant side
    def apply(self, tick: int, x: np.ndarray) -> None:
        """Set the plant's theta5 motor state from the held sample (read at `tick`)."""
        s = self.reading.read_at(tick)
        if s.seq != self._seq:
            self._seq, self._prev, self._cur = s.seq, self._cur, s.value
        cur, prev = self._cur, self._prev
        x[self.i_theta] = cur.count * self.rad_per_count
        dt = (cur.tick - prev.tick) * H
        x[self.i_omega] = (cur.count - prev.count) * self.rad_per_count / dt if dt > 0 else 0.0
        self.trace.device_tick[tick] = cur.tick
        self.trace.device_stamp_ns[tick] = cur.stamp_ns
        self.trace.device_own_tick[tick] = cur.own_tick


class PlantTask:
    name = "plant"

    def __init__(self, node: PlantNode, state: PlantNodeState, boards: SimBoardSet,
                 trace: FingerTrace, sensor_tick: Mailbox[int],
                 coupling: DeviceCoupling | None) -> None:
        self.node, self.state, self.boards, self.trace = node, state, boards, trace
        self.sensor_tick, self.coupling = sensor_tick, coupling

    def step(self, tick: int, t: float) -> None:
        node, st, tr, c = self.node, self.state, self.trace, self.coupling
        if c is not None:
            c.apply(tick, st.x)
        volts = self.boards.dac_volts()
        lockstep = c is not None and c.lockstep
        if lockstep:
            c.send()
        tr.t[tick] = t
        tr.q[tick] = node.joint_angles(st)
        tr.theta_m[tick] = node.motor_angles(st)
        tr.volts[tick] = volts
        node.step(st, t, volts)
        self.boards.set_motor_angles(node.motor_angles(st))
        if lockstep:
            c.receive(tick + 1)
        self.sensor_tick.write(tick + 1, tick + 1)


class ControllerTask:
    name = "controller"

    def __init__(self, servo: ServoNode, state: ServoNodeState, boards: SimBoardSet,
                 references: np.ndarray, trace: FingerTrace, sensor_tick: Mailbox[int],
                 coupling: DeviceCoupling | None) -> None:
        self.servo, self.state, self.boards = servo, state, boards
        self.references = references  # per sample: the test signals tabulated before the run
        self.trace, self.sensor_tick, self.coupling = trace, sensor_tick, coupling

    def step(self, tick: int, t: float) -> None:
        k = tick // DIVISOR
        ref = self.references[k]
        self.sensor_tick.read_at(tick)
        counts = self.boards.read_counts().copy()
        c = self.coupling
        if c is not None:
            counts[c.j] = c.controller_register(tick, k)
        codes = self.servo.step(self.state, counts, ref)
        self.boards.write_codes(codes)
        if c is not None:
            c.controller_write(int(codes[c.j]))
        tr = self.trace
        tr.tc[k], tr.reference[k], tr.measured[k], tr.u[k] = t, ref, self.state.theta, \
            self.state.u


@dataclass
class FingerRun:
    spec: RunSpec
    trace: FingerTrace
    run: RunResult
    counts_lag: LagSummary | None  # simulated counters: plant-state age at the controller's read
    device_lag: LagSummary | None  # hybrid: age of the device sample at the plant's use (ticks)
    device_summary: dict[str, Any] | None = None
    mismatches: int = 0
    round_trip_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    # free device: every sample it sent (send stamp ns, its tick, absolute count)
    device_samples: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    @property
    def origin_ns(self) -> int:
        """When tick 0 was released (executive clock = the link's, CLOCK_MONOTONIC)."""
        assert self.run.trace is not None
        return self.run.trace.origin_ns


def run_finger(setup: FingerSetup, spec: RunSpec, duration_s: float,
               rt: RtSettings | None = None) -> FingerRun:
    """One H3 (classical) or H4 (hybrid) run (module docstring)."""
    n = round(duration_s * BASE_HZ)
    nc = -(-n // DIVISOR)
    m = len(setup.joints)
    node = PlantNode(setup.plant, H, "imex_midpoint")
    pstate = node.create_state()
    servo = ServoNode(setup.design.K, setup.design.E, setup.encoder, DIVISOR * H)
    sstate = servo.create_state()
    boards = SimBoardSet(m, setup.encoder)
    trace = FingerTrace.empty(n, nc, m)
    sensor_tick: Mailbox[int] = Mailbox("counts tick", initial=0, initial_tick=0)
    references = setup.signals.sampled(np.arange(nc) * DIVISOR * H)
    config = ExecutiveConfig(base_rate_hz=BASE_HZ, mode=spec.executive,  # type: ignore[arg-type]
                             realtime=spec.realtime, overrun=OverrunPolicy("catch_up"),
                             rt=rt or RtSettings(), trace_capacity=16)  # the trace: tick 0's time
    boards.set_motor_angles(node.motor_angles(pstate))
    boards.bring_up()

    def execute(coupling: DeviceCoupling | None) -> RunResult:
        ex = Executive(config)
        ex.add_task(ControllerTask(servo, sstate, boards, references, trace, sensor_tick,
                                   coupling), divisor=DIVISOR)
        ex.add_task(PlantTask(node, pstate, boards, trace, sensor_tick, coupling))
        result = ex.run(ticks=n)
        if result.fault is not None:
            raise RunFaultError(f"finger rig ({spec.label}): {result.fault.task} failed at tick "
                               f"{result.fault.tick}: {result.fault.message}\n"
                               f"{result.fault.traceback}")
        return result

    try:
        if spec.device is None:
            result = execute(None)
            return FingerRun(spec, trace, result, sensor_tick.lag_summary(), None)
        record = 0 if spec.lockstep else 4 * n
        with DeviceProcess(spec.device, record=record) as dev:
            coupling = DeviceCoupling(setup, dev.dac, dev.quad, spec.lockstep, trace)
            result = execute(coupling)
            samples = dev.samples() if record else None
        return FingerRun(spec, trace, result, sensor_tick.lag_summary(),
                         coupling.reading.lag_summary(), dev.summary, coupling.mismatches,
                         np.array(coupling.round_trip_ns) * 1e-9, samples)
    finally:
        boards.shut_down()
