"""Digital I/O boards (the MVIP341: 40 channels on two 20-channel IP-DIGITAL-482 halves,
direction per channel set by a configuration register; §5.3.5).

Direction register: configuration key `output_mask`, a 40-bit int; bit i set makes channel i an
output. The default 0 (all inputs) is the power-up state, which drives nothing.

Semantics:
- `write(levels, channels)` latches output levels; writing a channel configured as input is an
  error (ChannelError), handled as every rejected write: outputs low for that period.
- `read(channels)` returns the level at each selected pin: for an input, the external level;
  for an output, the level the board drives (read-back of its output latch).
- Safe state: every output low.
"""

from __future__ import annotations

from abc import abstractmethod
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any, ClassVar

import numpy as np

from brahma.io import _checks
from brahma.io.driver import Driver
from brahma.io.errors import ChannelError, DriverConfigError, IoError


class DioBoard(Driver):
    board: ClassVar[str] = "MVIP341"
    n_channels: ClassVar[int] = 40
    channels_per_bank: ClassVar[int] = 20
    param_defaults: ClassVar[Mapping[str, Any]] = MappingProxyType(
        {**Driver.param_defaults, "output_mask": 0})

    @property
    def outputs(self) -> np.ndarray:
        """Bool per channel: True where the direction register makes it an output."""
        mask = np.int64(self.params.get("output_mask", 0))
        return ((mask >> np.arange(self.n_channels, dtype=np.int64)) & 1).astype(bool)

    @property
    def output_channels(self) -> np.ndarray:
        return np.flatnonzero(self.outputs)

    def write(self, levels: Any, channels: Any = None) -> None:
        """Set output levels. `channels=None` means every output channel, ascending."""
        self._require_active("write")
        who = f"{self.name}.write"
        try:
            if channels is None:
                ch = self.output_channels
            else:
                ch = _checks.select_channels(who, channels, self.n_channels)
                inputs = ch[~self.outputs[ch]]
                if inputs.size:
                    raise ChannelError(f"{who}: channel {int(inputs[0])} is an input "
                                       f"(bit {int(inputs[0])} of output_mask is 0)")
            lv = _checks.levels(who, levels, ch.size)
        except IoError as exc:
            raise self._reject_write(exc) from None
        self._write_hw(ch, lv)

    def read(self, channels: Any = None) -> np.ndarray:
        """Levels (bool) of the selected pins (None: all 40)."""
        self._require_active("read")
        ch = _checks.select_channels(f"{self.name}.read", channels, self.n_channels)
        return self._read_hw(ch)

    def _check_params(self, params: dict[str, Any]) -> dict[str, Any]:
        mask = params["output_mask"]
        if isinstance(mask, bool) or not isinstance(mask, int | np.integer) or not (
                0 <= int(mask) < (1 << self.n_channels)):
            raise DriverConfigError(f"{self.name}: output_mask must be an int with "
                                    f"{self.n_channels} bits (0 .. 2**{self.n_channels}-1), "
                                    f"got {mask!r}")
        return {**params, "output_mask": int(mask)}

    def _apply_safe_state(self) -> None:
        ch = self.output_channels
        self._write_hw(ch, np.zeros(ch.size, dtype=bool))

    @abstractmethod
    def _write_hw(self, channels: np.ndarray, levels: np.ndarray) -> None:
        """Backend: latch levels on checked output channels."""

    @abstractmethod
    def _read_hw(self, channels: np.ndarray) -> np.ndarray:
        """Backend: pin levels of checked channels (inputs: external; outputs: read-back)."""
