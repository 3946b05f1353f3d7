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

import numpy as np

from brahma.model.sensors import BipolarConverter

__all__ = ["IP_BIPOLAR_10V_12BIT", "BipolarConverter", "code_to_volts", "volts_to_code"]

IP_BIPOLAR_10V_12BIT = BipolarConverter(bits=12, full_scale=10.0)


def volts_to_code(volts: np.ndarray | float,
                  converter: BipolarConverter = IP_BIPOLAR_10V_12BIT) -> np.ndarray:
    """IP220/IP320 code of `volts` (see the module docstring for the formula)."""
    return converter.volts_to_code(volts)


def code_to_volts(code: np.ndarray | int,
                  converter: BipolarConverter = IP_BIPOLAR_10V_12BIT) -> np.ndarray:
    """Volts of an IP220/IP320 code."""
    return converter.code_to_volts(code)
