"""H3/H4 rig (thesis §5.5, Fig. 5.21-5.27): the production target (`brahma.hil.target.Target`,
what `brahma target` and the rig's target node run) for one finger (IV: theta3..theta6) with the
flexible coupling between each motor and its joint (Fig. 5.21): the plant at 1 kHz, the
multivariable servo (Eq. 4.4-4.7, K by eigenstructure assignment for the nominal set) at 4 ms,
the simulated IP220 / IP-Quadrature boards between them. H4 (hybrid): theta5's actuator is a
device node, wired as the rig's target node wires one (`brahma.hil.nodes.target`): the rig's
board set (`RigBoardSet`) sends theta5's DAC code to the device and reads its counter, and the
hybrid coupling (`HybridCoupling`, a boundary hook every base tick, before the plant steps) sets
the plant's theta5 motor state from the device's encoder (its angle, and its rate over the
last 4 ticks); the coupling torque Kc (theta_m/eta - theta_c) + Bc (...) then moves the
simulated joint. The controller's theta5 count is that same reading.

The test signals (`signals.TestSignals`, minimum-jerk moves) are not among the tunable
reference's kinds: the target's reference block is a source of them (`signal_reference`).

Where the device is read, and so how old the simulation's sample is, is the scheduling:
- "synchronous" (device in lockstep): one thread; at tick k the coupling reads the device's
  reply to the frame of tick k - 1 (its state at k), then the plant task sends the DAC image
  (the held codes) as frame k and steps. Deterministic; the sample is never old.
- "separate tasks" (the thesis, §6: a thread per task; device free-running on its own 1 ms
  clock): the coupling reads the device's newest sample at every tick, in the plant thread;
  the sample is as old as the link delay and the device's own clock phase, more when the
  plant thread runs late (a late tick holds the previous reading); the controller's thread
  reads whichever reading is the newest when it runs, and the device applies a new code at its
  next own tick.
`probe.DeviceProbe` records each tick's reading (its node tick and send stamp, held or not).
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from brahma.blocks.block import Block
from brahma.blocks.source import SourceBlock
from brahma.control.design import GainDesign, design_gain
from brahma.errors import BrahmaError
from brahma.experiments.hil.common import tap_series
from brahma.experiments.hil.device import LINK_PRIORITY, DeviceProcess, DeviceSpec
from brahma.experiments.hil.probe import DeviceProbe
from brahma.hil.rig_boards import HybridCoupling
from brahma.hil.scenario import Scenario
from brahma.hil.target import Target, TargetOptions, TargetResult
from brahma.io.encoder import EncoderModel
from brahma.model.params import HandModel
from brahma.rates import BASE_PERIOD_S, BASE_RATE_HZ, CONTROLLER_DIVISOR
from brahma.rt import LagSummary, OverrunPolicy, RtSettings, RunResult

BASE_HZ = BASE_RATE_HZ
DIVISOR = CONTROLLER_DIVISOR
H = BASE_PERIOD_S
FINGER = "IV"
PHYSICAL = "IV_theta5"
JOINT_NAMES = tuple(f"{FINGER}_theta{k}" for k in range(3, 7))
EXECUTIVE_MODES = ("synchronous", "multitask")
MAX_LAG_S = 0.05  # the lag search between two runs of a finger joint: +-50 ms
# the target's scenario for finger IV: the flexible coupling, the thesis's nominal design
SCENARIO = Scenario(fingers=FINGER, coupling="flexible", armature="reduced",
                    base_rate_hz=BASE_HZ, controller_divisor=DIVISOR)


class References(Protocol):
    """Joint references on a time grid: (len(t), 4) rad (e.g. `signals.TestSignals`)."""

    def sampled(self, t: np.ndarray) -> np.ndarray: ...


class RunFaultError(BrahmaError):
    """A run of the rig ended in a fault (a task raised: e.g. a stale device stream)."""


@dataclass(frozen=True)
class FingerSetup:
    """What every H3/H4 run shares: the hand, the target's scenario, the references (None:
    the scenario's own) and the gain the target designs (for the report)."""

    hand: HandModel
    scenario: Scenario
    signals: References | None
    design: GainDesign
    encoder: EncoderModel

    @property
    def joints(self) -> tuple[str, ...]:
        return JOINT_NAMES

    @property
    def physical_index(self) -> int:
        return self.joints.index(PHYSICAL)


def finger_setup(hand: HandModel, signals: References | None,
                 scenario: Scenario = SCENARIO) -> FingerSetup:
    return FingerSetup(hand, scenario, signals,
                       design_gain(hand, scenario.fingers, scenario.eigenvalues,
                                   scenario.posture),
                       EncoderModel.from_actuator(hand.actuator))


@dataclass(frozen=True)
class RunSpec:
    """One H3/H4 run: classical (device None) or hybrid, the executive's mode and clock.

    A lockstep device is exchanged once per plant tick ("synchronous" scheduling, with the
    synchronous executive); a free-running device runs on its own clock (in real time, under
    either executive mode)."""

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
    """Per tick (plant: the state at t and the volts held after t) and per controller sample,
    from the target's taps; the device's reading per tick from the probe (hybrid runs)."""

    t: np.ndarray
    q: np.ndarray  # joint angles theta_c (rad)
    theta_m: np.ndarray  # motor angles (rad; theta5's = the device's reading, hybrid)
    volts: np.ndarray  # DAC volts the plant's motors see
    tc: np.ndarray
    reference: np.ndarray
    measured: np.ndarray  # joint angles the controller computed from the counts
    u: np.ndarray  # V
    probe: DeviceProbe | None = None


