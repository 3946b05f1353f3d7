"""Simulated IP-Quadrature counter, fed by the encoder model from a simulated shaft angle."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from brahma.io import _checks
from brahma.io.counter import to_register
from brahma.io.encoder import EncoderModel, angle_to_counts
from brahma.io.quadrature import QuadratureBoard
from brahma.model.sensors import floor_cells


class SimIpQuadrature(QuadratureBoard):
    """Simulated IP-Quadrature. Plant side: `set_shaft_angle(channel, angle_rad)`, the motor
    shaft angle that channel's encoder sees, or `set_shaft_angles(angles_rad, channels)` for
    several channels in one call (the same result). The encoder's absolute count is
    `angle_to_counts(angle)`; its index pulse is at every transition between absolute counts
    m*C - 1 and m*C (C = counts per motor turn), in either direction. The shaft is tracked in
    every state; the counter counts (and sees index pulses) only while active.
    """

    def __init__(self, encoders: EncoderModel | Sequence[EncoderModel],
                 name: str | None = None) -> None:
        super().__init__(name)
        encs = (encoders,) * self.n_channels if isinstance(encoders, EncoderModel) \
            else tuple(encoders)
        if len(encs) != self.n_channels:
            raise ValueError(f"{self.name}: need 1 or {self.n_channels} encoder models, "
                             f"got {len(encs)}")
        self.encoders = encs
        n = self.n_channels
        self._absolute = np.zeros(n, dtype=np.int64)  # encoder counts of the shaft angle
        self._zero = np.zeros(n, dtype=np.int64)  # absolute count at which the counter reads 0
        self._armed = np.zeros(n, dtype=bool)
        self._n_armed = 0  # channels armed for an index pulse (`_armed.sum()`, kept in step)
        self._seen = np.zeros(n, dtype=bool)
        self._latched = np.zeros(n, dtype=np.int64)
        self._rad_per_count = np.array([e.rad_per_count for e in encs])
        self._per_turn = np.array([e.counts_per_motor_turn for e in encs], dtype=np.int64)

    def set_shaft_angle(self, channel: int, angle_rad: float) -> None:
        who = f"{self.name}.set_shaft_angle"
        ch = int(_checks.select_channels(who, channel, self.n_channels)[0])
        new = int(angle_to_counts(self.encoders[ch], _checks.finite_values(who, angle_rad, 1,
                                                                          "rad")[0]))
        if self._armed[ch]:
            self._index(ch, int(self._absolute[ch]), new)
        self._absolute[ch] = new

    def set_shaft_angles(self, angles_rad: np.ndarray | Sequence[float],
                         channels: Sequence[int] | np.ndarray | None = None) -> None:
        """The shaft angles of several channels (None: all, in channel order), as one
        `set_shaft_angle` per channel, in one vectorized pass (the plant's every tick; the
        scalar form stays the reference, `tests/io/test_io_quadrature.py` holds them equal)."""
        who = f"{self.name}.set_shaft_angles"
        ch = _checks.select_channels(who, channels, self.n_channels)
        angles = _checks.finite_values(who, angles_rad, ch.size, "rad")
        self.track_counts(floor_cells(angles, self._rad_per_count[ch]), ch)

    def track_counts(self, counts: np.ndarray, channels: np.ndarray | slice) -> None:
        """The encoders' absolute counts of the selected channels (`angle_to_counts` of their
        shafts): the per-tick path of a board set that checked its channels when it was built
        and quantizes every shaft in one pass. No argument checks."""
        if self._n_armed:  # `_index`, for every channel at once
            armed = self._armed[channels]
            ch = np.arange(self.n_channels)[channels]
            old, c = self._absolute[channels], self._per_turn[channels]
            up = counts > old
            m = old // c + up  # up: smallest m with m*c > old; else the largest m*c <= old
            crossed = armed & np.where(up, m * c <= counts, m * c > counts)
            for i in np.flatnonzero(crossed).tolist():
                self._crossed(int(ch[i]), int(m[i]) * int(c[i]))
        self._absolute[channels] = counts

    def _index(self, ch: int, old: int, new: int) -> None:
        """First index transition from `old` to `new` in the direction of motion, if any."""
        c = self.encoders[ch].counts_per_motor_turn
        if new > old:
            m = old // c + 1  # smallest m with m*c > old
            crossed = m * c <= new
        else:
            m = old // c  # largest m with m*c <= old
            crossed = m * c > new
        if crossed:
            self._crossed(ch, m * c)

    def _crossed(self, ch: int, at: int) -> None:
        """The index pulse at absolute count `at`: latch the count, disarm, reset if so set."""
        self._latched[ch] = to_register(at - self._zero[ch], self.counter_bits)
        self._seen[ch] = True
        self._set_armed(ch, False)
        if self.params["index_mode"][ch] == "reset":
            self._zero[ch] = at

    def _on_activate(self) -> None:
        self._zero[:] = self._absolute
        self._clear_index_hw(np.arange(self.n_channels))

    def _on_deactivate(self) -> None:
        self._set_armed(slice(None), False)

    def _set_armed(self, channels: Any, armed: Any) -> None:
        self._armed[channels] = armed
        self._n_armed = int(self._armed.sum())

    def _read_registers_hw(self, channels: np.ndarray) -> np.ndarray:
        return to_register(self._absolute[channels] - self._zero[channels], self.counter_bits)

    def _reset_hw(self, channels: np.ndarray) -> None:
        self._zero[channels] = self._absolute[channels]

    def _read_index_hw(self, channels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self._seen[channels].copy(), self._latched[channels].copy()

    def _clear_index_hw(self, channels: np.ndarray) -> None:
        modes = np.array(self.params["index_mode"])[channels]
        self._set_armed(channels, modes != "off")
        self._seen[channels] = False
        self._latched[channels] = 0
