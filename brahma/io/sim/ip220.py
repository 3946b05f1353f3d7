"""Simulated IP220 DAC."""

from __future__ import annotations

import numpy as np

from brahma.io.dac import DacBoard


class SimIp220(DacBoard):
    """Simulated IP220. Plant side: `output_codes()`, `output_volts()` (the pins)."""

    def __init__(self, name: str | None = None) -> None:
        super().__init__(name)
        self._codes = np.full(self.n_channels, self.converter.zero_code, dtype=np.int64)

    def output_codes(self) -> np.ndarray:
        return self._codes.copy()

    def output_volts(self) -> np.ndarray:
        return self.converter.code_to_volts(self._codes)

    def _write_hw(self, channels: np.ndarray, codes: np.ndarray) -> None:
        self._codes[channels] = codes
