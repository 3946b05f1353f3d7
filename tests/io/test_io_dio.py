"""Simulated MVIP341: direction register, writes, read-back, errors, safe state."""

import numpy as np
import pytest

from brahma.io import ChannelError, DriverConfigError, ValueRangeError
from brahma.io.sim import SimMvip341

MASK = (1 << 0) | (1 << 2) | (1 << 19) | (1 << 20) | (1 << 39)  # both halves, both ends


@pytest.fixture
def dio():
    board = SimMvip341()
    board.configure({"output_mask": MASK})
    board.activate()
    return board


def test_direction_register(dio):
    assert dio.output_channels.tolist() == [0, 2, 19, 20, 39]
    assert dio.outputs.sum() == 5


def test_write_all_outputs_in_order(dio):
    dio.write([1, 0, True, 1, 1])
    assert np.flatnonzero(dio.driven_levels()).tolist() == [0, 19, 20, 39]


def test_read_back_outputs_and_external_inputs(dio):
    dio.write([True, True], channels=[2, 39])
    dio.set_input_levels([True, True, True], channels=[1, 2, 38])  # 2 is an output
    levels = dio.read()
    assert levels[[1, 38]].tolist() == [True, True]  # inputs: the external level
    assert levels[[2, 39]].tolist() == [True, True]  # outputs: read-back of the latch
    dio.write(False, channels=2)
    assert not dio.read([2])[0]  # the driven level wins over the external one
    assert not levels[3]


def test_writing_an_input_is_an_error_and_goes_safe(dio):
    dio.write([1, 1, 1, 1, 1])
    with pytest.raises(ChannelError, match="channel 1 is an input"):
        dio.write([1, 1], channels=[0, 1])
    assert not dio.driven_levels().any()


@pytest.mark.parametrize("levels", [[2], [0.5], ["1"]])
def test_levels_must_be_logic(dio, levels):
    with pytest.raises(ValueRangeError):
        dio.write(levels, channels=[0])


def test_channel_range(dio):
    with pytest.raises(ChannelError, match=r"0\.\.39"):
        dio.read([40])


@pytest.mark.parametrize("mask", [-1, 1 << 40, True, 1.0, "0xff"])
def test_bad_output_mask(mask):
    with pytest.raises(DriverConfigError, match="output_mask"):
        SimMvip341().configure({"output_mask": mask})


def test_default_is_all_inputs():
    board = SimMvip341()
    board.configure()
    board.activate()
    assert board.output_channels.size == 0
    with pytest.raises(ChannelError, match="input"):
        board.write(True, channels=0)


def test_deactivate_drives_low(dio):
    dio.write([1, 1, 1, 1, 1])
    dio.deactivate()
    assert not dio.driven_levels().any()


def test_new_direction_register_drops_old_latches(dio):
    dio.write([1, 1, 1, 1, 1])
    dio.deactivate()
    dio.configure({"output_mask": 1 << 5})
    dio.activate()
    assert not dio.driven_levels().any()
    assert dio.output_channels.tolist() == [5]
