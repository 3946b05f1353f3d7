"""Eigenvalue sets as text, and the thesis's sets (§4, Eq. 4.16).

Syntax: comma-separated entries VALUE[xCOUNT].
  "-40x12"    −40 twelve times
  "-10+5j"    the conjugate pair −10 ± 5j (a complex entry always stands for its pair; do not
              list the conjugate as well; "-10-5j" names the same pair)
  "-10+5jx2"  that pair twice (four eigenvalues)
Spaces are ignored. The thesis prints each group with multiplicity 8, which gives 24 rather than
the 36 of the augmented system; the project uses 12 of each (spec §4).
"""

from __future__ import annotations

import re

import numpy as np

from brahma.control.choices import THESIS_EIGENVALUE_SETS

_ENTRY = re.compile(r"^(?P<value>.+?)(?:x(?P<count>\d+))?$")


def parse_eigenvalues(text: str) -> np.ndarray:
    """Eigenvalues from the syntax above, or a name in THESIS_EIGENVALUE_SETS; ValueError if bad.

    Complex pairs come out as λ, conj(λ) next to each other.
    """
    return _parse_entries(THESIS_EIGENVALUE_SETS.get(text.strip(), text))


def parse_weights(text: str) -> np.ndarray:
    """Diagonal weights in the same VALUExCOUNT syntax (real values only), e.g. "100x24,1e4x12"."""
    w = _parse_entries(text)
    if np.any(w.imag != 0):
        raise ValueError(f"weights must be real, got {text!r}")
    return w.real


def _parse_entries(text: str) -> np.ndarray:
    values: list[complex] = []
    for raw in text.replace(" ", "").split(","):
        match = _ENTRY.match(raw.lower())
        if not raw or match is None:
            raise ValueError(f"empty or malformed entry {raw!r} in list {text!r}")
        count = int(match["count"] or 1)
        if count < 1:
            raise ValueError(f"entry {raw!r}: the count after 'x' must be >= 1")
        try:
            lam = complex(match["value"])
        except ValueError:
            raise ValueError(f"entry {raw!r}: {match['value']!r} is not a number "
                             "(examples: -40, -4e1, -10+5j)") from None
        if not np.isfinite(lam):
            raise ValueError(f"entry {raw!r} is not finite")
        group = [lam] if lam.imag == 0 else [complex(lam.real, abs(lam.imag)),
                                            complex(lam.real, -abs(lam.imag))]
        values.extend(group * count)
    return np.array(values, dtype=complex)

