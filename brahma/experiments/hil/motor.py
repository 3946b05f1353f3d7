"""H1 and H2 rigs (thesis §5.4.1-5.5, Fig. 5.7-5.19): the Appendix C servo "controle_moderno"
(Ts = 4 ms) driving one simulated motor (H1), or the simulated motor and a device node together
(H2), through IP220 DAC codes and quadrature counter readings. A diagram of blocks
(`brahma.blocks`), run by the executive (`brahma.blocks.runner.run_diagram`):

    controller task, every 4th tick     counters -> servo (`AppendixCBlock`, one state per
                                        channel; reference `SourceBlock`) -> dac
    motor task, every base tick (1 kHz) pins -> motor (`MotorBlock`, ZOH-exact) -> shafts
The executive runs synchronously (controller first at its ticks, so it reads the counts of the
state at its own tick). H2's board set is the rig's (`brahma.hil.rig_boards.RigBoardSet`): the
device node serves channel 1, in lockstep, one 1 ms period per DAC frame, and the frames go out
with the pins every base tick (the DAC's sample and hold, as the simulated motor sees it). The
device is read at each tick boundary (`RigBoardSet.read_devices`, as the rig's hybrid coupling
does): the count read at tick k is the device at k, so the controller samples the simulated and
the physical motor at the same instants. (Channel 1 is simulated as well, driven by the same
codes, as the rig's board set simulates every channel; its counts are the device's.)

The simulated motor is the thesis's "discretized motor model" (Fig. 5.7): the RE 25 rotor plus
the gearhead's inertia at the motor shaft, reduced armature (§3.1.1), no load; the same model
the control chapter ran offline (`control.appendix_c.run_motor`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from brahma.blocks.appendix_c import AppendixCBlock
from brahma.blocks.boards import BoardSet, CounterRead, DacPins, DacWrite, EncoderShafts
from brahma.blocks.diagram import Diagram, DiagramBuilder
from brahma.blocks.motor import DiscreteMotor, MotorBlock, discrete_motor
from brahma.blocks.runner import run_diagram
from brahma.blocks.sim_boards import SimBoardSet
from brahma.blocks.source import SourceBlock
from brahma.control.appendix_c import AppendixCServo, reduced_motor
from brahma.experiments.control.appendix_c import motor_parameters
from brahma.experiments.hil.common import tap_series
from brahma.experiments.hil.device import LINK_PRIORITY, DeviceProcess, DeviceSpec
from brahma.experiments.hil.probe import DeviceProbe
from brahma.io.encoder import EncoderModel
from brahma.model.actuators import Drive
from brahma.model.params import HandModel
from brahma.rates import BASE_PERIOD_S, BASE_RATE_HZ, CONTROLLER_DIVISOR
from brahma.rt import ExecutiveConfig, LagSummary, OverrunPolicy, RtSettings, RunResult

BASE_HZ = BASE_RATE_HZ
H = BASE_PERIOD_S
DIVISOR = CONTROLLER_DIVISOR  # controller every 4th tick: Ts = 4 ms (Appendix C)
TAPS = {"theta": ("motor", "motor_angle"),
        "omega": ("motor", "motor_rate"), "volts": ("motor", "voltage"),
        "torque": ("motor", "motor_torque"), "reference": ("reference", "y"),
        "position": ("servo", "theta"), "u": ("servo", "command"),
        "code": ("servo", "dac_codes")}


def motor_model(hand: HandModel, h: float = H) -> DiscreteMotor:
    """The RE 25 with its gearhead's inertia, reduced armature, ZOH over one tick."""
    A, B = reduced_motor(**motor_parameters(hand))
    return discrete_motor(A, B, Drive.from_actuator(hand.actuator), h)


@dataclass
class MotorTrace:
    """The simulated motor at every base tick: the state at t and the voltage held after t."""

    t: np.ndarray
    theta: np.ndarray
    omega: np.ndarray
    volts: np.ndarray
    torque: np.ndarray  # tau_m = Km (V - Kb omega)/Ra (Eq. 3.11, reduced armature)


@dataclass
class ControllerTrace:
    """The controller's samples, one row per sample and one column per motor."""

    t: np.ndarray
    reference: np.ndarray
    theta: np.ndarray  # the position the servo used (encoder, motor shaft, rad)
    u: np.ndarray  # V, after the ±10 V clamp
    code: np.ndarray  # IP220 code written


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


