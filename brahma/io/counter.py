"""24-bit up/down counters (IP-Quadrature, §5.3.5): two's complement reading and unwrapping."""

from __future__ import annotations

import numpy as np

COUNTER_BITS = 24


def to_register(counts: np.ndarray | int, bits: int = COUNTER_BITS) -> np.ndarray:
    """The unsigned register value (0 .. 2**bits - 1) holding `counts` modulo 2**bits."""
    return np.asarray(counts, dtype=np.int64) & ((1 << bits) - 1)


def to_signed(register: np.ndarray | int, bits: int = COUNTER_BITS) -> np.ndarray:
    """Two's complement reading of a register: -2**(bits-1) .. 2**(bits-1) - 1."""
    r = to_register(register, bits)
    half = 1 << (bits - 1)
    return np.where(r >= half, r - (1 << bits), r)


class CountsUnwrapper:
    """Per-run state that turns successive counter readings into an unbounded count.

    Each update adds the shortest signed step from the previous reading (modulo 2**bits), so
    it is exact as long as a channel moves less than 2**(bits-1) counts between two updates
    (24 bits at 2000 counts per motor turn: 4194 turns).
    """

    def __init__(self, n_channels: int, bits: int = COUNTER_BITS) -> None:
        self.bits = bits
        self._last = np.zeros(n_channels, dtype=np.int64)
        self._total = np.zeros(n_channels, dtype=np.int64)

    def reset(self, readings: np.ndarray, channels: np.ndarray | None = None) -> None:
        """Restart the selected channels: the unwrapped count becomes the signed reading."""
        sel = slice(None) if channels is None else channels
        self._last[sel] = to_register(readings, self.bits)
        self._total[sel] = to_signed(readings, self.bits)

    def update(self, readings: np.ndarray, channels: np.ndarray | None = None) -> np.ndarray:
        """Unwrapped counts of the selected channels after these readings."""
        sel = slice(None) if channels is None else channels
        reg = to_register(readings, self.bits)
        self._total[sel] += to_signed(reg - self._last[sel], self.bits)
        self._last[sel] = reg
        return self._total[sel].copy()
