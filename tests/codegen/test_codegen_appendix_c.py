"""The generated Appendix C servo against `AppendixCBlock` (with `AppendixCServo`), sample for
sample: both do the same scalar operations in the same order, so every output is bit-identical.
The run covers a reference step, the ±10 V clamp, the 24-bit counter wrap and the safety reset
(|theta| > 500 rad arms a reset of that channel's servo for the next call)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from brahma.blocks.appendix_c import AppendixCBlock
from brahma.codegen.appendix_c_c import appendix_c_params, appendix_c_spec, appendix_c_unit
from brahma.codegen.runtime import Model
from brahma.control.appendix_c import AppendixCServo
from brahma.io.counter import COUNTER_BITS, to_signed
from brahma.io.encoder import EncoderModel, angle_to_counts

STEPS = 600
TS = 4e-3


def inputs(enc: EncoderModel) -> tuple[np.ndarray, np.ndarray]:
    """(counts, refs), (STEPS, 3): channel 0 follows a step slowly; channel 1 starts just
    below the register wrap and oscillates; channel 2 runs away past the 500 rad safety limit
    (and back), so its servo resets."""
    t = np.arange(STEPS)[:, None] * TS
    ramp = np.minimum(t, 1.2) * 600.0 - np.maximum(t - 1.2, 0.0) * 600.0
    theta = np.hstack([2.0 * (1 - np.exp(-t / 0.2)), 0.5 * np.sin(8 * t), ramp])
    offset = np.array([0, (1 << (COUNTER_BITS - 1)) - 40, 0])
    refs = np.hstack([np.where(t >= 0.04, 2.0, 0.0), 0.1 * np.cos(3 * t), np.full_like(t, 1.0)])
    return to_signed(angle_to_counts(enc, theta) + offset), refs


@pytest.mark.parametrize("zero_encoder", [True, False])
def test_appendix_c_is_bit_identical(hand, build_c, zero_encoder: bool) -> None:
    enc = EncoderModel.from_actuator(hand.actuator)
    block = AppendixCBlock(AppendixCServo(zero_encoder_on_reset=zero_encoder), enc,
                           ("a", "b", "c"), 4)
    params = appendix_c_params(block)
    c = Model(build_c(appendix_c_unit(appendix_c_spec(block), params)), params)
    state = block.create_state()
    counts, refs = inputs(enc)
    y = [np.zeros(3, dtype=np.int64), np.zeros(3), np.zeros(3)]
    py, cc = [], []
    for k in range(STEPS):
        block.step(SimpleNamespace(u=[counts[k], refs[k]], y=y, params=None), state)
        c["in_counts"][:] = counts[k]
        c["in_theta_ref"][:] = refs[k]
        c.step()
        py.append(np.concatenate([y[0], y[1], y[2]]))
        cc.append(np.concatenate([c["dac_codes"], c["theta"], c["command"]]))
    py, cc = np.array(py), np.array(cc)
    assert np.array_equal(cc, py)
    command = py[:, 6:]
    assert np.any(np.abs(command) == 10.0) and np.any(np.abs(command) < 9.0)  # clamp in & out
    assert np.any(np.abs(np.diff(counts[:, 1])) > 1 << (COUNTER_BITS - 1))  # channel 1 wrapped
    theta2 = py[:, 5]
    assert np.max(np.abs(theta2)) > 500.0  # channel 2 passed the safety limit ...
    if zero_encoder:  # ... and its reset zeroed the position it uses
        assert np.any(np.diff(theta2) < -400.0)


def test_gain_swap_at_the_next_sample(hand, build_c) -> None:
    enc = EncoderModel.from_actuator(hand.actuator)
    block = AppendixCBlock(AppendixCServo(), enc, ("a",), 4)
    params = appendix_c_params(block)
    c = Model(build_c(appendix_c_unit(appendix_c_spec(block), params)), params)
    c["in_theta_ref"][:] = 0.05
    for _ in range(5):
        c.step()
    u0 = float(c["command"][0])
    doubled = type(params)(**{**params.__dict__, "k_int": 2 * params.k_int})
    c.write_params(doubled)
    assert float(c["command"][0]) == u0 and c.m.params[c.m.active].k_int == params.k_int
    c.step()
    assert c.m.params[c.m.active].k_int == 2 * params.k_int
