"""Simulated MVIP341 digital I/O."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from brahma.io import _checks
from brahma.io.dio import DioBoard


class SimMvip341(DioBoard):
    """Simulated MVIP341. Plant side: `set_input_levels` (external levels, low at start) and
    `driven_levels()` (True where an output channel drives high)."""

    def __init__(self, name: str | None = None) -> None:
        super().__init__(name)
        self._latch = np.zeros(self.n_channels, dtype=bool)
        self._external = np.zeros(self.n_channels, dtype=bool)

    def set_input_levels(self, levels: Any, channels: Any = None) -> None:
        who = f"{self.name}.set_input_levels"
        ch = _checks.select_channels(who, channels, self.n_channels)
        self._external[ch] = _checks.levels(who, levels, ch.size)

    def driven_levels(self) -> np.ndarray:
        return self._latch & self.outputs

    def _on_configure(self, params: Mapping[str, Any]) -> None:
        self._latch[:] = False  # a new direction register: nothing driven until written

    def _write_hw(self, channels: np.ndarray, levels: np.ndarray) -> None:
        self._latch[channels] = levels

    def _read_hw(self, channels: np.ndarray) -> np.ndarray:
        return np.where(self.outputs[channels], self._latch[channels], self._external[channels])
