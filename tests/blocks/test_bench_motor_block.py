"""The bench motor block against the device model's own functions (`brahma.io.sim.bench_motor`,
the device node's motor): the same codes give the same counts, current codes and angles, and
the hold disables the amplifier."""

from __future__ import annotations

import numpy as np
import pytest
from helpers.blocks import BlockHarness

from brahma.blocks.bench_motor import BenchMotorBlock
from brahma.io.counter import to_signed
from brahma.io.sim import bench_motor as bm
from brahma.rt import ParamServer

H = 1e-3


def _models():
    out = [bm.build_named("bench-1", seed=s) for s in (1, 2)]
    return [m for m, _ in out], [seed for _, seed in out]


def test_the_block_steps_the_device_models_as_the_node_does():
    models, seeds = _models()
    h = BlockHarness(BenchMotorBlock(models, ("a", "b"), H, seeds=seeds), ParamServer(), H)
    ref = [bm.initial_state(m, s) for m, s in zip(models, seeds, strict=True)]
    rng = np.random.default_rng(5)
    for k in range(300):
        codes = rng.integers(1024, 3072, 2) if k % 50 else np.array([2048, 2048])
        h.step(k, codes)
        for i, (m, x) in enumerate(zip(models, ref, strict=True)):
            assert h.y[0][i] == int(to_signed(bm.read_counts(m, x))), (k, i)
            assert h.y[1][i] == bm.read_current_code(m, x)
            assert h.y[2][i] == x.theta_c
            bm.set_dac_code(m, x, int(codes[i]))
            bm.advance(m, x, H)
    assert np.abs(h.y[0]).max() > 100  # the motors turned


def test_the_hold_disables_the_amplifiers():
    models, seeds = _models()
    block = BenchMotorBlock(models, ("a", "b"), H, seeds=seeds)
    h = BlockHarness(block, ParamServer(), H)
    for k in range(100):
        h.step(k, [3500, 600])
    block.hold = True
    h.step(100, [3500, 600])
    assert all(not x.enabled and bm.armature_voltage(m, x) == 0.0
               for m, x in zip(models, h.state, strict=True))
    block.hold = False
    h.step(101, [3500, 600])
    assert all(x.enabled for x in h.state)


def test_one_model_per_signal():
    models, _ = _models()
    with pytest.raises(ValueError, match="one model per signal"):
        BenchMotorBlock(models, ("a",), H)
