"""Simulated IP320 ADC."""

from __future__ import annotations

from typing import Any

import numpy as np

from brahma.io import _checks
from brahma.io.adc import AdcBoard


class SimIp320(AdcBoard):
    """Simulated IP320. Plant side: `set_input_volts` (the voltage at the input pins, any
    finite value; the converter clamps). Inputs start at 0 V."""

    def __init__(self, name: str | None = None) -> None:
        super().__init__(name)
        self._inputs = np.zeros(self.n_channels)

    def set_input_volts(self, volts: Any, channels: Any = None) -> None:
        who = f"{self.name}.set_input_volts"
        ch = _checks.select_channels(who, channels, self.n_channels)
        self._inputs[ch] = _checks.finite_values(who, volts, ch.size, "V")

    def _read_codes_hw(self, channels: np.ndarray) -> np.ndarray:
        return self.converter.volts_to_code(self._inputs[channels])
