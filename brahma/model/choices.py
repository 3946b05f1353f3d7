"""The hand model's named options, without the model's imports (NumPy, Pinocchio).

`brahma.model.params` and `brahma.model.plant` take their names from here (and re-export them);
the `brahma` command line shows them in its parsers without importing those modules.
"""

from __future__ import annotations

FINGERS = ("I", "II", "III", "IV", "V")  # the finger ids of a hand parameter file
COUPLINGS = ("rigid", "flexible")  # `build_plant(coupling=...)`
ARMATURES = ("full", "reduced")  # `build_plant(armature=...)`
