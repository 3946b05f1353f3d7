"""H1 and H2 rigs (thesis §5.4.1-5.5, Fig. 5.7-5.19): the Appendix C servo "controle_moderno"
(Ts = 4 ms) on the executive, driving one simulated motor (H1), or the simulated motor and a
device node together (H2), through IP220 DAC codes and quadrature counter readings.

    base tick 1 kHz       motor task: volts = DAC pin; x = Ad x + Bd volts (ZOH, exact); shaft
    every 4th tick        controller task, per motor: counts -> theta (motor shaft, rad) ->
                          AppendixCServo (one state per motor, same gains and reference) -> DAC
The executive runs synchronously (controller first at its ticks, so it reads the counts of the
state at its own tick). The device node runs in lockstep, one 4 ms period per DAC frame, so
its reply to the frame written at tick k is its count at tick k + 4, read at tick k + 4: the
simulated and the physical motor are sampled at the same instants.

The simulated motor is the thesis's "discretized motor model" (Fig. 5.7): the RE 25 rotor plus
the gearhead's inertia at the motor shaft, reduced armature (§3.1.1), no load; the same model
the control chapter ran offline (`_control_appendix_c.run_motor`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from brahma.blocks.sim_boards import SimBoardSet
from brahma.control.appendix_c import AppendixCServo, AppendixCState, reduced_motor
from brahma.experiments._control_appendix_c import motor_parameters
from brahma.experiments._hil_device import DeviceProcess, DeviceSpec
from brahma.hil.device_board import DeviceDac, DeviceQuadrature
from brahma.io.codes import IP_BIPOLAR_10V_12BIT
from brahma.io.counter import CountsUnwrapper
from brahma.io.encoder import EncoderModel
from brahma.model import actuators as act
from brahma.model.params import HandModel
from brahma.rt import (
    Executive,
    ExecutiveConfig,
    LagSummary,
    Mailbox,
    OverrunPolicy,
    RtSettings,
    RunResult,
)
from brahma.sim.integrators import zoh_matrices

BASE_HZ = 1000.0
DIVISOR = 4  # controller every 4th tick: Ts = 4 ms (Appendix C)
CONVERTER = IP_BIPOLAR_10V_12BIT


@dataclass(frozen=True)
class MotorModel:
    """The discretized motor: x = [theta_m, omega_m], x+ = Ad x + Bd V over one tick h."""

    Ad: np.ndarray
    Bd: np.ndarray
    drive: act.Drive
    encoder: EncoderModel
    h: float


def motor_model(hand: HandModel, h: float = 1.0 / BASE_HZ) -> MotorModel:
    A, B = reduced_motor(**motor_parameters(hand))
    Ad, Bd = zoh_matrices(A, B, h)
    return MotorModel(Ad, Bd[:, 0].copy(), act.Drive.from_actuator(hand.actuator),
                      EncoderModel.from_actuator(hand.actuator), h)


@dataclass
class MotorTrace:
    """The simulated motor at every base tick: the state at t and the voltage held after t."""

    t: np.ndarray
    theta: np.ndarray
    omega: np.ndarray
    volts: np.ndarray
    torque: np.ndarray  # tau_m = Km (V - Kb omega)/Ra (Eq. 3.11, reduced armature)

    @classmethod
    def empty(cls, n: int) -> MotorTrace:
        return cls(*(np.full(n, np.nan) for _ in range(5)))


@dataclass
class ControllerTrace:
    """The controller's samples, one row per sample and one column per motor."""

    t: np.ndarray
    reference: np.ndarray
    theta: np.ndarray  # the position the servo used (encoder, motor shaft, rad)
    u: np.ndarray  # V, after the ±10 V clamp
    code: np.ndarray  # IP220 code written

    @classmethod
    def empty(cls, n: int, motors: int) -> ControllerTrace:
        return cls(np.full(n, np.nan), np.full(n, np.nan),
                   *(np.full((n, motors), np.nan) for _ in range(2)),
                   np.zeros((n, motors), dtype=np.int64))


class MotorTask:
    """The simulated motor behind the simulated IP220 and IP-Quadrature (module docstring)."""

    name = "motor"

    def __init__(self, model: MotorModel, boards: SimBoardSet, trace: MotorTrace,
                 sensor_tick: Mailbox[int]) -> None:
        self.model, self.boards, self.trace = model, boards, trace
        self.sensor_tick = sensor_tick
        self.x = np.zeros(2)

    def step(self, tick: int, t: float) -> None:
        m, x, tr = self.model, self.x, self.trace
        v = float(self.boards.dac_volts()[0])
        tr.t[tick], tr.theta[tick], tr.omega[tick], tr.volts[tick] = t, x[0], x[1], v
        tr.torque[tick] = act.reduced_motor_torque(m.drive, v, x[1])
        self.x = m.Ad @ x + m.Bd * v
        self.boards.set_motor_angles(self.x[:1])
        self.sensor_tick.write(tick + 1, tick + 1)  # the counts now show the state at tick + 1


class SimChannel:
    """One motor's I/O on the simulated boards."""

    def __init__(self, boards: SimBoardSet, sensor_tick: Mailbox[int]) -> None:
        self.boards, self.sensor_tick = boards, sensor_tick

    def read(self, tick: int) -> int:
        self.sensor_tick.read_at(tick)
        return int(self.boards.read_counts()[0])

    def write(self, code: int) -> None:
        self.boards.write_codes(np.array([code]))