def motor_diagram(model: DiscreteMotor, encoder: EncoderModel, boards: BoardSet,
                  reference: Callable[[float], float]) -> Diagram:
    """The rig's diagram over `boards` (one channel per board-set joint), every signal tapped
    (`TAPS`) for the whole run."""
    sig = tuple(f"motor{i}" for i in range(boards.n_joints))
    b = DiagramBuilder(BASE_HZ)
    counters = b.add(CounterRead(boards, sig, DIVISOR), "controller")
    ref = b.add(SourceBlock("reference", sig, "rad", DIVISOR, reference,
                            doc="reference of every motor (motor shaft)"), "controller")
    servo = b.add(AppendixCBlock(AppendixCServo(), encoder, sig, DIVISOR), "controller")
    dac = b.add(DacWrite(boards, sig, DIVISOR), "controller")
    pins = b.add(DacPins(boards, sig), "motor")
    motor = b.add(MotorBlock(model, sig), "motor")
    shafts = b.add(EncoderShafts(boards, sig), "motor")
    b.connect(counters.output("counts"), servo.input("counts"))
    b.connect(ref.output("y"), servo.input("theta_ref"))
    b.connect(servo.output("dac_codes"), dac.input("codes"))
    b.connect(pins.output("volts"), motor.input("volts"))
    b.connect(motor.output("shaft_angle"), shafts.input("motor_angle"))
    b.connect(shafts.output("sample_tick"), counters.input("sample_tick"))
    for block, port in dict.fromkeys(TAPS.values()):
        b.export_tap(b.block(block).output(port))
    return b.build(tap_capacity=1 << 16)


def _series(diagram: Diagram, key: str, divisor: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    block, port = TAPS[key]
    return tap_series(diagram.taps, f"{block}.{port}", divisor, n)


def traces(diagram: Diagram, n: int) -> tuple[MotorTrace, ControllerTrace]:
    """The simulated motor (channel 0) per tick and the controller per sample, from the taps."""
    t, theta = _series(diagram, "theta", 1, n)
    motor = MotorTrace(t, theta[:, 0], *(_series(diagram, k, 1, n)[1][:, 0]
                                         for k in ("omega", "volts", "torque")))
    tc, ref = _series(diagram, "reference", DIVISOR, n)
    position, u, code = (_series(diagram, k, DIVISOR, n)[1] for k in ("position", "u", "code"))
    return motor, ControllerTrace(tc, ref[:, 0], position, u, code.astype(np.int64))


def run_motor_rig(hand: HandModel, reference: Callable[[float], float], duration_s: float,
                  label: str, *, device: DeviceSpec | None = None, realtime: bool = True,
                  rt: RtSettings | None = None) -> MotorRun:
    """H1 (device None) or H2 (the device node as the second motor, in lockstep)."""
    if device is not None and (device.mode != "lockstep" or abs(device.period_s - H) > 1e-12):
        raise ValueError("H2 needs the device in lockstep with one base period per frame")
    model = motor_model(hand)
    encoder = EncoderModel.from_actuator(hand.actuator)
    n = round(duration_s * BASE_HZ)
    config = ExecutiveConfig(base_rate_hz=BASE_HZ, mode="synchronous", realtime=realtime,
                             overrun=OverrunPolicy("catch_up"), rt=rt or RtSettings())
    if device is None:
        boards = SimBoardSet(1, encoder)
        diagram = motor_diagram(model, encoder, boards, reference)
        result = _execute(diagram, config, n, boards, ())
        return MotorRun(label, *traces(diagram, n), result, _counts_lag(diagram))
    with DeviceProcess(device, link_priority=None if config.rt.fifo_priority is None
                       else LINK_PRIORITY) as dev:
        rig_boards = dev.board_set(2, 1, encoder)
        diagram = motor_diagram(model, encoder, rig_boards, reference)
        probe = DeviceProbe(rig_boards, n, lambda tick: rig_boards.read_devices())
        result = _execute(diagram, config, n, rig_boards, (probe,))
    return MotorRun(label, *traces(diagram, n), result, _counts_lag(diagram),
                    device_summary=dev.summary, lockstep_mismatches=probe.mismatches())


def _counts_lag(diagram: Diagram) -> LagSummary | None:
    """Reader tick minus the tick of the motor state behind the counts (the shafts edge)."""
    return diagram.mailboxes["counters.sample_tick"].lag_summary()


def _execute(diagram: Diagram, config: ExecutiveConfig, n: int, boards: BoardSet,
             hooks: tuple) -> RunResult:
    boards.set_motor_angles(np.zeros(boards.n_joints))  # the motors start at rest at 0
    result = run_diagram(diagram, config, n, boards=boards, hooks=hooks)
    if result.fault is not None:
        raise RuntimeError(f"motor rig: {result.fault.task} failed at tick {result.fault.tick}: "
                           f"{result.fault.message}\n{result.fault.traceback}")
    return result
