"""The simulated Industry Pack boards between plant and controller (spec §5.3.5, §6).

One IP220 DAC channel per joint motor (16 per board) and one IP-Quadrature channel per motor
encoder (4 per board): the 3-finger model's 12 motors use one IP220 and three IP-Quadrature
boards, the four IP sites (a..d) of the MVME162 carrier. Joint j drives DAC channel j % 16 of
DAC board j // 16 and is read on counter channel j % 4 of quadrature board j // 4.

Two sides, as on the rig:
  controller side: `read_counts` (the counters' signed readings) and `write_codes`;
  plant side: `dac_volts` (the voltages at the DAC pins) and `set_motor_angles` (the shafts the
      encoders see).
The boards follow the driver lifecycle (`bring_up`: configure + activate; `shut_down`: safe
state, then release). Leaving active drives every DAC output to 0 V.
"""

from __future__ import annotations

import numpy as np

from brahma.io._checks import finite_values
from brahma.io.driver import IP_SLOTS, LifecycleState
from brahma.io.encoder import EncoderModel
from brahma.io.sim import SimIp220, SimIpQuadrature
from brahma.model.sensors import floor_cells


class SimBoardSet:
    """The DAC and counter boards of `n_joints` motors (module docstring)."""

    def __init__(self, n_joints: int, encoder: EncoderModel) -> None:
        if n_joints < 1:
            raise ValueError(f"need at least one joint, got {n_joints}")
        self.n_joints = n_joints
        nd = -(-n_joints // SimIp220.n_channels)
        nq = -(-n_joints // SimIpQuadrature.n_channels)
        self.dacs = [SimIp220(f"IP220#{i}") for i in range(nd)]
        self.quads = [SimIpQuadrature(encoder, f"IP-Quadrature#{i}") for i in range(nq)]
        j = np.arange(n_joints)
        self._dac_split = _split(j, SimIp220.n_channels)
        self._quad_split = _split(j, SimIpQuadrature.n_channels)
        # per counter board: its joints and channels (a slice: all four, in order)
        self._shafts = [(sel, slice(None) if ch.tolist() == list(range(SimIpQuadrature.n_channels))
                         else ch) for sel, ch in self._quad_split]
        self._rad_per_count = encoder.rad_per_count
        self._counts = np.zeros(n_joints, dtype=np.int64)
        self._volts = np.zeros(n_joints)

    @property
    def boards(self) -> list:
        return [*self.dacs, *self.quads]

    def slots(self) -> dict[str, str]:
        """Board name -> IP site (the sites repeat every four boards: one carrier per four)."""
        return {b.name: IP_SLOTS[i % len(IP_SLOTS)] for i, b in enumerate(self.boards)}

    def channel_map(self) -> dict[str, list[list]]:
        """Per joint: [DAC board, channel] and [counter board, channel]."""
        dac = [[self.dacs[b].name, int(c)] for b, c in _pairs(self._dac_split)]
        enc = [[self.quads[b].name, int(c)] for b, c in _pairs(self._quad_split)]
        return {"dac": dac, "encoder": enc}

    # lifecycle
    def bring_up(self) -> None:
        """Configure and activate every board (counters zero at the current shaft angles)."""
        slots = self.slots()
        for b in self.boards:
            b.configure({"slot": slots[b.name]})
            b.activate()

    def safe_state(self, reason: str | None = None) -> None:
        """DAC outputs to 0 V: a fault (with its reason) or a normal deactivation."""
        for b in self.boards:
            if b.state is LifecycleState.ACTIVE:
                if reason is None:
                    b.deactivate()
                else:
                    b.fault(reason)

    def shut_down(self) -> None:
        """Release every board (safe state first if still active)."""
        for b in self.boards:
            if b.state is not LifecycleState.RELEASED:
                b.release()

    # controller side
    def read_counts(self) -> np.ndarray:
        """The counters' signed 24-bit readings, one per joint (a shared buffer)."""
        for board, (sel, ch) in zip(self.quads, self._quad_split, strict=True):
            self._counts[sel] = board.read_counts(ch)
        return self._counts

    def write_codes(self, codes: np.ndarray) -> None:
        """Latch the DAC codes, one per joint."""
        for board, (sel, ch) in zip(self.dacs, self._dac_split, strict=True):
            board.write_codes(codes[sel], ch)

    # plant side
    def dac_volts(self) -> np.ndarray:
        """The voltages at the DAC output pins, one per joint (a shared buffer)."""
        for board, (sel, ch) in zip(self.dacs, self._dac_split, strict=True):
            self._volts[sel] = board.output_volts()[ch]
        return self._volts

    def dac_codes(self) -> np.ndarray:
        """The codes latched at the DAC outputs, one per joint."""
        out = np.zeros(self.n_joints, dtype=np.int64)
        for board, (sel, ch) in zip(self.dacs, self._dac_split, strict=True):
            out[sel] = board.output_codes()[ch]
        return out

    def set_motor_angles(self, angles: np.ndarray) -> None:
        """The motor-shaft angle each encoder sees (rad): every shaft quantized in one pass
        (`SimIpQuadrature.set_shaft_angles` of each board, at a fraction of the cost)."""
        a = finite_values("SimBoardSet.set_motor_angles", angles, self.n_joints, "rad")
        counts = floor_cells(a, self._rad_per_count)
        for board, (sel, ch) in zip(self.quads, self._shafts, strict=True):
            board.track_counts(counts[sel], ch)


def _split(joints: np.ndarray, per_board: int) -> list[tuple[slice, np.ndarray]]:
    """Per board: the slice of joints it serves and their channels."""
    out = []
    for start in range(0, len(joints), per_board):
        sel = joints[start:start + per_board]
        out.append((slice(start, start + len(sel)), sel - start))
    return out


def _pairs(split: list[tuple[slice, np.ndarray]]) -> list[tuple[int, int]]:
    return [(b, int(c)) for b, (_, ch) in enumerate(split) for c in ch]
