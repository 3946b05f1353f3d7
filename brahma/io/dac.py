"""Analog output boards (the IP220: 16 channels, -10..+10 V, 12 bit; §5.3.5)."""

from __future__ import annotations

from abc import abstractmethod
from typing import Any, ClassVar

import numpy as np

from brahma.io import _checks
from brahma.io.codes import IP_BIPOLAR_10V_12BIT, BipolarConverter
from brahma.io.driver import Driver
from brahma.io.errors import IoError


class DacBoard(Driver):
    """A DAC board. `write` (volts) and `write_codes` (raw codes) latch the outputs of the
    selected channels; others keep their value. The safe state is code `zero_code` (0 V) on
    every channel, also before the first write after activate.

    A rejected write (channel out of range, non-finite value, code out of range) changes
    nothing it asked for: all outputs go to 0 V for that period, `last_fault` says why, and
    the error is raised; the board stays active.
    """

    board: ClassVar[str] = "IP220"
    n_channels: ClassVar[int] = 16
    converter: ClassVar[BipolarConverter] = IP_BIPOLAR_10V_12BIT

    def write(self, volts: Any, channels: Any = None) -> None:
        """Set output voltages (V): clamped to the range and rounded to the nearest code."""
        self._require_active("write")
        try:
            ch = _checks.select_channels(f"{self.name}.write", channels, self.n_channels)
            v = _checks.finite_values(f"{self.name}.write", volts, ch.size, "V")
        except IoError as exc:
            raise self._reject_write(exc) from None
        self._write_hw(ch, self.converter.volts_to_code(v))

    def write_codes(self, codes: Any, channels: Any = None) -> None:
        """Set raw output codes (0..max_code; see `brahma.io.codes`)."""
        self._require_active("write_codes")
        try:
            ch = _checks.select_channels(f"{self.name}.write_codes", channels, self.n_channels)
            c = _checks.integer_codes(f"{self.name}.write_codes", codes, ch.size,
                                      self.converter.max_code)
        except IoError as exc:
            raise self._reject_write(exc) from None
        self._write_hw(ch, c)

    def _apply_safe_state(self) -> None:
        self._write_hw(np.arange(self.n_channels),
                       np.full(self.n_channels, self.converter.zero_code, dtype=np.int64))

    @abstractmethod
    def _write_hw(self, channels: np.ndarray, codes: np.ndarray) -> None:
        """Backend: latch checked codes on checked channels."""
