"""The bench motor as a block: IP220 codes in, encoder counts and current-monitor codes out (spec
§0 hybrid HIL, §3; thesis Fig. 5.24-5.26). A thin adapter over `brahma.io.sim.bench_motor`
(full armature, stick-slip friction, backlash, load, sensors). The device node
(`brahma.hil.nodes.device`) runs its motors through it.

    input   dac_code      IP220 code per motor (offset binary), latched at the start of the
                          step; NO_CODE keeps the one latched (zero-order hold)
    outputs counts        signed 24-bit encoder counter at the end of the step (`at_end`)
            current_code  IP320 code of the current monitor at the end of the step
            angle         load (joint) angle theta_c at the end of the step (rad)

A step latches, advances every motor by `ctx.dt` (the block's period in a diagram) and reads
the sensors. A motor whose state is no longer finite keeps its last reading (`read` names
it). `hold` True disables every amplifier (0 V at the armature: an E-stop or a watchdog) until
it is False again and a code is latched.

The step's parts also serve on their own, for a motor on a clock of its own (the device node):
`latch_codes` when a code arrives, then `advance` (by `ctx.dt`, the time elapsed) and `read`;
`disable` and `reset` act at once (a watchdog, a reset). The hot loops index the motors (no
zip): they run every millisecond.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from brahma.blocks.block import Block, Context
from brahma.io.counter import to_signed
from brahma.io.sim import bench_motor as bm

NO_CODE = -1  # dac_code input: keep the code latched


class BenchMotorBlock(Block):
    """One bench motor per signal (module docstring). Its state: one `DeviceState` per motor,
    changed in place only (the objects stay the same for the whole run)."""

    def __init__(self, models: Sequence[bm.DeviceModel], signals: tuple[str, ...],
                 divisor: int = 1, name: str = "bench_motor",
                 seeds: Sequence[int | np.random.SeedSequence | None] | None = None) -> None:
        super().__init__(name, divisor)
        if len(models) != len(signals):
            raise ValueError(f"{name}: one model per signal, got {len(models)} models for "
                             f"{len(signals)} signals")
        self.models = tuple(models)
        self.seeds = tuple(seeds) if seeds is not None else (None,) * len(models)
        self.hold = False
        self._motors = tuple(range(len(models)))
        s = signals
        self.declare_input("dac_code", len(s), "IP220 code", s, dtype="int64",
                           doc=f"codes to latch ({NO_CODE}: keep the one latched)")
        self.declare_output("counts", len(s), "counter reading", s, dtype="int64",
                            at_end=True, doc="signed 24-bit encoder counters")
        self.declare_output("current_code", len(s), "IP320 code", s, dtype="int64",
                            at_end=True, doc="current monitor, through the ADC")
        self.declare_output("angle", len(s), "rad", s, at_end=True, doc="load angles theta_c")

    def create_state(self) -> list[bm.DeviceState]:
        return [bm.initial_state(m, seed) for m, seed in zip(self.models, self.seeds,
                                                               strict=True)]

    def context(self, period_s: float) -> Context:
        """Buffers to step the block by hand (outside a diagram); the input at NO_CODE."""
        ctx = Context([p.zeros() for p in self.inputs], [p.zeros() for p in self.outputs],
                      period_s)
        ctx.u[0].fill(NO_CODE)
        return ctx

    def step(self, ctx: Context, states: list[bm.DeviceState]) -> None:
        self.latch_codes(states, ctx.u[0].tolist())
        self.advance(ctx, states)
        self.read(ctx, states)

    def latch_codes(self, states: list[bm.DeviceState], codes: Sequence[int]) -> None:
        """Latch one code per motor (each but NO_CODE, which keeps the one latched) and enable
        its amplifier; on hold, disable every amplifier instead."""
        if self.hold:
            self.disable(states)
            return
        models = self.models
        for i in self._motors:
            if codes[i] != NO_CODE:
                bm.set_dac_code(models[i], states[i], codes[i])

    def advance(self, ctx: Context, states: list[bm.DeviceState]) -> None:
        """Every motor over `ctx.dt` with the code it has latched (zero-order hold)."""
        dt, models = ctx.dt, self.models
        for i in self._motors:
            bm.advance(models[i], states[i], dt)

    def read(self, ctx: Context, states: list[bm.DeviceState]) -> int | None:
        """Sample every finite motor's sensors into the outputs (noise drawn); returns the
        index of the first motor whose state is not finite (it keeps its reading), or None."""
        (counts, current, angle), models = ctx.y, self.models
        bad = None
        for i in self._motors:
            m, x = models[i], states[i]
            if not x.finite:
                bad = i if bad is None else bad
                continue
            counts[i] = int(to_signed(bm.read_counts(m, x)))
            current[i] = bm.read_current_code(m, x)
            angle[i] = x.theta_c
        return bad

    @staticmethod
    def disable(states: Sequence[bm.DeviceState], which: Iterable[int] | None = None) -> None:
        """The amplifier of the motors `which` (default: all) off: 0 V at the armature."""
        for i in range(len(states)) if which is None else which:
            bm.set_enabled(states[i], False)

    def reset(self, states: list[bm.DeviceState]) -> None:
        """Every motor at rest as `create_state` leaves it (amplifier off, count 0), each state
        object kept and its noise stream continuing."""
        for m, x in zip(self.models, states, strict=True):
            fresh = bm.initial_state(m)
            fresh.rng = x.rng
            x.__dict__.update(fresh.__dict__)
