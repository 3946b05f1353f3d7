"""A safety monitor for the controller's side of the rig: what the controller measures, checked
every controller period, and a trip that ends the run in the safe state (0 V at every DAC).

Checks, per joint, on the measured joint angle theta (from the counts) and the command u (V):
    joint_limit     theta outside [lower - margin, upper + margin] (the hand file's range of
                    motion): the joint is past its limit
    motor_angle     |theta_m| = |eta theta| > motor_angle_max (500 rad: the Appendix C
                    controller's safety reset, spec §6): a runaway motor
    frozen_encoder  theta unchanged for `frozen_periods` periods while |u| >= frozen_volts: a
                    stale or broken encoder (or a stalled motor) while it is driven
A trip raises `SafetyStopError` from an executive task; the executive records the fault and runs the
safe-state hooks, so the target's boards go to 0 V within the same tick.

    task = SafetyTask(SafetyLimits.from_hand(hand, joint_names, eta), source)
    executive.add_task(task, divisor=controller_divisor)   # after the controller task
    # or, for a `brahma.hil.target.Target`: hook_target(target)

`source()` returns (theta, u) of the controller's last step. In synchronous mode the task runs
right after the controller at the same tick, so it sees that step's values.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from brahma.errors import BrahmaError, ConfigError
from brahma.model.params import HandModel

APPENDIX_C_MOTOR_LIMIT = 500.0  # rad at the motor shaft (Appendix C: if |theta| > 500 reset)
Source = Callable[[], tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class SafetyLimits:
    """What the monitor checks (module docstring); arrays are per joint, SI units."""

    joint_names: tuple[str, ...]
    lower: np.ndarray  # rad
    upper: np.ndarray  # rad
    gear_ratio: float  # eta: motor turns per joint turn
    margin: float = 0.05  # rad beyond the range of motion before a trip
    motor_angle_max: float = APPENDIX_C_MOTOR_LIMIT  # rad at the motor shaft
    frozen_periods: int = 25  # controller periods (100 ms at 4 ms)
    frozen_volts: float = 2.0  # |u| at or above which a motor must move

    def __post_init__(self) -> None:
        m = len(self.joint_names)
        for name in ("lower", "upper"):
            a = np.array(getattr(self, name), dtype=float)
            if a.shape != (m,) or np.isnan(a).any():
                raise ConfigError(f"safety limits: {name} must be {m} numbers (one per joint), "
                                  f"got shape {a.shape}")
            a.flags.writeable = False
            object.__setattr__(self, name, a)
        if np.any(self.lower > self.upper):
            j = int(np.argmax(self.lower > self.upper))
            raise ConfigError(f"safety limits: joint {self.joint_names[j]}: lower "
                              f"{self.lower[j]} > upper {self.upper[j]}")
        for name in ("gear_ratio", "motor_angle_max", "frozen_volts"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"safety limits: {name} must be > 0, got {getattr(self, name)}")
        if not self.margin >= 0:
            raise ConfigError(f"safety limits: margin must be >= 0 rad, got {self.margin}")
        if not (isinstance(self.frozen_periods, int) and self.frozen_periods >= 1):
            raise ConfigError(f"safety limits: frozen_periods must be an int >= 1, "
                              f"got {self.frozen_periods!r}")

    @classmethod
    def from_hand(cls, hand: HandModel, joint_names: Sequence[str], **options: Any
                  ) -> SafetyLimits:
        """The hand file's joint ranges and gear ratio for these joints."""
        joints = {j.name: j for f in hand.fingers.values() for j in f.joints}
        missing = [n for n in joint_names if n not in joints]
        if missing:
            raise ConfigError(f"safety limits: no joint(s) {missing} in the hand file")
        sel = [joints[n] for n in joint_names]
        return cls(tuple(joint_names), np.array([j.lower for j in sel]),
                   np.array([j.upper for j in sel]), float(hand.actuator.gearhead.ratio),
                   **options)


@dataclass(frozen=True)
class SafetyTrip:
    """Why the monitor stopped the run."""

    check: str  # joint_limit | motor_angle | frozen_encoder
    joint: str
    value: float  # rad (angle) or periods (frozen)
    limit: float
    message: str


class SafetyStopError(BrahmaError):
    """Raised by the safety task: the run must end in the safe state. `trip` says why."""

    def __init__(self, trip: SafetyTrip) -> None:
        super().__init__(trip.message)
        self.trip = trip


