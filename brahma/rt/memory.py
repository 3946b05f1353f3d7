"""Memory for the real-time path: buffers whose pages are touched when they are made.

`np.zeros` maps zero pages that the kernel only backs on first write, so a ring buffer would
page-fault (and grow the resident set) inside the loop until it has been filled once.
"""

from __future__ import annotations

import numpy as np


def prefaulted_zeros(shape: int | tuple[int, ...], dtype: type | np.dtype) -> np.ndarray:
    """A zero-filled array every page of which is already resident."""
    a = np.empty(shape, dtype=dtype)
    a.fill(0)
    return a
