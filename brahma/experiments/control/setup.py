"""Chapter 4 set-up: the 3-finger model, its linearization, the designs and the scenario table.

The model (§4): fingers III, IV and V (12 joints, 24 states, 12 voltage inputs), rigid
coupling, reduced armature, hand vertical; linearized at rest at θ = 0 (`linearize`). The gains
are the target's design (`brahma.control.design.design_gain`: eigenstructure assignment on the
augmented system, Eq. 4.5, 4.12-4.15) for this model.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from brahma.control.augmented import AugmentedSystem, augment_model
from brahma.control.design import GainDesign, design_gain
from brahma.control.eigsets import THESIS_EIGENVALUE_SETS
from brahma.control.linearize import Linearization, linearize
from brahma.control.references import half_wave_sine, pulse, step
from brahma.model import plant as pl
from brahma.model.params import HandModel, load_hand

FINGERS = ("III", "IV", "V")
FINGER_SELECTION = ",".join(FINGERS)
POSTURE = "vertical"
U_MAX = 10.0  # V, §4.7
NMM = 1e3  # N*m -> N*mm

# Eq. 4.17 as printed (reversed by the PDF extraction): {1;9,0;8,0;16,0;7,0;6,0;5,0;13,0;4,0;
# 3,0;2,0;1,0}. Read backwards: 0.1 0.2 0.3 0.4 0.31 0.5 0.6 0.7 0.61 0.8 0.9 1.0 rad. The
# entries "13,0" and "16,0" (joints 5 and 9, IV_theta3 and V_theta3) are uncertain: they break
# the 0.1 steps of the others (0.31 and 0.61 could be 0.13/0.16 or misprints).
STEP_EQ_4_17 = (0.1, 0.2, 0.3, 0.4, 0.31, 0.5, 0.6, 0.7, 0.61, 0.8, 0.9, 1.0)
STEP_UNCERTAIN = (4, 8)  # indices into STEP_EQ_4_17
# A closing ("grasp") move, the project's choice, larger than Eq. 4.17: abduction 0, MCP 1.2,
# PIP 1.5, DIP 1.0 rad on fingers III and IV; the thumb 0.3, 0.8, 1.0, 0.8 rad.
GRASP = (0.0, 1.2, 1.5, 1.0, 0.0, 1.2, 1.5, 1.0, 0.3, 0.8, 1.0, 0.8)

SINE_OMEGA = 5.0  # rad/s (§4.5)
PULSE_PERIOD = 1.0  # s, 50 % duty: not given by the thesis (project choice)
SET_T0 = 0.5  # s, the inputs of §4.6 are applied at 0.5 s


@dataclass(frozen=True)
class Reference:
    """θ_ref(t) (vectorized: t (N,) -> (N, m)) and the times where it is not smooth."""

    values: Callable[[np.ndarray], np.ndarray]
    breakpoints: tuple[float, ...]

    def __call__(self, t) -> np.ndarray:
        return self.values(np.atleast_1d(np.asarray(t, dtype=float)))


@dataclass(frozen=True)
class Scenario:
    """One row of the scenario table: reference, eigenvalue set, horizon and the windows in
    which a settling time is measured ((t_start, t_end, initial, final) with joint vectors)."""

    name: str
    title: str
    kind: str  # "step" | "pulse" | "sine"
    eig_set: str
    amplitude: tuple[float, ...]
    t0: float
    horizon: float

    def reference(self) -> Reference:
        a = np.array(self.amplitude)
        if self.kind == "step":
            return Reference(lambda t: step(t, a, self.t0), (self.t0,))
        if self.kind == "pulse":
            edges = np.arange(self.t0, self.horizon, PULSE_PERIOD / 2)
            return Reference(lambda t: pulse(t, a, PULSE_PERIOD, 0.5, self.t0),
                             tuple(float(e) for e in edges))
        if self.kind == "sine":
            kinks = np.arange(self.t0, self.horizon, np.pi / SINE_OMEGA)
            return Reference(lambda t: half_wave_sine(t, a, SINE_OMEGA, self.t0).position,
                             tuple(float(k) for k in kinks))
        raise ValueError(f"unknown scenario kind {self.kind!r}")

    def settling_windows(self) -> list[tuple[float, float, np.ndarray, np.ndarray]]:
        a = np.array(self.amplitude)
        if self.kind == "step":
            return [(self.t0, self.horizon, np.zeros_like(a), a)]
        if self.kind == "pulse":
            half = PULSE_PERIOD / 2
            return [(self.t0, self.t0 + half, np.zeros_like(a), a),
                    (self.t0 + half, self.t0 + 2 * half, a, np.zeros_like(a))]
        return []


SCENARIOS = MappingProxyType({s.name: s for s in (
    Scenario("step", "Step of Eq. 4.17, nominal set (Fig. 4.3-4.8)", "step", "nominal",
             STEP_EQ_4_17, 0.1, 1.0),
    Scenario("pulse", "Pulse of the Eq. 4.17 amplitudes, period 1 s (Fig. 4.9-4.14)", "pulse",
             "nominal", STEP_EQ_4_17, 0.1, 2.0),
    Scenario("sine", "Half-wave sine, 5 rad/s, Eq. 4.17 amplitudes (Fig. 4.15-4.20)", "sine",
             "nominal", STEP_EQ_4_17, 0.1, 2.6),
    Scenario("set1", "Step at 0.5 s, set 1 {-20, -30, -40}x12 (Fig. 4.21)", "step", "set1",
             STEP_EQ_4_17, SET_T0, 1.5),
    Scenario("set2", "Step at 0.5 s, set 2 {-40, -50, -60}x12 (Fig. 4.22)", "step", "set2",
             STEP_EQ_4_17, SET_T0, 1.5),
    Scenario("set3", "Step at 0.5 s, set 3 {-60, -70, -80}x12 (Fig. 4.23)", "step", "set3",
             STEP_EQ_4_17, SET_T0, 1.5),
    Scenario("grasp", "Grasp step (project's larger move), nominal set", "step", "nominal",
             GRASP, 0.1, 1.0),
)})

THESIS = MappingProxyType({
    "step_settling_below_s": 0.30, "step_overshoot": 0.0, "step_peak_torque_Nmm": 470.0,
    "step_peak_rate_rad_s": 11.5, "step_saturation_exceeded": True,
    "pulse_settling_s": 0.2, "pulse_saturation_exceeded": True,
    "sine_lag_s": 0.1, "sine_saturation_exceeded": False,
    "set_settling_s": {"set1": 0.35, "set2": 0.19, "set3": 0.13},
    "set_expected_s": {"set1": 0.315, "set2": 0.16, "set3": 0.105},
    "motor_rating": "500 N*mm at 40 rad/s (gearhead output)",
})


@dataclass(frozen=True)
class ControlSetup:
    """The plants (voltage limit off and on), the linearization, Eq. 4.5 and the designs."""

    hand: HandModel
    plant: pl.PlantModel  # saturate=False
    plant_sat: pl.PlantModel  # saturate=True (±10 V inside the plant as well)
    lin: Linearization
    aug: AugmentedSystem
    designs: MappingProxyType  # eigenvalue-set name -> GainDesign
    z0: MappingProxyType  # set name -> integrator preload holding u0 at rest (K2 z0 = u0)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.plant.joint_names

    def design(self, name: str) -> GainDesign:
        return self.designs[name]

    def eigenvalue_error(self, name: str) -> float:
        """max |λ(A' + B'K) − λ requested| (rad/s) of a design on Eq. 4.8's closed loop: that K
        assigns the set (Eq. 4.12-4.15), checked from K alone."""
        d = self.designs[name]
        got = np.sort_complex(np.linalg.eigvals(self.aug.A + self.aug.B @ d.K))
        return float(np.max(np.abs(got - np.sort_complex(d.eigenvalues))))

    def joint_label(self, i: int) -> str:
        finger, joint = self.joint_names[i].split("_")
        return f"{finger} θ{joint[-1]}"


def design(hand: HandModel, eigenvalues: str) -> GainDesign:
    """The servo gain of the §4 model for an eigenvalue set (a thesis set name or the
    `brahma.control.eigsets` syntax)."""
    return design_gain(hand, FINGER_SELECTION, eigenvalues, POSTURE)


def build_setup(hand: HandModel | None = None) -> ControlSetup:
    """Build the §4 model and the designs of the four eigenvalue sets."""
    hand = hand or load_hand()
    kwargs = dict(coupling="rigid", armature="reduced", posture=POSTURE)
    plant = pl.build_plant(hand, FINGERS, saturate=False, **kwargs)
    plant_sat = pl.build_plant(hand, FINGERS, saturate=True, **kwargs)
    lin = linearize(plant)
    aug = augment_model(lin.model)
    designs, z0 = {}, {}
    n = lin.model.n
    for name in THESIS_EIGENVALUE_SETS:
        d = design(hand, name)
        designs[name] = d
        z0[name] = np.linalg.solve(d.K[:, n:], lin.u0)
    return ControlSetup(hand, plant, plant_sat, lin, aug, MappingProxyType(designs),
                        MappingProxyType(z0))
