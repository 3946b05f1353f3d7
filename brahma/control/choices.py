"""The thesis's closed-loop eigenvalue sets by name (§4, Eq. 4.16), without NumPy: the text of
each set in the syntax of `brahma.control.eigsets` (which parses them and re-exports the table).
"""

from __future__ import annotations

from types import MappingProxyType

THESIS_EIGENVALUE_SETS = MappingProxyType({
    "nominal": "-40x12,-50x12,-60x12",  # Eq. 4.16
    "set1": "-20x12,-30x12,-40x12",
    "set2": "-40x12,-50x12,-60x12",
    "set3": "-60x12,-70x12,-80x12",
})

# the reference generator's signals (`brahma.control.references.reference_value`)
REFERENCE_KINDS = ("step", "pulse", "sine", "zero")
