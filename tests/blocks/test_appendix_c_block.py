"""The Appendix C servo block: per channel it is `AppendixCServo` on the unwrapped counts (the
servo takes its first position as the encoder's zero, the C code's reset), and its codes are
the IP220's for the clamped volts."""

from __future__ import annotations

import numpy as np
import pytest
from helpers.blocks import BlockHarness

from brahma.blocks.appendix_c import AppendixCBlock
from brahma.control.appendix_c import AppendixCServo
from brahma.io.codes import IP_BIPOLAR_10V_12BIT
from brahma.io.encoder import EncoderModel
from brahma.model.params import load_hand
from brahma.rt import ParamServer

ENCODER = EncoderModel.from_actuator(load_hand().actuator)
TOP = 2**23 - 1  # the largest signed 24-bit counter reading


def test_each_channel_is_the_servo_on_its_own_unwrapped_counts():
    h = BlockHarness(AppendixCBlock(AppendixCServo(), ENCODER, ("a", "b"), 4), ParamServer(),
                     1e-3)
    servo = AppendixCServo()
    states = [servo.create_state(), servo.create_state()]
    # channel a counts up through the 24-bit wrap; channel b starts away from 0
    readings = [(TOP - 2, 500), (TOP, 520), (-(2**23) + 1, 560), (-(2**23) + 40, 600)]
    unwrapped = [(TOP - 2, 500), (TOP, 520), (TOP + 2, 560), (TOP + 41, 600)]
    for k, (reading, counts) in enumerate(zip(readings, unwrapped, strict=True)):
        h.step(4 * k, np.array(reading), [1.0, -2.0])
        for i in range(2):
            out = servo.step(states[i], counts[i] * ENCODER.rad_per_count, (1.0, -2.0)[i])
            assert h.y[1][i] == out.theta
            assert out.theta == pytest.approx((counts[i] - unwrapped[0][i])
                                              * ENCODER.rad_per_count, abs=1e-9)
            assert h.y[2][i] == out.u
            assert h.y[0][i] == IP_BIPOLAR_10V_12BIT.volts_to_code(out.u)
    assert np.all(np.abs(h.y[2]) > 0)