class DeviceChannel:
    """One motor's I/O on the device boards. In lockstep each read waits for the reply to the
    last frame; `mismatches` counts reads whose newest reply was not for that frame."""

    def __init__(self, dac: DeviceDac, quad: DeviceQuadrature) -> None:
        self.dac, self.quad = dac, quad
        self.mismatches = 0

    def read(self, tick: int) -> int:
        count = int(self.quad.read_counts(0)[0])
        if self.dac.last_tick >= 0:
            latest = self.quad.latest_sensors(0)
            if latest is None or latest.tick != self.dac.last_tick:
                self.mismatches += 1
        return count

    def write(self, code: int) -> None:
        self.dac.write_codes(code, 0)


class AppendixCTask:
    """The Appendix C servo on each channel: one servo, one state per motor (module doc)."""

    name = "controller"

    def __init__(self, servo: AppendixCServo, channels: list[SimChannel | DeviceChannel],
                 reference: Callable[[float], float], encoder: EncoderModel,
                 trace: ControllerTrace) -> None:
        self.servo, self.channels, self.reference, self.trace = servo, channels, reference, trace
        self.states: list[AppendixCState] = [servo.create_state() for _ in channels]
        self.unwrappers = [CountsUnwrapper(1) for _ in channels]
        self._first = [True] * len(channels)
        self.rad_per_count = encoder.rad_per_count  # motor shaft
        self._k = 0

    def step(self, tick: int, t: float) -> None:
        r = float(self.reference(t))
        tr, k = self.trace, self._k
        tr.t[k], tr.reference[k] = t, r
        for i, ch in enumerate(self.channels):
            reading = np.array([ch.read(tick)])
            if self._first[i]:
                self.unwrappers[i].reset(reading)
                self._first[i] = False
            theta = float(self.unwrappers[i].update(reading)[0]) * self.rad_per_count
            out = self.servo.step(self.states[i], theta, r)
            code = int(CONVERTER.volts_to_code(out.u))
            ch.write(code)
            tr.theta[k, i], tr.u[k, i], tr.code[k, i] = out.theta, out.u, code
        self._k = k + 1


@dataclass
class MotorRun:
    """One run of the rig: traces, the executive's result, and what the device reported."""

    label: str
    motor: MotorTrace
    controller: ControllerTrace
    run: RunResult
    counts_lag: LagSummary | None  # the simulated counts' plant-state age at the reads (ticks)
    device_summary: dict[str, Any] | None = None
    lockstep_mismatches: int = 0
    extra: dict[str, Any] = field(default_factory=dict)


def run_motor_rig(hand: HandModel, reference: Callable[[float], float], duration_s: float,
                  label: str, *, device: DeviceSpec | None = None, realtime: bool = True,
                  rt: RtSettings | None = None) -> MotorRun:
    """H1 (device None) or H2 (the device node as the second motor, in lockstep)."""
    if device is not None and (device.mode != "lockstep"
                               or abs(device.period_s - DIVISOR / BASE_HZ) > 1e-12):
        raise ValueError("H2 needs the device in lockstep with one controller period per frame")
    model = motor_model(hand)
    n = round(duration_s * BASE_HZ)
    nc = -(-n // DIVISOR)
    motors = 1 if device is None else 2
    boards = SimBoardSet(1, model.encoder)
    sensor_tick: Mailbox[int] = Mailbox("motor counts tick", initial=0, initial_tick=0)
    mtrace, ctrace = MotorTrace.empty(n), ControllerTrace.empty(nc, motors)
    motor = MotorTask(model, boards, mtrace, sensor_tick)
    channels: list[SimChannel | DeviceChannel] = [SimChannel(boards, sensor_tick)]
    config = ExecutiveConfig(base_rate_hz=BASE_HZ, mode="synchronous", realtime=realtime,
                             overrun=OverrunPolicy("catch_up"), rt=rt or RtSettings())
    boards.set_motor_angles(np.zeros(1))
    boards.bring_up()
    try:
        if device is None:
            result = _execute(config, motor, channels, reference, model, ctrace, n)
            return MotorRun(label, mtrace, ctrace, result, sensor_tick.lag_summary())
        with DeviceProcess(device) as dev:
            dch = DeviceChannel(dev.dac, dev.quad)
            result = _execute(config, motor, [*channels, dch], reference, model, ctrace, n)
        return MotorRun(label, mtrace, ctrace, result, sensor_tick.lag_summary(),
                        device_summary=dev.summary, lockstep_mismatches=dch.mismatches)
    finally:
        boards.shut_down()


def _execute(config: ExecutiveConfig, motor: MotorTask, channels: list, reference: Callable,
             model: MotorModel, ctrace: ControllerTrace, n: int) -> RunResult:
    ex = Executive(config)
    ex.add_task(AppendixCTask(AppendixCServo(), channels, reference, model.encoder, ctrace),
                divisor=DIVISOR)
    ex.add_task(motor)
    result = ex.run(ticks=n)
    if result.fault is not None:
        raise RuntimeError(f"motor rig: {result.fault.task} failed at tick {result.fault.tick}: "
                           f"{result.fault.message}\n{result.fault.traceback}")
    return result
