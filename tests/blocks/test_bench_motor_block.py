"""The bench motor block against the device model's own functions (`brahma.io.sim.bench_motor`,
the device node's motor): the same codes give the same counts, current codes and angles, a
held code stays latched, the hold disables the amplifier, and a reset keeps the noise."""

from __future__ import annotations

import numpy as np
import pytest
from helpers.blocks import BlockHarness

from brahma.blocks.bench_motor import NO_CODE, BenchMotorBlock
from brahma.io.counter import to_signed
from brahma.io.sim import bench_motor as bm
from brahma.rt import ParamServer

H = 1e-3


def _models():
    out = [bm.build_named("bench-1", seed=s) for s in (1, 2)]
    return [m for m, _ in out], [seed for _, seed in out]


def _driven(codes, steps):
    """Two motors stepped `steps` times with `codes` held: (block, harness, models)."""
    models, seeds = _models()
    block = BenchMotorBlock(models, ("a", "b"), seeds=seeds)
    h = BlockHarness(block, ParamServer(), H)
    for k in range(steps):
        h.step(k, codes)
    return block, h, models


def test_the_block_steps_the_device_models_as_the_node_does():
    models, seeds = _models()
    h = BlockHarness(BenchMotorBlock(models, ("a", "b"), seeds=seeds), ParamServer(), H)
    ref = [bm.initial_state(m, s) for m, s in zip(models, seeds, strict=True)]
    rng = np.random.default_rng(5)
    for k in range(300):
        codes = rng.integers(1024, 3072, 2) if k % 50 else np.array([2048, 2048])
        h.step(k, codes)
        for i, (m, x) in enumerate(zip(models, ref, strict=True)):
            bm.set_dac_code(m, x, int(codes[i]))
            bm.advance(m, x, H)
            assert h.y[0][i] == int(to_signed(bm.read_counts(m, x))), (k, i)
            assert h.y[1][i] == bm.read_current_code(m, x)
            assert h.y[2][i] == x.theta_c
    assert np.abs(h.y[0]).max() > 100  # the motors turned


def test_no_code_keeps_the_latched_one_and_a_step_advances_by_its_dt():
    models, seeds = _models()
    block = BenchMotorBlock(models, ("a", "b"), seeds=seeds)
    states, ctx = block.create_state(), block.context(H)
    ref = [bm.initial_state(m, s) for m, s in zip(models, seeds, strict=True)]
    block.latch_codes(states, [3500, 600])  # between two steps: at once
    assert [x.dac_volts for x in states] == [
        float(m.dac.code_to_volts(c)) for m, c in zip(models, (3500, 600), strict=True)]
    assert ctx.u[0].tolist() == [NO_CODE, NO_CODE]
    ctx.dt = 3 * H  # e.g. a free-running node two periods late
    block.step(ctx, states)
    for m, x, c in zip(models, ref, (3500, 600), strict=True):
        bm.set_dac_code(m, x, c)
        bm.advance(m, x, 3 * H)
    assert [x.theta_m for x in states] == [x.theta_m for x in ref]
    assert all(x.enabled for x in states) and states[0].time_s == pytest.approx(3 * H)


def test_a_motor_that_is_not_finite_keeps_its_reading_and_is_named():
    block, h, _ = _driven([3500, 3500], 50)
    before = [int(v) for v in h.y[0]]
    assert block.read(h.ctx, h.state) is None
    h.state[1].omega_m = float("nan")
    h.step(50, [3500, 3500])
    assert block.read(h.ctx, h.state) == 1
    assert h.y[0][1] == before[1] and h.y[0][0] != before[0]


def test_the_hold_disables_the_amplifiers():
    block, h, models = _driven([3500, 600], 100)
    block.hold = True
    h.step(100, [3500, 600])
    assert all(not x.enabled and bm.armature_voltage(m, x) == 0.0
               for m, x in zip(models, h.state, strict=True))
    block.hold = False
    h.step(101, [3500, 600])
    assert all(x.enabled for x in h.state)


def test_reset_puts_each_motor_at_rest_keeping_its_state_object_and_noise():
    block, h, _ = _driven([3500, 600], 100)
    objects, rngs = list(h.state), [x.rng for x in h.state]
    block.reset(h.state)
    assert all(x is y for x, y in zip(h.state, objects, strict=True))
    assert all(x.rng is r for x, r in zip(h.state, rngs, strict=True))
    assert all(x.theta_m == 0.0 and x.time_s == 0.0 and not x.enabled for x in h.state)


def test_one_model_per_signal():
    models, _ = _models()
    with pytest.raises(ValueError, match="one model per signal"):
        BenchMotorBlock(models, ("a",))
