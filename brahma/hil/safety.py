"""A safety monitor for the controller's side of the rig: what the controller measures, checked
every controller period, and a trip that ends the run in the safe state (0 V at every DAC).

Checks, per joint, on the measured joint angle theta (from the counts), the command u (V) and
the reference theta_ref (rad):
    joint_limit     theta outside [lower - margin, upper + margin] (the hand file's range of
                    motion): the joint is past its limit
    speed           |theta - theta_prev| / Ts > speed_max: a joint moving faster than the rig
                    allows (a runaway before it reaches a limit)
    motor_angle     |theta_m| = |eta theta| > motor_angle_max (500 rad: the Appendix C
                    controller's safety reset, spec §6): a runaway motor
    tracking_error  |theta_ref - theta| > tracking_error_max for `tracking_periods` periods in
                    a row while driven (u != 0): the loop does not follow its reference (a
                    wrong gain, a sign error); a joint held at 0 V (a watchdog hold, an
                    E-stop, the output disabled) is not following anything
    frozen_encoder  theta unchanged for `frozen_periods` periods while |u| >= frozen_volts: a
                    stale or broken encoder (or a stalled motor) while it is driven
The checks run while the outputs drive the plant (any command u != 0): with every output at 0 V
(a watchdog hold, an E-stop, the output disabled) a joint that moves is moved by gravity or by
the plant, not by the controller, and the monitor has nothing to stop (under the degrade policy
such a run goes on). A trip raises `SafetyStopError` from the controller task; the executive
records the fault and runs the safe-state hooks, so the target's boards go to 0 V within the
same tick.

    block = SafetyBlock(SafetyLimits.from_hand(hand, joint_names, period_s=Ts), divisor)
    # in the target's diagram after the controller (brahma.hil.target.Target(safety=limits));
    # a rig's [safety] table sets the limits (brahma.hil.rig), and `brahma run` always has it
    task = SafetyTask(limits, source)      # or as an executive task of its own: hook_target

`source()` returns (theta, u) of the controller's last step. In synchronous mode the task runs
right after the controller at the same tick, so it sees that step's values.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from brahma.blocks.block import Block, Context
from brahma.errors import BrahmaError, ConfigError
from brahma.model.params import HandModel

APPENDIX_C_MOTOR_LIMIT = 500.0  # rad at the motor shaft (Appendix C: if |theta| > 500 reset)
# A joint faster than this is running away: the motor's no-load speed at 10 V through the 19:1
# gearhead is about 40 rad/s at the joint; the thesis's steps move the joints at a few rad/s.
# The check is a rig's choice (`speed_max_rad_s`; the bundled simulated rigs set it): a device
# node's counts that arrive in bursts on a loaded machine read as 38-68 rad/s over one period
# (measured here, hybrid rig), so it is off (inf) by default.
SPEED_MAX = 20.0  # rad/s, what the sil and classical rigs set
# An error this large for `tracking_periods` is not a transient of the thesis's steps (the
# largest step of Eq. 4.17 is below 0.6 rad).
TRACKING_ERROR_MAX = 1.0  # rad
Source = Callable[[], tuple[np.ndarray, np.ndarray, np.ndarray]]  # theta, u, theta_ref


@dataclass(frozen=True)
class SafetyLimits:
    """What the monitor checks (module docstring); arrays are per joint, SI units."""

    joint_names: tuple[str, ...]
    lower: np.ndarray  # rad
    upper: np.ndarray  # rad
    gear_ratio: float  # eta: motor turns per joint turn
    # rad beyond the range of motion before a trip: a hybrid rig's device joint held at its
    # lower limit (theta5 = 0) sagged 0.07 rad below it under gravity while driven (measured)
    margin: float = 0.1
    motor_angle_max: float = APPENDIX_C_MOTOR_LIMIT  # rad at the motor shaft
    frozen_periods: int = 25  # controller periods (100 ms at 4 ms)
    frozen_volts: float = 2.0  # |u| at or above which a motor must move
    period_s: float = 0.004  # Ts, the controller period the checks run at
    speed_max: float = float("inf")  # rad/s at the joint (inf: no speed check)
    tracking_error_max: float = TRACKING_ERROR_MAX  # rad
    tracking_periods: int = 50  # controller periods in a row (200 ms at 4 ms)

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
        for name in ("gear_ratio", "motor_angle_max", "frozen_volts", "period_s", "speed_max",
                     "tracking_error_max"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"safety limits: {name} must be > 0, got {getattr(self, name)}")
        if not self.margin >= 0:
            raise ConfigError(f"safety limits: margin must be >= 0 rad, got {self.margin}")
        for name in ("frozen_periods", "tracking_periods"):
            v = getattr(self, name)
            if isinstance(v, bool) or not (isinstance(v, int) and v >= 1):
                raise ConfigError(f"safety limits: {name} must be an int >= 1, got {v!r}")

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

    check: str  # joint_limit | speed | motor_angle | tracking_error | frozen_encoder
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
    off_track: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    checks: int = 0
    trip: SafetyTrip | None = None


def create_state(limits: SafetyLimits) -> SafetyState:
    m = len(limits.joint_names)
    return SafetyState(still=np.zeros(m, dtype=np.int64), off_track=np.zeros(m, dtype=np.int64))


def check(limits: SafetyLimits, state: SafetyState, theta: np.ndarray,
          u: np.ndarray, theta_ref: np.ndarray | None = None) -> SafetyTrip | None:
    """One controller period's checks (module docstring); the first trip, or None. Without
    `theta_ref` the tracking check is skipped."""
    theta, u = np.asarray(theta, dtype=float), np.asarray(u, dtype=float)
    names = limits.joint_names
    state.checks += 1
    if not np.any(u != 0.0):  # nothing driven (module docstring): restart the rate and counts
        state.theta_prev = None
        state.still[:] = 0
        state.off_track[:] = 0
        return None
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
        speed = np.abs(theta - state.theta_prev) / limits.period_s
        fast = speed > limits.speed_max
        if fast.any():
            j = int(np.argmax(fast))
            return _trip(state, "speed", names[j], float(speed[j]), limits.speed_max,
                         f"joint {names[j]} moving at {speed[j]:.4g} rad/s, beyond "
                         f"{limits.speed_max:g} rad/s: safe stop")
    if theta_ref is not None:
        err = np.abs(np.asarray(theta_ref, dtype=float) - theta)
        state.off_track = np.where((err > limits.tracking_error_max) & (u != 0.0),
                                   state.off_track + 1, 0)
        lost = state.off_track >= limits.tracking_periods
        if lost.any():
            j = int(np.argmax(lost))
            return _trip(state, "tracking_error", names[j], float(err[j]),
                         limits.tracking_error_max,
                         f"joint {names[j]}: tracking error {err[j]:.4g} rad above "
                         f"{limits.tracking_error_max:g} rad for {state.off_track[j]} periods: "
                         "the loop does not follow its reference, safe stop")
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
        theta, u, theta_ref = self.source()
        self.last_tick = tick
        trip = check(self.limits, self.state, theta, u, theta_ref)
        if trip is not None:
            raise SafetyStopError(trip)


class SafetyBlock(Block):
    """The monitor as a block of the controller task, after the controller: its inputs are
    the controller's measured angles and commands and the reference; a trip raises
    `SafetyStopError` (the run's fault: 0 V within the tick). `state` of the diagram is the
    monitor's `SafetyState` (its trip, its checks)."""

    def __init__(self, limits: SafetyLimits, divisor: int, name: str = "safety") -> None:
        super().__init__(name, divisor)
        m, j = len(limits.joint_names), limits.joint_names
        self.declare_input("theta", m, "rad", j)
        self.declare_input("u", m, "V", j)
        self.declare_input("theta_ref", m, "rad", j)
        self.limits = limits

    def create_state(self) -> SafetyState:
        return create_state(self.limits)

    def step(self, ctx: Context, state: SafetyState) -> None:
        trip = check(self.limits, state, ctx.u[0], ctx.u[1], ctx.u[2])
        if trip is not None:
            raise SafetyStopError(trip)


def controller_source(target: Any) -> Source:
    """(theta, u, theta_ref) of a target's controller block: the angles it measured and its
    commands (the local servo's, or for the rig's `RemoteController` the angles its counts
    mean and the voltages on the pins; the same ports), and the reference."""
    theta, u = target.signal("measured_angle"), target.signal("command")
    ref = target.signal("reference")
    return lambda: (theta, u, ref)


def hook_target(target: Any, **options: Any) -> SafetyTask:
    """Add a SafetyTask to a `brahma.hil.target.Target` (before its run; in a rig,
    `RigTarget.target`): the limits of its hand and joints, the controller's measured angles
    and commands, at the controller's rate. `options` are SafetyLimits fields (margin,
    motor_angle_max, frozen_periods, ...)."""
    options.setdefault("period_s", target.scenario.controller_period_s)
    limits = SafetyLimits.from_hand(target.hand, target.joint_names, **options)
    task = SafetyTask(limits, controller_source(target))
    target.executive.add_task(task, divisor=target.scenario.controller_divisor)
    return task
