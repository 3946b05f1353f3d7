"""Stepping one block by hand, as its diagram task would (for unit tests of a block)."""

from __future__ import annotations

from typing import Any

from brahma.blocks.block import Block, Context
from brahma.rt.params import ParamServer


class BlockHarness:
    """One block with its own input and output buffers: set `u`, call `step`, read `y`."""

    def __init__(self, block: Block, params: ParamServer, base_period_s: float) -> None:
        self.block, self.params = block, params
        self.ctx = Context([p.zeros() for p in block.inputs], [p.zeros() for p in block.outputs],
                           block.divisor * base_period_s)
        self.state = block.create_state()
        self.base_period_s = base_period_s

    @property
    def u(self) -> list:
        return self.ctx.u

    @property
    def y(self) -> list:
        return self.ctx.y

    def step(self, tick: int, *inputs: Any) -> None:
        """Step at `tick` with `inputs` (in port order) copied into the input buffers."""
        for buf, value in zip(self.ctx.u, inputs, strict=True):
            buf[...] = value
        ctx = self.ctx
        ctx.tick, ctx.t, ctx.params = tick, tick * self.base_period_s, self.params.snapshot()
        self.block.step(ctx, self.state)
