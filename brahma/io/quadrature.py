"""Incremental encoder counter boards (the IP-Quadrature: 4 channels, 24-bit up/down counter,
inputs A, B and index; §5.3.5).

Counter: counts up for positive rotation; the register wraps modulo 2**24 and reads as two's
complement (`read_counts`: -8 388 608 .. 8 388 607). `counts_unwrapped` follows the register
across wraps (and across resets it makes itself). Activation zeroes every counter.

Index (configuration key `index_mode`, one value for all channels or a sequence of 4):
- "off":   index pulses are ignored;
- "latch": the first index pulse after arming latches the counter value of the index cell
           and sets the channel's flag;
- "reset": as "latch", and the counter is zeroed at the index: the index cell reads 0, so a
           counter that moved on after the pulse reads its distance from the index.
Arming is one-shot: activate and `clear_index` arm (and clear flag and latch); later pulses
are ignored until re-armed. The flag and latch are read with `read_index`.
"""

from __future__ import annotations

from abc import abstractmethod
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any, ClassVar, NamedTuple

import numpy as np

from brahma.io import _checks
from brahma.io.counter import COUNTER_BITS, CountsUnwrapper, to_signed
from brahma.io.driver import Driver
from brahma.io.errors import DriverConfigError

INDEX_MODES = ("off", "latch", "reset")


class IndexStatus(NamedTuple):
    seen: np.ndarray  # bool per selected channel: an index pulse was latched since arming
    latched_counts: np.ndarray  # int64, signed counter value latched at the pulse (0 if none)


class QuadratureBoard(Driver):
    board: ClassVar[str] = "IP-Quadrature"
    n_channels: ClassVar[int] = 4
    counter_bits: ClassVar[int] = COUNTER_BITS
    param_defaults: ClassVar[Mapping[str, Any]] = MappingProxyType(
        {**Driver.param_defaults, "index_mode": "off"})

    def __init__(self, name: str | None = None) -> None:
        super().__init__(name)
        self._unwrapper = CountsUnwrapper(self.n_channels, self.counter_bits)

    def activate(self) -> None:
        super().activate()
        self._unwrapper.reset(self._read_registers_hw(np.arange(self.n_channels)))

    def read_counts(self, channels: Any = None) -> np.ndarray:
        """Signed 24-bit counter values (int64) of the selected channels (None: all)."""
        self._require_active("read_counts")
        ch = _checks.select_channels(f"{self.name}.read_counts", channels, self.n_channels)
        return to_signed(self._read_registers_hw(ch), self.counter_bits)

    def read(self) -> np.ndarray:
        """The periodic read: all counters, signed."""
        return self.read_counts()

    def counts_unwrapped(self, channels: Any = None) -> np.ndarray:
        """Counter values continued across 24-bit wraps since activation (int64). Exact while a
        channel moves less than 2**23 counts between two calls for it."""
        self._require_active("counts_unwrapped")
        ch = _checks.select_channels(f"{self.name}.counts_unwrapped", channels, self.n_channels)
        return self._unwrapper.update(self._read_registers_hw(ch), ch)

    def reset_counts(self, channels: Any = None) -> None:
        """Zero the selected counters (the thesis's resetEncoder())."""
        self._require_active("reset_counts")
        ch = _checks.select_channels(f"{self.name}.reset_counts", channels, self.n_channels)
        self._reset_hw(ch)
        self._unwrapper.reset(self._read_registers_hw(ch), ch)

    def read_index(self, channels: Any = None) -> IndexStatus:
        self._require_active("read_index")
        ch = _checks.select_channels(f"{self.name}.read_index", channels, self.n_channels)
        seen, latched = self._read_index_hw(ch)
        return IndexStatus(seen.astype(bool), to_signed(latched, self.counter_bits))

    def clear_index(self, channels: Any = None) -> None:
        """Clear flag and latch of the selected channels and re-arm their index."""
        self._require_active("clear_index")
        self._clear_index_hw(_checks.select_channels(f"{self.name}.clear_index", channels,
                                                     self.n_channels))

    def _check_params(self, params: dict[str, Any]) -> dict[str, Any]:
        mode = params["index_mode"]
        if isinstance(mode, str):
            modes: tuple[Any, ...] = (mode,) * self.n_channels
        else:
            modes = tuple(mode) if isinstance(mode, list | tuple) else ()
        if len(modes) != self.n_channels or any(m not in INDEX_MODES for m in modes):
            raise DriverConfigError(
                f"{self.name}: index_mode must be one of {INDEX_MODES} or a sequence of "
                f"{self.n_channels} of them, got {mode!r}")
        return {**params, "index_mode": modes}

    def _apply_safe_state(self) -> None:
        """A counter board has no outputs."""

    @abstractmethod
    def _read_registers_hw(self, channels: np.ndarray) -> np.ndarray:
        """Backend: unsigned counter registers (0 .. 2**counter_bits - 1) of checked channels."""

    @abstractmethod
    def _reset_hw(self, channels: np.ndarray) -> None:
        """Backend: zero the checked counters."""

    @abstractmethod
    def _read_index_hw(self, channels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Backend: (flags, latched unsigned registers) of checked channels."""

    @abstractmethod
    def _clear_index_hw(self, channels: np.ndarray) -> None:
        """Backend: clear flags and latches of the checked channels and re-arm them."""
