"""Volts <-> codes of the bipolar 12-bit Industry Pack converters (IP220 DAC, IP320 ADC, §5.3.5).

Coding (project choice; the thesis gives range and resolution only, "-10..+10 V, 12 bit,
4096 values"): offset binary, the usual coding of bipolar converters,

    LSB    = 2 * full_scale / 2**bits               = 20 V / 4096 = 4.8828125 mV (exact in binary)
    code   = clip(rint(v / LSB) + 2**(bits-1), 0, 2**bits - 1)
    volts  = (code - 2**(bits-1)) * LSB

so code 0 is -10 V, code 2048 is exactly 0 V (the safe state), code 4095 is +9.9951171875 V
(+10 V itself saturates to 4095). `rint` rounds to nearest with ties to even (IEEE 754); since
2048 is even, ties are symmetric about 0 V (+-0.5 LSB -> 0 V, 1.5 LSB -> 2 LSB). Values beyond
the range clamp to the end codes. Inputs must be finite (callers check).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class BipolarConverter:
    bits: int
    full_scale: float  # V; the range is -full_scale .. +full_scale - LSB

    @property
    def lsb(self) -> float:
        return 2.0 * self.full_scale / (1 << self.bits)

    @property
    def zero_code(self) -> int:
        return 1 << (self.bits - 1)

    @property
    def max_code(self) -> int:
        return (1 << self.bits) - 1

    def volts_to_code(self, volts: np.ndarray | float) -> np.ndarray:
        """Clamp and round to the nearest code (ties to even); int64."""
        q = np.rint(np.asarray(volts, dtype=np.float64) / self.lsb)
        return np.clip(q + self.zero_code, 0, self.max_code).astype(np.int64)

    def code_to_volts(self, code: np.ndarray | int) -> np.ndarray:
        return (np.asarray(code, dtype=np.int64) - self.zero_code) * self.lsb


IP_BIPOLAR_10V_12BIT = BipolarConverter(bits=12, full_scale=10.0)


def volts_to_code(volts: np.ndarray | float,
                  converter: BipolarConverter = IP_BIPOLAR_10V_12BIT) -> np.ndarray:
    """IP220/IP320 code of `volts` (see the module docstring for the formula)."""
    return converter.volts_to_code(volts)


def code_to_volts(code: np.ndarray | int,
                  converter: BipolarConverter = IP_BIPOLAR_10V_12BIT) -> np.ndarray:
    """Volts of an IP220/IP320 code."""
    return converter.code_to_volts(code)
