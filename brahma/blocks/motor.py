"""The reduced DC motor as a block: DAC pin voltages in, shaft angles out (spec §3, §3.1.1; the
thesis's H1 "discretized motor model", Fig. 5.7).

    input   volts         armature voltages (V), held over the step
    outputs motor_angle   theta_m at the start of the step (rad)
            motor_rate    omega_m at the start of the step (rad/s)
            voltage       the voltage held over the step (V)
            motor_torque  tau_m = Km (V - Kb omega_m)/Ra (Eq. 3.11, reduced armature)
            shaft_angle   theta_m at the end of the step (`at_end`): what the encoders see next
Each motor's state x = [theta_m, omega_m] advances by x+ = Ad x + Bd V, the exact zero-order-hold
discretization of J theta_m'' = (Km/Ra) V - (b + Km Kb/Ra) theta_m' (the armature as a gain,
`brahma.control.appendix_c.reduced_motor`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from brahma.blocks.block import Block, Context
from brahma.model.actuators import Drive, reduced_motor_torque
from brahma.sim.integrators import zoh_matrices


@dataclass(frozen=True)
class DiscreteMotor:
    """The motor over one step h: x+ = Ad x + Bd V, x = [theta_m, omega_m]."""

    Ad: np.ndarray  # (2, 2)
    Bd: np.ndarray  # (2,)
    drive: Drive  # Km, Kb, Ra of the torque output
    h: float  # s


def discrete_motor(A: np.ndarray, B: np.ndarray, drive: Drive, h: float) -> DiscreteMotor:
    """The ZOH discretization of the continuous (A, B) (state [theta_m, omega_m], input V)."""
    Ad, Bd = zoh_matrices(A, B, h)
    return DiscreteMotor(Ad, Bd[:, 0].copy(), drive, h)


class MotorBlock(Block):
    """One `DiscreteMotor` per signal (module docstring); one step per base tick."""

    def __init__(self, motor: DiscreteMotor, signals: tuple[str, ...],
                 name: str = "motor") -> None:
        super().__init__(name, 1)
        self.motor = motor
        s = signals
        self.declare_input("volts", len(s), "V", s, doc="DAC pin voltages")
        self.declare_output("motor_angle", len(s), "rad", s, doc="motor-shaft angles theta_m")
        self.declare_output("motor_rate", len(s), "rad/s", s, doc="motor-shaft rates omega_m")
        self.declare_output("voltage", len(s), "V", s, doc="armature voltages held")
        self.declare_output("motor_torque", len(s), "N*m", s,
                            doc="motor torques Km (V - Kb omega_m)/Ra (Eq. 3.11)")
        self.declare_output("shaft_angle", len(s), "rad", s, at_end=True,
                            doc="motor-shaft angles at the end of the step (to the encoders)")

    def create_state(self) -> np.ndarray:
        return np.zeros((self.inputs[0].size, 2))  # at rest at theta_m = 0

    def step(self, ctx: Context, x: np.ndarray) -> None:
        m, (volts,), y = self.motor, ctx.u, ctx.y
        y[0][:] = x[:, 0]
        y[1][:] = x[:, 1]
        y[2][:] = volts
        y[3][:] = reduced_motor_torque(m.drive, volts, x[:, 1])
        for i, v in enumerate(volts.tolist()):
            x[i] = m.Ad @ x[i] + m.Bd * v
        y[4][:] = x[:, 0]
