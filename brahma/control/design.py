"""The target's servo gain, designed as the thesis did (§4): linearize the rigid-coupling,
reduced-armature plant of the selected fingers at rest (Eq. 4.1-4.2), augment it with the
integrators (Eq. 4.5) and assign the closed-loop eigenvalues by the null-space method
(Eq. 4.12-4.15)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from brahma.control.augmented import AugmentedSystem
from brahma.control.eigsets import THESIS_EIGENVALUE_SETS, parse_eigenvalues
from brahma.control.linear_model import LinearModel
from brahma.control.linearize import linearize
from brahma.control.servo_design import servo_gain
from brahma.errors import ConfigError
from brahma.model.params import HandModel
from brahma.model.plant import PlantModel, build_plant


@dataclass(frozen=True)
class GainDesign:
    """K (m x 3m, u = K [x; z], x = [joint angles; joint rates]), the tracked outputs E (m x 2m),
    the requested eigenvalues, cond(V) of the assignment and the design's linear model."""

    K: np.ndarray
    E: np.ndarray
    eigenvalues: np.ndarray
    cond_V: float
    residual: float  # of the assignment, EigenstructureDesign.residual
    linear: LinearModel
    plant: PlantModel
    augmented: AugmentedSystem


def eigenvalue_set(text: str, m: int) -> np.ndarray:
    """The 3m closed-loop eigenvalues of an m-joint servo. A thesis set name ("nominal",
    "set1", ...) means each of its distinct values m times (the thesis's 12 of each for m = 12,
    spec §4); anything else is parsed by `brahma.control.eigsets` and must have 3m entries."""
    try:
        if text.strip() in THESIS_EIGENVALUE_SETS:
            distinct = np.unique(parse_eigenvalues(text).real)
            return np.repeat(distinct, m).astype(complex)
        lam = parse_eigenvalues(text)
    except ValueError as exc:
        raise ConfigError(f"eigenvalues: {exc}") from None
    if lam.size != 3 * m:
        raise ConfigError(f"eigenvalues: the servo of {m} joints has {3 * m} closed-loop "
                          f"eigenvalues (2 x {m} states + {m} integrators), got {lam.size}")
    return lam


def design_gain(hand: HandModel, fingers: str, eigenvalues: str = "nominal",
                posture: str | None = None) -> GainDesign:
    """K for the fingers' servo (module docstring)."""
    plant = build_plant(hand, fingers, coupling="rigid", armature="reduced", posture=posture)
    lin = linearize(plant).model
    L = plant.layout
    if (L.q, L.v) != (slice(0, L.nj), slice(L.nj, 2 * L.nj)) or lin.n != 2 * L.nj:
        raise AssertionError("the design model's state must be [joint angles; joint rates]")
    aug, design = servo_gain(lin, eigenvalue_set(eigenvalues, L.nj))
    return GainDesign(K=design.K, E=lin.E, eigenvalues=design.eigenvalues, cond_V=design.cond_V,
                      residual=design.residual, linear=lin, plant=plant, augmented=aug)
