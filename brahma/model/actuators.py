"""The joint drive (spec §3): DC motor (Eq. 3.8-3.11), gearhead, rigid or flexible coupling
(Eq. 3.4-3.7, Fig. 5.21) and the ±10 V amplifier limit. All functions are vectorized: the
arguments may be scalars or arrays (one entry per joint).

Conventions (SI, motor-shaft quantities unless the name says joint):
- theta_m, omega_m: motor angle and rate; theta_c, omega_c: joint angle and rate; theta_m = eta
  theta_c for a rigid coupling (Eq. 3.6).
- Gearhead with a constant torque efficiency eps: the torque delivered to the joint side is
  eta * eps times the torque entering the gear at the motor shaft (`gear_output_torque`), so the
  load torque tau_c reflected back to the motor shaft is tau_c / (eta * eps). This is exact when
  the motor drives the joint, the controlled case. It is applied in both power-flow directions so
  that the model stays smooth (linearizable); a back-driven gear really loses torque the other
  way (eps * tau_c / eta), which a smooth model cannot express. eps = 1 gives the thesis's Eq. 3.4.
- The gearhead's own inertia is given at the motor shaft and adds to the rotor's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from brahma.model.params import Actuator

ArrayLike = float | np.ndarray


@dataclass(frozen=True)
class Drive:
    """The constants of one joint drive, taken from `HandModel.actuator` (spec §3)."""

    resistance: float  # ohm, Ra
    inductance: float  # H, L
    torque_constant: float  # N*m/A, Km
    back_emf_constant: float  # V*s/rad, Kb
    inertia: float  # kg*m^2, rotor + gearhead at the motor shaft (Dm of Eq. 3.4)
    viscous_friction: float  # N*m*s/rad at the motor shaft (Bm of Eq. 3.4)
    ratio: float  # eta
    efficiency: float  # eps, constant torque efficiency of the gearhead
    voltage_limit: float  # V
    coupling_stiffness: float  # N*m/rad, Kc (Fig. 5.21), at the joint
    coupling_damping: float  # N*m*s/rad, Bc

    @classmethod
    def from_actuator(cls, a: Actuator) -> Drive:
        m, g, c = a.motor, a.gearhead, a.coupling
        return cls(resistance=m.resistance, inductance=m.inductance,
                   torque_constant=m.torque_constant, back_emf_constant=m.back_emf_constant,
                   inertia=m.rotor_inertia + g.inertia, viscous_friction=m.viscous_friction,
                   ratio=g.ratio, efficiency=g.efficiency, voltage_limit=m.voltage_limit,
                   coupling_stiffness=c.stiffness, coupling_damping=c.damping)

    @property
    def electrical_damping(self) -> float:
        """Km*Kb/Ra (N*m*s/rad at the motor shaft): the back-EMF damping of the reduced armature."""
        return self.torque_constant * self.back_emf_constant / self.resistance

    @property
    def electrical_pole(self) -> float:
        """-Ra/L (rad/s): the armature's pole (Eq. 3.15), about -9600 rad/s for the RE 25."""
        return -self.resistance / self.inductance

    @property
    def transmission(self) -> float:
        """eta*eps: joint torque per motor-shaft torque through the gearhead."""
        return self.ratio * self.efficiency


def saturate(voltage: ArrayLike, drive: Drive) -> np.ndarray:
    """The amplifier limit: clip the armature voltage to ±voltage_limit (§4.7)."""
    return np.clip(voltage, -drive.voltage_limit, drive.voltage_limit)


def armature_current_rate(drive: Drive, voltage: ArrayLike, current: ArrayLike,
                          omega_m: ArrayLike) -> np.ndarray:
    """dIa/dt from Va = L dIa/dt + Ra Ia + Kb omega_m (Eq. 3.8-3.10)."""
    return (np.asarray(voltage) - drive.resistance * np.asarray(current)
            - drive.back_emf_constant * np.asarray(omega_m)) / drive.inductance


def motor_torque(drive: Drive, current: ArrayLike) -> np.ndarray:
    """tau_m = Km Ia (Eq. 3.11)."""
    return drive.torque_constant * np.asarray(current)


def reduced_current(drive: Drive, voltage: ArrayLike, omega_m: ArrayLike) -> np.ndarray:
    """The armature as a gain (§3.1.1, L -> 0 in Eq. 3.15): Ia = (Va - Kb omega_m)/Ra."""
    return (np.asarray(voltage) - drive.back_emf_constant * np.asarray(omega_m)) / drive.resistance


def reduced_motor_torque(drive: Drive, voltage: ArrayLike, omega_m: ArrayLike) -> np.ndarray:
    """tau_m = Km (Va - Kb omega_m)/Ra: Eq. 3.11 with the reduced armature."""
    return motor_torque(drive, reduced_current(drive, voltage, omega_m))


def gear_output_torque(drive: Drive, torque_in: ArrayLike) -> np.ndarray:
    """Torque at the joint side for a motor-shaft torque entering the gear: eta*eps*tau_in."""
    return drive.transmission * np.asarray(torque_in)


def coupling_torque(drive: Drive, theta_m: ArrayLike, omega_m: ArrayLike, theta_c: ArrayLike,
                    omega_c: ArrayLike) -> np.ndarray:
    """Flexible coupling (Fig. 5.21): tau_c = Kc (theta_m/eta - theta_c)
    + Bc (omega_m/eta - omega_c), the torque on the joint."""
    eta = drive.ratio
    return (drive.coupling_stiffness * (np.asarray(theta_m) / eta - np.asarray(theta_c))
            + drive.coupling_damping * (np.asarray(omega_m) / eta - np.asarray(omega_c)))


def motor_acceleration(drive: Drive, tau_m: ArrayLike, omega_m: ArrayLike,
                       tau_c: ArrayLike) -> np.ndarray:
    """Eq. 3.4 solved for the motor acceleration, with the load tau_c reflected through the
    gearhead (tau_c/(eta eps), module docstring): (tau_m - Bm omega_m - tau_c/(eta eps))/Dm."""
    return (np.asarray(tau_m) - drive.viscous_friction * np.asarray(omega_m)
            - np.asarray(tau_c) / drive.transmission) / drive.inertia


@dataclass(frozen=True)
class RigidReflection:
    """Eq. 3.6-3.7 written at the joint (theta_m = eta theta_c), multiplied through by eta*eps:

        (D_c(q) + diag(armature)) q'' + C_c q' + G_c + (beta + damping) q' = torque_gain * tau_m
    """

    armature: float  # eta^2 eps Dm, added to the joint-space mass matrix diagonal
    damping: float  # eta^2 eps Bm, added to the joint viscous friction beta
    torque_gain: float  # eta eps: joint torque per motor torque


def rigid_reflection(drive: Drive) -> RigidReflection:
    """The motor side of a rigid coupling reflected to the joint (Eq. 3.6-3.7)."""
    k = drive.ratio * drive.transmission
    return RigidReflection(armature=k * drive.inertia, damping=k * drive.viscous_friction,
                           torque_gain=drive.transmission)