@dataclass
class FingerRun:
    spec: RunSpec
    trace: FingerTrace
    run: RunResult
    counts_lag: LagSummary | None  # the counts' plant-state age at the controller's read
    reference_off: int  # controller samples whose reference was not the test signals'
    device_summary: dict[str, Any] | None = None
    # free device: every sample it sent (send stamp ns, its tick, absolute count)
    device_samples: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    @property
    def origin_ns(self) -> int:
        """When tick 0 was released (executive clock = the link's, CLOCK_MONOTONIC)."""
        assert self.run.trace is not None
        return self.run.trace.origin_ns


def signal_reference(signals: References, n: int) -> Callable[[Target], Block]:
    """The test signals as the target's reference block for a run of n ticks: theta_ref at each
    controller sample, sampled once before the run (`sampled` costs milliseconds; the block
    reads its row), computed in the controller task, so separate tasks cannot race it."""
    table = signals.sampled(np.arange(0, n + DIVISOR, DIVISOR) * H)
    last = len(table) - 1

    def make(target: Target) -> Block:
        return SourceBlock("reference", target.joint_names, "rad", DIVISOR,
                           lambda t: table[min(round(t / (DIVISOR * H)), last)],
                           doc="the H3/H4 test signals (minimum-jerk moves)")
    return make


def finger_trace(target: Target, n: int, probe: DeviceProbe | None) -> FingerTrace:
    """The run's signals from the target's taps (ticks 0..n-1)."""
    taps = target.taps
    t, q = tap_series(taps, "joint_angle", 1, n)
    tc, ref = tap_series(taps, "reference", DIVISOR, n)
    return FingerTrace(t, q, tap_series(taps, "motor_angle", 1, n)[1],
                       tap_series(taps, "voltage", 1, n)[1], tc, ref,
                       tap_series(taps, "measured_angle", DIVISOR, n)[1],
                       tap_series(taps, "command", DIVISOR, n)[1], probe)


def run_finger(setup: FingerSetup, spec: RunSpec, duration_s: float,
               rt: RtSettings | None = None) -> FingerRun:
    """One H3 (classical) or H4 (hybrid) run (module docstring)."""
    n = round(duration_s * BASE_HZ)
    reference = None if setup.signals is None else signal_reference(setup.signals, n)
    with tempfile.TemporaryDirectory(prefix="brahma-hil-") as tmp:
        # the trace (a few steps) gives tick 0's release time
        opt = TargetOptions(mode=spec.executive, realtime=spec.realtime, rt=rt or RtSettings(),
                            overrun=OverrunPolicy("catch_up"), status_every_s=0.0,
                            tap_capacity=n + 16, trace_path=Path(tmp) / "trace.json",
                            trace_steps=16)
        if spec.device is None:
            target = Target(setup.scenario, opt, hand=setup.hand, reference=reference)
            result = _run(target, spec, duration_s)
            return _finger_run(setup, spec, target, result, n, None)
        record = 0 if spec.lockstep else 4 * n
        link_priority = None if opt.rt.fifo_priority is None else LINK_PRIORITY
        with DeviceProcess(spec.device, record=record, link_priority=link_priority) as dev:
            boards = dev.board_set(len(setup.joints), setup.physical_index, setup.encoder)
            target = Target(setup.scenario, opt, hand=setup.hand, reference=reference,
                            boards=boards)
            coupling = HybridCoupling(boards, target.plant, target.plant_state, H,
                                      window=DIVISOR)
            probe = DeviceProbe(boards, n, coupling)
            target.executive.add_boundary_hook(probe)
            result = _run(target, spec, duration_s)
            samples = dev.samples() if record else None
        run = _finger_run(setup, spec, target, result, n, probe)
        run.device_summary, run.device_samples = dev.summary, samples
        return run


def _run(target: Target, spec: RunSpec, duration_s: float) -> TargetResult:
    result = target.run(duration_s)
    fault = result.run.fault
    if fault is not None:
        raise RunFaultError(f"finger rig ({spec.label}): {fault.task} failed at tick "
                            f"{fault.tick}: {fault.message}\n{fault.traceback}")
    return result


def _finger_run(setup: FingerSetup, spec: RunSpec, target: Target, result: TargetResult,
                n: int, probe: DeviceProbe | None) -> FingerRun:
    if target.joint_names != setup.joints:
        raise AssertionError(f"the target's joints {target.joint_names} are not {setup.joints}")
    trace = finger_trace(target, n, probe)
    off = 0
    if setup.signals is not None:
        want = setup.signals.sampled(np.arange(trace.tc.size) * DIVISOR * H)
        off = int(np.sum(np.any(trace.reference != want, axis=1)))
    return FingerRun(spec, trace, result.run, result.lag, off)
