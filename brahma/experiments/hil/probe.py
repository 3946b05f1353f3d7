"""What the device in the loop did at every tick (H2, H4): a boundary hook that runs the rig's
device read (the hybrid coupling, `brahma.hil.rig_boards.HybridCoupling`, or the board set's
`read_devices`) and records, per tick, the newest sample of the device channel (the node's own
tick and send stamp), the DAC frame it should answer, when the read started and ended, and
whether it found no new sample (the previous one held: a late tick catching up, or the device
between two of its own ticks).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from brahma.hil.rig_boards import RigBoardSet
from brahma.io.quadrature import QuadratureBoard


class DeviceProbe:
    """`read(tick)` at every tick boundary, and its record for ticks 0..n-1 (module doc)."""

    def __init__(self, boards: RigBoardSet, n: int, read: Callable[[int], object]) -> None:
        if len(boards.physical) != 1:
            raise ValueError(f"the probe follows one device channel, the board set has "
                             f"{len(boards.physical)}")
        per = QuadratureBoard.n_channels
        j = int(boards.physical[0])
        self.quad, self.channel = boards.device_quads[j // per], j % per
        self.boards, self.read, self.n = boards, read, n
        self.own_tick = np.full(n, -1, dtype=np.int64)  # the node's tick of the sample
        self.stamp_ns = np.zeros(n, dtype=np.int64)  # its send stamp (link clock)
        self.frame_tick = np.full(n, -1, dtype=np.int64)  # the last DAC frame's tick
        self.start_ns = np.zeros(n, dtype=np.int64)  # the read began (CLOCK_MONOTONIC)
        self.read_ns = np.zeros(n, dtype=np.int64)  # ... and ended
        self.held = np.zeros(n, dtype=bool)  # no new sample: the previous one held

    def __call__(self, tick: int) -> None:
        start = time.monotonic_ns()
        self.read(tick)
        if not 0 <= tick < self.n:
            return
        self.start_ns[tick], self.read_ns[tick] = start, time.monotonic_ns()
        s = self.quad.latest_sensors(self.channel)
        if s is not None:
            self.own_tick[tick], self.stamp_ns[tick] = s.tick, s.stamp_ns
        dac = self.boards.device_dac
        self.frame_tick[tick] = -1 if dac is None else dac.last_tick
        self.held[tick] = tick > 0 and self.own_tick[tick] >= 0 and \
            self.own_tick[tick] == self.own_tick[tick - 1]

    def mismatches(self) -> int:
        """Lockstep: reads whose newest sample did not answer the last DAC frame."""
        sent = self.frame_tick >= 0
        return int(np.sum(self.own_tick[sent] != self.frame_tick[sent]))

    def sample_ages_s(self) -> np.ndarray:
        """The age of the device's newest sample at each read that took one (its send stamp;
        the same host clock), s."""
        fresh = (self.stamp_ns > 0) & ~self.held
        return (self.read_ns[fresh] - self.stamp_ns[fresh]) * 1e-9

    def read_lag_ticks(self) -> np.ndarray:
        """Per tick: how many ticks before it the reading the simulation used was made (0: at
        this tick; > 0: held over late ticks)."""
        lag = np.zeros(self.n, dtype=np.int64)
        for k in range(1, self.n):
            lag[k] = lag[k - 1] + 1 if self.held[k] else 0
        return lag
