"""The plant side of the rig as a ported system: the simulated fingers with their drives.

    input  "volts"        the armature voltages, as read at the DAC's output pins (V);
    output "motor_angle"  the motor-shaft angles (rad) that the encoders see; `counts` gives
                          the encoder counts of them (floor quantization, brahma.io.encoder).
The continuous plant (`brahma.model.plant`) advances by one base tick per `step` with the
voltage held (zero-order hold), by a fixed-step method of `brahma.sim.integrators` with
`substeps` inner steps. Like the controller side it knows nothing of boards or transports.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from brahma.errors import BrahmaError, ConfigError
from brahma.io.encoder import EncoderModel, angle_to_counts
from brahma.model import actuators as act
from brahma.model import plant as pl
from brahma.sim.integrators import FixedStep, make_integrator

# |lambda h| the explicit methods are held to (their real-axis stability limits: Euler 2,
# RK4 2.785); the margin covers the posture dependence of the fastest mode.
_STABLE_LAMBDA_H = {"euler": 1.8, "semi_implicit_euler": 1.8, "rk4": 2.5}


class PlantDivergedError(BrahmaError):
    """The plant state became non-finite: the integrator is unstable at this step."""


def stable_substeps(model: pl.PlantModel, h: float, method: str) -> int:
    """Substeps per tick h that keep an explicit method stable on the plant linearized at rest:
    the smallest n with rho(A) h / n <= the method's bound (_STABLE_LAMBDA_H). The others
    (zoh, zoh_implicit, imex_*) get 1: their stability is not bounded by rho(A) h (the
    integrator study, `brahma reproduce integrators`, shows where each is stable)."""
    if method not in _STABLE_LAMBDA_H:
        return 1
    x = pl.rest_state(model)
    A, _ = pl.jacobians(model, model.create_data(), x, np.zeros(model.n_inputs))
    rho = float(np.max(np.abs(np.linalg.eigvals(A))))
    return max(1, math.ceil(rho * h / _STABLE_LAMBDA_H[method]))


@dataclass
class PlantNodeState:
    """Per-run state: the system workspace, its integrator, the state x and the held input."""

    system: pl.PlantSystem
    integrator: FixedStep
    x: np.ndarray
    volts: np.ndarray  # the input held over the current step


class PlantNode:
    """The plant behind DAC voltages and encoder angles (module docstring)."""

    def __init__(self, model: pl.PlantModel, h: float, method: str = "imex_midpoint",
                 substeps: int | None = None) -> None:
        if not (np.isfinite(h) and h > 0):
            raise ConfigError(f"plant step: expected a positive step in s, got {h!r}")
        self.model = model
        self.h = float(h)
        self.method = method
        self.substeps = stable_substeps(model, h, method) if substeps is None else substeps
        self.encoder = EncoderModel.from_actuator(model.hand.actuator)
        self.m = model.n_inputs

    @property
    def input_ports(self) -> dict[str, int]:
        return {"volts": self.m}

    @property
    def output_ports(self) -> dict[str, int]:
        return {"motor_angle": self.m}

    def create_state(self, q0: np.ndarray | None = None) -> PlantNodeState:
        """At rest at joint angles q0 (default 0), no input."""
        system = pl.PlantSystem(self.model)
        integ = make_integrator(system, self.method, self.h, self.substeps)
        return PlantNodeState(system=system, integrator=integ, x=system.rest_state(q0),
                              volts=np.zeros(self.m))

    def step(self, state: PlantNodeState, t: float, volts: np.ndarray) -> None:
        """Advance x from t to t + h with `volts` held; raises PlantDivergedError on a non-finite
        state (the run's fault then drives the outputs to their safe state)."""
        state.volts[:] = volts
        state.integrator.step(t, state.x, state.volts)
        if not np.all(np.isfinite(state.x)):
            raise PlantDivergedError(
                f"plant state not finite after t = {t + self.h:.4f} s: {self.method} with "
                f"{self.substeps} substep(s) of {self.h / self.substeps * 1e3:.3g} ms is "
                "unstable for this plant; use more substeps (or the default, auto)")

    # outputs
    def joint_angles(self, state: PlantNodeState) -> np.ndarray:
        return state.x[self.model.layout.q]

    def motor_angles(self, state: PlantNodeState) -> np.ndarray:
        return pl.output(self.model, "motor_angle", state.x)

    def counts(self, state: PlantNodeState) -> np.ndarray:
        """Absolute encoder counts of the motor shafts (the boards' counters are relative)."""
        return angle_to_counts(self.encoder, self.motor_angles(state))

    def applied_volts(self, state: PlantNodeState) -> np.ndarray:
        """The voltage the armatures see (the held input after the ±10 V amplifier limit)."""
        return pl.applied_input(self.model, state.volts)

    def motor_torques(self, state: PlantNodeState) -> np.ndarray:
        """tau_m = Km Ia (Eq. 3.11) at the current state and held input."""
        current = pl.output(self.model, "armature_current", state.x, state.volts)
        return act.motor_torque(self.model.drive, current)
