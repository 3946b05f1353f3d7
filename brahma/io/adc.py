"""Analog input boards (the IP320: 16 channels, -10..+10 V, 12 bit; §5.3.5)."""

from __future__ import annotations

from abc import abstractmethod
from typing import Any, ClassVar

import numpy as np

from brahma.io import _checks
from brahma.io.codes import IP_BIPOLAR_10V_12BIT, BipolarConverter
from brahma.io.driver import Driver


class AdcBoard(Driver):
    """An ADC board: each read converts the inputs of the selected channels at that moment
    (input volts clamped to the range and rounded to the nearest code, `brahma.io.codes`)."""

    board: ClassVar[str] = "IP320"
    n_channels: ClassVar[int] = 16
    converter: ClassVar[BipolarConverter] = IP_BIPOLAR_10V_12BIT

    def read_codes(self, channels: Any = None) -> np.ndarray:
        """Raw codes (int64, 0..max_code) of the selected channels (None: all)."""
        self._require_active("read_codes")
        ch = _checks.select_channels(f"{self.name}.read_codes", channels, self.n_channels)
        return self._read_codes_hw(ch)

    def read_volts(self, channels: Any = None) -> np.ndarray:
        """The selected channels in volts, as quantized by the converter."""
        return self.converter.code_to_volts(self.read_codes(channels))

    def read(self) -> np.ndarray:
        """The periodic read: all channels, in volts."""
        return self.read_volts()

    def _apply_safe_state(self) -> None:
        """An ADC has no outputs."""

    @abstractmethod
    def _read_codes_hw(self, channels: np.ndarray) -> np.ndarray:
        """Backend: convert the checked channels now; int64 codes."""