@dataclass
class SafetyState:
    """Per run: the previous angles and, per joint, periods without movement while driven."""

    theta_prev: np.ndarray | None = None
    still: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    checks: int = 0
    trip: SafetyTrip | None = None


def create_state(limits: SafetyLimits) -> SafetyState:
    return SafetyState(still=np.zeros(len(limits.joint_names), dtype=np.int64))


def check(limits: SafetyLimits, state: SafetyState, theta: np.ndarray,
          u: np.ndarray) -> SafetyTrip | None:
    """One controller period's checks (module docstring); the first trip, or None."""
    theta, u = np.asarray(theta, dtype=float), np.asarray(u, dtype=float)
    names = limits.joint_names
    state.checks += 1
    bad = ~np.isfinite(theta)
    if bad.any():
        j = int(np.argmax(bad))
        return _trip(state, "joint_limit", names[j], float(theta[j]), float("nan"),
                     f"joint {names[j]}: measured angle is {theta[j]} (not finite)")
    lo, hi = limits.lower - limits.margin, limits.upper + limits.margin
    out = (theta < lo) | (theta > hi)
    if out.any():
        j = int(np.argmax(out))
        edge = lo[j] if theta[j] < lo[j] else hi[j]
        return _trip(state, "joint_limit", names[j], float(theta[j]), float(edge),
                     f"joint {names[j]} at {theta[j]:.4g} rad is past its limit "
                     f"[{limits.lower[j]:.4g}, {limits.upper[j]:.4g}] rad (margin "
                     f"{limits.margin:g} rad): safe stop")
    motor = np.abs(theta) * limits.gear_ratio
    over = motor > limits.motor_angle_max
    if over.any():
        j = int(np.argmax(over))
        return _trip(state, "motor_angle", names[j], float(motor[j]), limits.motor_angle_max,
                     f"motor of joint {names[j]} at {motor[j]:.4g} rad, beyond "
                     f"{limits.motor_angle_max:g} rad (Appendix C safety limit): safe stop")
    if state.theta_prev is not None:
        driven = np.abs(u) >= limits.frozen_volts
        frozen = driven & (theta == state.theta_prev)
        state.still = np.where(frozen, state.still + 1, 0)
        stuck = state.still >= limits.frozen_periods
        if stuck.any():
            j = int(np.argmax(stuck))
            return _trip(state, "frozen_encoder", names[j], float(state.still[j]),
                         float(limits.frozen_periods),
                         f"joint {names[j]}: encoder count unchanged for {state.still[j]} "
                         f"periods while driven at {u[j]:+.3g} V (|u| >= "
                         f"{limits.frozen_volts:g} V): stale encoder or stalled motor, "
                         f"safe stop")
    state.theta_prev = theta.copy()
    return None


def _trip(state: SafetyState, check_name: str, joint: str, value: float, limit: float,
          message: str) -> SafetyTrip:
    state.trip = SafetyTrip(check_name, joint, value, limit, message)
    return state.trip


class SafetyTask:
    """An executive task: `check` every period; a trip raises `SafetyStopError` (a fault: the
    executive's safe state follows)."""

    name = "safety"

    def __init__(self, limits: SafetyLimits, source: Source) -> None:
        self.limits, self.source = limits, source
        self.state = create_state(limits)
        self.last_tick = -1

    def step(self, tick: int, t: float) -> None:
        theta, u = self.source()
        self.last_tick = tick
        trip = check(self.limits, self.state, theta, u)
        if trip is not None:
            raise SafetyStopError(trip)


def controller_source(target: Any) -> Source:
    """(theta, u) of a target's controller block: the angles it measured and its commands (the
    local servo's, or for the rig's `RemoteController` the angles its counts mean and the
    voltages on the pins; the same ports)."""
    theta, u = target.signal("measured_angle"), target.signal("command")
    return lambda: (theta, u)


def hook_target(target: Any, **options: Any) -> SafetyTask:
    """Add a SafetyTask to a `brahma.hil.target.Target` (before its run; in a rig,
    `RigTarget.target`): the limits of its hand and joints, the controller's measured angles
    and commands, at the controller's rate. `options` are SafetyLimits fields (margin,
    motor_angle_max, frozen_periods, ...)."""
    limits = SafetyLimits.from_hand(target.hand, target.joint_names, **options)
    task = SafetyTask(limits, controller_source(target))
    target.executive.add_task(task, divisor=target.scenario.controller_divisor)
    return task
