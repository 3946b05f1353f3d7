"""A signal source as a block: y = f(t), a reference or test signal given as a function of time
(no parameters; `brahma.blocks.reference.ReferenceBlock` is the tunable one of the target).

    output  y   f(t), broadcast to the port's size
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from brahma.blocks.block import Block, Context


class SourceBlock(Block):
    """y = f(ctx.t) every `divisor`-th tick (module docstring)."""

    def __init__(self, name: str, signals: tuple[str, ...], unit: str, divisor: int,
                 f: Callable[[float], np.ndarray | float], doc: str = "") -> None:
        super().__init__(name, divisor)
        self.f = f
        self.declare_output("y", len(signals), unit, signals, doc=doc)

    def step(self, ctx: Context, state: None) -> None:
        ctx.y[0][:] = self.f(ctx.t)
