"""Simulated IP220 DAC and IP320 ADC: writes, reads, raw codes and rejected values."""

import numpy as np
import pytest

from brahma.io import ChannelError, ValueRangeError
from brahma.io.sim import SimIp220, SimIp320

LSB = 20.0 / 4096


@pytest.fixture
def dac():
    board = SimIp220()
    board.configure()
    board.activate()
    return board


@pytest.fixture
def adc():
    board = SimIp320()
    board.configure()
    board.activate()
    return board


def test_dac_starts_at_zero_volts(dac):
    assert np.array_equal(dac.output_codes(), np.full(16, 2048))
    assert np.array_equal(dac.output_volts(), np.zeros(16))


def test_dac_write_all_channels(dac):
    volts = np.linspace(-10, 10, 16)
    dac.write(volts)
    assert dac.output_codes()[0] == 0 and dac.output_codes()[-1] == 4095
    assert np.all(np.abs(dac.output_volts()[:-1] - volts[:-1]) <= LSB / 2)


def test_dac_write_selected_channels_keeps_others(dac):
    dac.write([1.0, -1.0], channels=[2, 7])
    dac.write(LSB, channels=5)
    codes = dac.output_codes()
    assert (codes[2], codes[7], codes[5]) == (2253, 1843, 2049)
    assert np.count_nonzero(codes != 2048) == 3


def test_dac_write_codes(dac):
    dac.write_codes([0, 4095, 2049], channels=[0, 1, 2])
    assert dac.output_volts()[:3].tolist() == [-10.0, 9.9951171875, LSB]


@pytest.mark.parametrize("codes", [[4096], [-1], [1.5], [True]])
def test_dac_write_codes_range(dac, codes):
    dac.write(3.0, channels=0)
    with pytest.raises(ValueRangeError, match=r"code|integers"):
        dac.write_codes(codes, channels=[4])
    assert np.all(dac.output_codes() == 2048)  # a rejected write is a fault: 0 V


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_dac_rejects_non_finite_and_goes_safe(dac, bad):
    dac.write(np.full(16, 5.0))
    with pytest.raises(ValueRangeError, match="not finite"):
        dac.write([1.0, bad], channels=[0, 1])
    assert np.all(dac.output_codes() == 2048)
    assert "not finite" in dac.last_fault
    dac.write(2.0, channels=0)  # the board stays active: the next valid write applies
    assert dac.output_codes()[0] == 2458  # 2 V / LSB = 409.6 -> 410


@pytest.mark.parametrize("channels", [16, -1, [0, 0], [1.0]])
def test_dac_channel_checks(dac, channels):
    dac.write(np.full(16, 5.0))
    with pytest.raises(ChannelError):
        dac.write(np.ones(np.size(channels)), channels=channels)
    assert np.all(dac.output_codes() == 2048)


def test_dac_value_count_must_match(dac):
    with pytest.raises(ValueRangeError, match="expected 16"):
        dac.write(np.zeros(15))


def test_dac_deactivate_is_zero_volts(dac):
    dac.write(np.full(16, -7.5))
    dac.deactivate()
    assert np.all(dac.output_volts() == 0.0)
    dac.activate()
    assert np.all(dac.output_volts() == 0.0)


def test_adc_codes_and_volts(adc):
    adc.set_input_volts([-12.0, -10.0, 0.5 * LSB, 1.0, 9.999, 30.0], channels=[0, 1, 2, 3, 4, 5])
    assert adc.read_codes([0, 1, 2, 3, 4, 5]).tolist() == [0, 0, 2048, 2253, 4095, 4095]
    assert adc.read_volts([3])[0] == (2253 - 2048) * LSB
    assert adc.read().shape == (16,)
    assert np.array_equal(adc.read(), adc.read_volts())


def test_adc_samples_at_read_time(adc):
    adc.set_input_volts(1.0, channels=0)
    first = adc.read_codes(0)[0]
    adc.set_input_volts(-1.0, channels=0)
    assert (first, adc.read_codes(0)[0]) == (2253, 1843)


def test_adc_plant_side_rejects_non_finite(adc):
    with pytest.raises(ValueRangeError):
        adc.set_input_volts(np.nan, channels=0)


def test_adc_channel_out_of_range(adc):
    with pytest.raises(ChannelError, match=r"channel 16 out of range; this board has channels "
                                            r"0\.\.15"):
        adc.read_codes([16])
