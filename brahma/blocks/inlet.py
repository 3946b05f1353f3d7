"""A port fed from outside the diagram (a frame from the link, a value from a test): `put` a
value between steps, the block outputs it at its next step."""

from __future__ import annotations

import numpy as np

from brahma.blocks.block import Block, Context


class Inlet(Block):
    """Outputs the last value `put` (zeros before the first)."""

    def __init__(self, name: str, signals: tuple[str, ...], unit: str, divisor: int, *,
                 dtype: str = "float64", doc: str = "") -> None:
        super().__init__(name, divisor)
        self.declare_output("y", len(signals), unit, signals, dtype=dtype, doc=doc)
        self._value = self.outputs[0].zeros()

    def put(self, value: np.ndarray) -> None:
        self._value[:] = value

    def step(self, ctx: Context, state: None) -> None:
        ctx.y[0][:] = self._value
