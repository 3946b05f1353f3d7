"""The controller side of the rig as a ported system: what runs on the target hardware.

It sees only what real hardware gives it (spec §6, Appendix C):
    input  "counts"     the quadrature counters' signed 24-bit readings, one per joint motor;
    input  "theta_ref"  the joint references (rad);
    output "dac_codes"  the IP220 codes of the armature voltages, one per joint motor.
Per sample (Ts = 4 ms by default):
    counts -> unwrapped counts (24-bit wraps followed)      -> motor angle (x 2 pi / 2000)
           -> joint angle theta = theta_m / eta  (the rigid-gear view; the encoder is on the motor)
    rate   omega = (theta - theta_prev) / Ts                 (backward difference, Appendix C)
    u      = sat(K [x; z]),  x = [theta; omega],  z' = theta_ref - theta  (Eq. 4.4-4.7, ±10 V)
    codes  = the DAC's volts_to_code(u)                      (12-bit offset binary, brahma.io)
State (`ServoNodeState`): the servo integrators, the previous angle, the counter unwrapper.
Nothing here knows about boards, threads or the network, so the same object runs against the
simulated boards in one process or behind the link in a separate controller node.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from brahma.control.servo import Integrator, ServoController, ServoState
from brahma.errors import ConfigError
from brahma.io.codes import IP_BIPOLAR_10V_12BIT, BipolarConverter
from brahma.io.counter import COUNTER_BITS, CountsUnwrapper
from brahma.io.encoder import EncoderModel


@dataclass
class ServoNodeState:
    """Per-run state and the last sample's signals (overwritten every step)."""

    servo: ServoState
    unwrapper: CountsUnwrapper
    first: bool  # the next sample is the first since reset (no previous angle yet)
    theta_prev: np.ndarray
    theta: np.ndarray  # measured joint angles (rad)
    omega: np.ndarray  # their backward-difference rates (rad/s)
    x: np.ndarray  # [theta; omega]
    error: np.ndarray  # theta_ref - theta (rad)
    u: np.ndarray  # commanded armature voltages after saturation (V)
    codes: np.ndarray  # DAC codes (int64)


class ServoNode:
    """The servo controller behind counter readings and DAC codes (module docstring)."""

    def __init__(self, K: np.ndarray, E: np.ndarray, encoder: EncoderModel, Ts: float, *,
                 converter: BipolarConverter = IP_BIPOLAR_10V_12BIT, u_max: float = 10.0,
                 integrator: Integrator = "forward_euler",
                 counter_bits: int = COUNTER_BITS) -> None:
        self.servo = ServoController(K, E, u_max=u_max, Ts=Ts, integrator=integrator)
        if self.servo.n != 2 * self.servo.m:
            raise ConfigError(f"servo node: the controller's state must be [angles; rates] of "
                              f"its {self.servo.m} joints, got n = {self.servo.n}")
        self.m = self.servo.m
        self.encoder = encoder
        self.converter = converter
        self.Ts = float(Ts)
        self.counter_bits = counter_bits
        # counts -> joint angle: 2 pi / (counts per motor turn) / eta
        self.rad_per_count = encoder.rad_per_count / encoder.gear_ratio

    @property
    def input_ports(self) -> MappingProxyType:
        return MappingProxyType({"counts": self.m, "theta_ref": self.m})

    @property
    def output_ports(self) -> MappingProxyType:
        return MappingProxyType({"dac_codes": self.m})

    @property
    def state_sizes(self) -> MappingProxyType:
        return MappingProxyType({"z": self.m, "theta_prev": self.m})

    def set_gains(self, K: np.ndarray, *, bumpless: bool = False,
                  state: ServoNodeState | None = None) -> None:
        """Swap K (validated). bumpless False: the integrators are kept. bumpless True: they
        are re-initialized so that the command at the last sample's x = [theta; omega] is the
        same with the new K (`ServoController.set_gains`); needs the run's `state`."""
        if not bumpless:
            self.servo.set_gains(K)
            return
        if state is None:
            raise ConfigError("set_gains(bumpless=True) needs the node's run state")
        self.servo.set_gains(K, bumpless=True, state=state.servo, x=state.x)

    def create_state(self) -> ServoNodeState:
        m = self.m
        return ServoNodeState(
            servo=self.servo.create_state(), unwrapper=CountsUnwrapper(m, self.counter_bits),
            first=True, theta_prev=np.zeros(m), theta=np.zeros(m), omega=np.zeros(m),
            x=np.zeros(2 * m), error=np.zeros(m), u=np.zeros(m),
            codes=np.full(m, self.converter.zero_code, dtype=np.int64))

    def reset(self, state: ServoNodeState) -> None:
        """Clear the integrators; the next sample restarts the rate estimate (Appendix C)."""
        self.servo.reset(state.servo)
        state.first = True

    def step(self, state: ServoNodeState, counts: np.ndarray, theta_ref: np.ndarray,
             enabled: bool = True) -> np.ndarray:
        """One sample: counter readings and references in, DAC codes out (`state.codes`).

        `enabled` False (the output enable off) writes 0 V and holds the servo in reset, so
        switching it back on starts without a wound-up integrator."""
        counts = np.asarray(counts)
        if counts.shape != (self.m,) or counts.dtype.kind not in "iu":
            raise ConfigError(f"servo node: counts must be {self.m} integer counter readings, "
                              f"got {counts.dtype} of shape {counts.shape}")
        if state.first:
            state.unwrapper.reset(counts)
        unwrapped = state.unwrapper.update(counts)
        m = self.m
        np.multiply(unwrapped, self.rad_per_count, out=state.theta)
        if state.first:
            state.theta_prev[:] = state.theta
            state.first = False
        np.subtract(state.theta, state.theta_prev, out=state.omega)
        state.omega /= self.Ts
        state.theta_prev[:] = state.theta
        state.x[:m] = state.theta
        state.x[m:] = state.omega
        np.subtract(theta_ref, state.theta, out=state.error)
        if enabled:
            state.u[:] = self.servo.step(state.servo, state.x, theta_ref)
        else:
            self.servo.reset(state.servo)
            state.u[:] = 0.0
        state.codes[:] = self.converter.volts_to_code(state.u)
        return state.codes
