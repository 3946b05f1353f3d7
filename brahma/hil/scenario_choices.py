"""The target scenario's options, without `brahma.hil.scenario`'s imports (NumPy); that module
re-exports them, and the `brahma target` parser shows them as choices."""

from __future__ import annotations

from brahma.sim.choices import METHODS

REFERENCE_KINDS = ("step", "pulse", "sine", "zero")
INTEGRATORS = METHODS  # the fixed-step methods of brahma.sim.integrators
