"""The names of the fixed-step integrators, without `brahma.sim.integrators`' imports (NumPy,
SciPy); that module documents each method and re-exports `METHODS`."""

from __future__ import annotations

METHODS = ("euler", "semi_implicit_euler", "rk4", "zoh", "zoh_implicit", "imex_euler",
           "imex_midpoint")
