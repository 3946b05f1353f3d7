"""The target's default scenario (spec §4, §5.2): what runs and against which reference.

The thesis's tracking experiment: fingers III, IV and V (12 joints), the servo with integral
action (Eq. 4.4-4.7) whose gain K was designed by eigenstructure assignment (Eq. 4.12-4.15) for
the nominal set {-40 x12, -50 x12, -60 x12} (Eq. 4.16) on the linear model of the rigid-coupling,
reduced-armature plant, run against the steps of Eq. 4.17 (or a pulse, or the half-wave sine).
The target's plant defaults to the flexible coupling (Fig. 5.21), so the controller meets a plant
it was not designed for, as on the rig.

`Scenario` holds the choices (immutable); `reference_value` evaluates a reference at one time.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from brahma.blocks.reference import reference_of
from brahma.control.references import reference_value
from brahma.errors import ConfigError
from brahma.hil.defaults import BASE_RATE_HZ, CONTROLLER_DIVISOR
from brahma.hil.scenario_choices import INTEGRATORS, REFERENCE_KINDS

__all__ = ["EQ_4_17_FINGERS", "EQ_4_17_STEPS", "REFERENCE_KINDS", "Scenario", "reference_of",
           "reference_value", "scenario_for", "step_amplitudes"]

if TYPE_CHECKING:
    from brahma.hil.rig import Rig
    from brahma.hil.rig_blocks import BlockEntry

# Eq. 4.17, rad, one per joint in the order III theta3..theta6, IV theta3..theta6, V theta3..theta6
# (read from a mangled print; 0.31 and 0.61 are the uncertain entries, spec §4).
EQ_4_17_STEPS = (0.1, 0.2, 0.3, 0.4, 0.31, 0.5, 0.6, 0.7, 0.61, 0.8, 0.9, 1.0)
EQ_4_17_FINGERS = ("III", "IV", "V")


def step_amplitudes(joint_names: Sequence[str]) -> np.ndarray:
    """Eq. 4.17's step for each joint ("IV_theta5" -> the IV theta5 entry). Joints of fingers I
    and II, which the thesis did not run, take finger III's entries (project choice)."""
    out = np.empty(len(joint_names))
    for i, name in enumerate(joint_names):
        finger, _, joint = name.partition("_")
        k = "theta3 theta4 theta5 theta6".split().index(joint)
        f = EQ_4_17_FINGERS.index(finger) if finger in EQ_4_17_FINGERS else 0
        out[i] = EQ_4_17_STEPS[4 * f + k]
    return out


@dataclass(frozen=True)
class Scenario:
    """What the target runs. Defaults: the thesis's 3-finger servo experiment (module doc).

    fingers: a selection for `brahma.model.plant.resolve_fingers` ("III,IV,V", "all", ...).
    coupling, armature: the simulated plant's drive (the controller is always designed on the
        rigid, reduced-armature linear model, as the thesis did).
    eigenvalues: the closed-loop set of the design: a thesis set name ("nominal", "set1", ...)
        or the `brahma.control.eigsets` syntax.
    reference, t0, period, duty, omega: the initial reference (`reference_value`); amplitude
        None = Eq. 4.17 per joint (`step_amplitudes`).
    integrator, substeps: the plant's fixed-step method and substeps per base tick (None: the
        smallest count that keeps an explicit method inside its stability region, see
        `brahma.blocks.plant_node.stable_substeps`). Default "imex_midpoint", the integrator
        study's recommendation for the real-time loop (`brahma reproduce integrators`): one
        model evaluation per 1 ms step, stable on the flexible coupling; in the default
        closed loop it stays within 1e-3 rad of RK4 with 20 substeps.
    base_rate_hz, controller_divisor: plant at the base rate, controller every divisor-th tick
        (1 kHz and 4: the 4 ms of the thesis's generated code, Appendix C).
    blocks: extra blocks of the target's diagram (`brahma.hil.rig_blocks`, a rig's `blocks`).
    """

    fingers: str = "III,IV,V"
    coupling: str = "flexible"
    armature: str = "reduced"
    posture: str | None = None
    eigenvalues: str = "nominal"
    reference: str = "step"
    amplitude: tuple[float, ...] | None = None
    t0: float = 0.5
    period: float = 2.0
    duty: float = 0.5
    omega: float = 5.0
    integrator: str = "imex_midpoint"
    substeps: int | None = None
    base_rate_hz: float = BASE_RATE_HZ
    controller_divisor: int = CONTROLLER_DIVISOR
    blocks: tuple[BlockEntry, ...] = ()  # blocks added to the target's diagram (a rig's)

    def __post_init__(self) -> None:
        if self.reference not in REFERENCE_KINDS:
            raise ConfigError(f"reference: expected one of {', '.join(REFERENCE_KINDS)}, "
                              f"got {self.reference!r}")
        if self.integrator not in INTEGRATORS:
            raise ConfigError(f"integrator: expected one of {', '.join(INTEGRATORS)}, "
                              f"got {self.integrator!r}")
        if self.substeps is not None and (isinstance(self.substeps, bool)
                                          or not isinstance(self.substeps, int)
                                          or self.substeps < 1):
            raise ConfigError(f"substeps: expected a positive integer or None (auto), "
                              f"got {self.substeps!r}")
        if not (np.isfinite(self.base_rate_hz) and self.base_rate_hz > 0):
            raise ConfigError(f"base rate: expected a positive rate in Hz, got "
                              f"{self.base_rate_hz!r}")
        if isinstance(self.controller_divisor, bool) or not isinstance(
                self.controller_divisor, int) or self.controller_divisor < 1:
            raise ConfigError(f"controller divisor: expected a positive integer, got "
                              f"{self.controller_divisor!r}")
        for name in ("t0", "period", "duty", "omega"):
            v = getattr(self, name)
            if not np.isfinite(v) or v < 0 or (name != "t0" and v == 0):
                raise ConfigError(f"reference {name}: expected a finite "
                                  f"{'non-negative' if name == 't0' else 'positive'} value, "
                                  f"got {v!r}")
        if self.duty > 1:
            raise ConfigError(f"reference duty: expected a fraction in (0, 1], got {self.duty}")

    @property
    def base_period_s(self) -> float:
        return 1.0 / self.base_rate_hz

    @property
    def controller_period_s(self) -> float:
        """Ts of the discrete controller: 4 ms by default (Appendix C)."""
        return self.controller_divisor / self.base_rate_hz


def scenario_for(rig: Rig, **choices: Any) -> Scenario:
    """The target's scenario for `rig` (fingers, coupling, rates; other choices by keyword)."""
    return Scenario(fingers=",".join(rig.fingers), coupling=rig.coupling,
                    base_rate_hz=float(rig.base_hz), controller_divisor=rig.controller_divisor,
                    blocks=rig.blocks, **choices)
