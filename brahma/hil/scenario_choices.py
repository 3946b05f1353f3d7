"""The target scenario's options, without `brahma.hil.scenario`'s imports (NumPy); that module
re-exports them, and the `brahma target` parser shows them as choices."""

from __future__ import annotations

from brahma.control.choices import REFERENCE_KINDS
from brahma.sim.choices import METHODS

__all__ = ["INTEGRATORS", "REFERENCE_KINDS"]

INTEGRATORS = METHODS  # the fixed-step methods of brahma.sim.integrators
