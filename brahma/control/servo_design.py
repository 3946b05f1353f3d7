"""The servo gain on a linear model (§4): augment the model with the integrators of its tracked
outputs (Eq. 4.5) and assign the closed-loop eigenvalues by the null-space method
(Eq. 4.12-4.15). The one place the project designs a servo gain by eigenstructure assignment;
`brahma.control.design.design_gain` linearizes the hand first."""

from __future__ import annotations

import numpy as np

from brahma.control.augmented import AugmentedSystem, augment_model
from brahma.control.eigenstructure import EigenstructureDesign, assign_eigenstructure
from brahma.control.linear_model import LinearModel


def servo_gain(model: LinearModel, eigenvalues: np.ndarray, *, cond_max: float | None = None
               ) -> tuple[AugmentedSystem, EigenstructureDesign]:
    """The augmented system and the assignment of `eigenvalues` on it (K: u = K [x; z])."""
    aug = augment_model(model)
    options = {} if cond_max is None else {"cond_max": cond_max}
    return aug, assign_eigenstructure(aug.A, aug.B, np.asarray(eigenvalues), **options)
