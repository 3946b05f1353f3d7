"""Sensor models (spec §3, §5.3.5): the motor-shaft incremental encoder and a bipolar ADC.

Encoder: HEDS-55xx, 500 lines x4 quadrature = 2000 counts per motor turn (38 000 per joint
turn through the 19:1 gearhead). Quantization is by floor, the same for negative angles: count k
is the cell [k, k+1) * 2 pi / counts_per_turn, so -1e-9 rad reads -1. Precisely, `encoder_counts`
returns the largest k with `encoder_angle(k) <= theta` in float64, so the two invert each other
on cell edges.

ADC: 12 bit, -10..+10 V (IP320), offset binary: LSB = 20 V / 4096, code = clip(rint(v/LSB) + 2048,
0, 4095), volts = (code - 2048) * LSB. Code 2048 is 0 V; +10 V clamps to 4095 (+9.995 V).
The board models in `brahma.io` (a higher layer) use these functions and this class.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from brahma.errors import ConfigError


def encoder_counts(theta_m: float | np.ndarray, counts_per_turn: float) -> np.ndarray:
    """Encoder counts (int64) for a shaft angle (rad): floor quantization."""
    return floor_cells(theta_m, 2.0 * math.pi / counts_per_turn)


def floor_cells(angle: float | np.ndarray, step: float) -> np.ndarray:
    """The largest k with k * step <= angle in float64 (the inverse function's formula)."""
    theta = np.asarray(angle, dtype=np.float64)
    if theta.ndim == 0:  # the same steps in plain floats: 5x faster for one shaft per call
        a = float(theta)
        n = math.floor(a / step)
        n += (n + 1) * step <= a
        n -= n * step > a
        return np.int64(n)
    k = np.floor(theta / step).astype(np.int64)
    k = k + ((k + 1) * step <= theta)  # the division may land one cell low ...
    k = k - (k * step > theta)  # ... or one cell high
    return k


def encoder_angle(counts: int | np.ndarray, counts_per_turn: float) -> np.ndarray:
    """The shaft angle (rad) at the lower edge of count cell `counts`."""
    return np.asarray(counts, dtype=np.int64) * (2.0 * math.pi / counts_per_turn)


@dataclass(frozen=True)
class BipolarConverter:
    """A bipolar DAC/ADC: `bits` of resolution over -full_scale .. +full_scale - LSB (volts),
    offset binary (see the module docstring)."""

    bits: int = 12
    full_scale: float = 10.0

    def __post_init__(self) -> None:
        if not 1 <= self.bits <= 31 or not self.full_scale > 0:
            raise ConfigError(f"converter: expected 1..31 bits and a positive full scale, got "
                              f"bits={self.bits}, full_scale={self.full_scale}")

    @property
    def lsb(self) -> float:
        return 2.0 * self.full_scale / (1 << self.bits)

    @property
    def zero_code(self) -> int:
        return 1 << (self.bits - 1)

    @property
    def max_code(self) -> int:
        return (1 << self.bits) - 1

    def volts_to_code(self, volts: float | np.ndarray) -> np.ndarray:
        """Round to the nearest code (ties to even) and clamp to 0..max_code; int64."""
        q = np.rint(np.asarray(volts, dtype=np.float64) / self.lsb)
        return np.clip(q + self.zero_code, 0, self.max_code).astype(np.int64)

    def code_to_volts(self, code: int | np.ndarray) -> np.ndarray:
        """The voltage a code stands for."""
        return (np.asarray(code, dtype=np.int64) - self.zero_code) * self.lsb
