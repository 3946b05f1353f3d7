"""The bench motor as a block: IP220 codes in, encoder counts and current-monitor codes out (spec
§0 hybrid HIL, §3; thesis Fig. 5.24-5.26). A thin adapter over `brahma.io.sim.bench_motor`
(the device node's motor model: full armature, stick-slip friction, backlash, load, sensors).

    input   dac_code      IP220 code per motor (offset binary), latched at the step
    outputs counts        signed 24-bit encoder counter at the start of the step
            current_code  IP320 code of the current monitor at the start of the step
            angle         load (joint) angle theta_c at the start of the step (rad)

`hold` True disables every amplifier (0 V at the armature: an E-stop or a watchdog) until it is
False again and a code is latched.
"""

from __future__ import annotations

from collections.abc import Sequence

from brahma.blocks.block import Block, Context
from brahma.io.counter import to_signed
from brahma.io.sim import bench_motor as bm


class BenchMotorBlock(Block):
    """One bench motor per signal; each step advances them by the block's period."""

    def __init__(self, models: Sequence[bm.DeviceModel], signals: tuple[str, ...],
                 period_s: float, divisor: int = 1, name: str = "bench_motor",
                 seeds: Sequence[int | None] | None = None) -> None:
        super().__init__(name, divisor)
        if len(models) != len(signals):
            raise ValueError(f"{name}: one model per signal, got {len(models)} models for "
                             f"{len(signals)} signals")
        if not period_s > 0:
            raise ValueError(f"{name}: period_s must be > 0, got {period_s!r}")
        self.models, self.period_s = tuple(models), float(period_s)
        self.seeds = tuple(seeds) if seeds is not None else (None,) * len(models)
        self.hold = False
        s = signals
        self.declare_input("dac_code", len(s), "IP220 code", s, dtype="int64")
        self.declare_output("counts", len(s), "counter reading", s, dtype="int64",
                            doc="signed 24-bit encoder counters")
        self.declare_output("current_code", len(s), "IP320 code", s, dtype="int64",
                            doc="current monitor, through the ADC")
        self.declare_output("angle", len(s), "rad", s, doc="load angles theta_c")

    def create_state(self) -> list[bm.DeviceState]:
        return [bm.initial_state(m, seed) for m, seed in zip(self.models, self.seeds,
                                                               strict=True)]

    def step(self, ctx: Context, states: list[bm.DeviceState]) -> None:
        (codes,), (counts, current, angle) = ctx.u, ctx.y
        for i, (m, x) in enumerate(zip(self.models, states, strict=True)):
            counts[i] = int(to_signed(bm.read_counts(m, x)))
            current[i] = bm.read_current_code(m, x)
            angle[i] = x.theta_c
            if self.hold:
                bm.set_enabled(x, False)
            else:
                bm.set_dac_code(m, x, int(codes[i]))
            bm.advance(m, x, self.period_s)
