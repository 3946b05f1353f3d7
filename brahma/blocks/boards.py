"""The boards between controller and plant as blocks (spec §5.3.5, §6).

A board set (`BoardSet`: the simulated IP boards, or the rig's boards with some channels on
device nodes) has two faces, as on the rig, and each face is a pair of blocks:
    controller side  `CounterRead` (counts out)       `DacWrite` (codes in)
    plant side       `DacPins` (pin voltages out)      `EncoderShafts` (shaft angles in)
The board registers are what carries a value from one side to the other, as in hardware. The
shafts block also outputs the tick whose plant state the encoders now show (`at_end`), read by
`CounterRead`: that cross-task edge measures how old the counts a controller step reads are.
Drake's hardware interface does the same: real hardware behind the simulation's port names.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from brahma.blocks.block import Block, Context


class BoardSet(Protocol):
    """What the controller and plant sides use of a board set (`SimBoardSet`, `RigBoardSet`)."""

    n_joints: int

    def bring_up(self) -> None: ...
    def safe_state(self, reason: str | None = None) -> None: ...
    def shut_down(self) -> None: ...
    def slots(self) -> dict[str, str]: ...
    def channel_map(self) -> dict[str, list[list]]: ...
    def read_counts(self) -> np.ndarray: ...
    def write_codes(self, codes: np.ndarray) -> None: ...
    def dac_volts(self) -> np.ndarray: ...
    def dac_codes(self) -> np.ndarray: ...
    def set_motor_angles(self, angles: np.ndarray) -> None: ...


class CounterRead(Block):
    """Controller side: the counters' signed readings, one per joint."""

    def __init__(self, boards: BoardSet, signals: tuple[str, ...], divisor: int,
                 name: str = "counters") -> None:
        super().__init__(name, divisor)
        self.boards = boards
        m = len(signals)
        self.declare_input("sample_tick", 1, "tick", ("tick",), dtype="int64",
                           doc="tick of the plant state the encoders show")
        self.declare_output("counts", m, "counter reading", signals, dtype="int64",
                            doc="quadrature counter readings the controller received")

    def step(self, ctx: Context, state: None) -> None:
        ctx.y[0][:] = self.boards.read_counts()


class DacWrite(Block):
    """Controller side: latch the DAC codes, one per joint."""

    def __init__(self, boards: BoardSet, signals: tuple[str, ...], divisor: int,
                 name: str = "dac") -> None:
        super().__init__(name, divisor)
        self.boards = boards
        self.declare_input("codes", len(signals), "IP220 code", signals, dtype="int64")

    def step(self, ctx: Context, state: None) -> None:
        self.boards.write_codes(ctx.u[0])


class DacPins(Block):
    """Plant side: the voltages at the DAC output pins, as the plant samples them."""

    def __init__(self, boards: BoardSet, signals: tuple[str, ...], name: str = "pins") -> None:
        super().__init__(name, 1)
        self.boards = boards
        self.declare_output("volts", len(signals), "V", signals, doc="DAC pin voltages")

    def step(self, ctx: Context, state: None) -> None:
        ctx.y[0][:] = self.boards.dac_volts()


class EncoderShafts(Block):
    """Plant side: the shaft angle each encoder sees, after the plant's step."""

    def __init__(self, boards: BoardSet, signals: tuple[str, ...], name: str = "shafts") -> None:
        super().__init__(name, 1)
        self.boards = boards
        self.declare_input("motor_angle", len(signals), "rad", signals)
        self.declare_output("sample_tick", 1, "tick", ("tick",), dtype="int64", at_end=True,
                            doc="tick of the plant state the encoders show")

    def step(self, ctx: Context, state: None) -> None:
        self.boards.set_motor_angles(ctx.u[0])
        ctx.y[0][0] = ctx.tick + 1
