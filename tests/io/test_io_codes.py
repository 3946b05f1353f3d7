"""Bit-exact volts <-> code tables of the IP220/IP320 converters (offset binary, 12 bit,
LSB = 20 V / 4096 = 4.8828125 mV, ties to even)."""

import numpy as np
import pytest

from brahma.io.codes import IP_BIPOLAR_10V_12BIT, code_to_volts, volts_to_code

LSB = 20.0 / 4096  # 0.0048828125, exact in binary

VOLTS_TO_CODE = [
    (-10.0, 0),
    (-10.0 - LSB, 0),  # beyond range: clamped
    (-1e9, 0),
    (-10.0 + 0.5 * LSB, 0),  # tie between 0 and 1 -> even
    (-10.0 + 1.5 * LSB, 2),  # tie between 1 and 2 -> even
    (-LSB, 2047),
    (-0.5 * LSB, 2048),  # tie -> even (0 V)
    (-1.5 * LSB, 2046),  # tie between 2046 and 2047 -> even
    (-0.0, 2048),
    (0.0, 2048),
    (0.5 * LSB, 2048),  # tie -> even
    (np.nextafter(0.5 * LSB, 1.0), 2049),  # just past the tie
    (np.nextafter(0.5 * LSB, 0.0), 2048),
    (LSB, 2049),
    (1.5 * LSB, 2050),  # tie -> even
    (2.5 * LSB, 2050),  # tie -> even
    (1.0, 2253),  # 1 V / LSB = 204.8 -> 205
    (-1.0, 1843),  # -204.8 -> -205
    (10.0 - LSB, 4095),  # +9.9951171875 V, the top code
    (10.0 - 0.5 * LSB, 4095),  # tie 2047.5 -> 2048 -> clamped to 4095
    (10.0, 4095),  # +10 V is not representable: clamped
    (1e9, 4095),
]


@pytest.mark.parametrize(("volts", "code"), VOLTS_TO_CODE)
def test_volts_to_code_table(volts, code):
    assert int(volts_to_code(volts)) == code


def test_code_to_volts_edges():
    assert float(code_to_volts(0)) == -10.0
    assert float(code_to_volts(1)) == -10.0 + LSB
    assert float(code_to_volts(2048)) == 0.0
    assert float(code_to_volts(4095)) == 9.9951171875


def test_every_code_round_trips_and_is_monotone():
    codes = np.arange(4096)
    volts = code_to_volts(codes)
    assert np.array_equal(volts_to_code(volts), codes)
    assert np.all(np.diff(volts) == LSB)


def test_vectorized_equals_scalar():
    v = np.linspace(-11, 11, 1001)
    assert np.array_equal(volts_to_code(v), [int(volts_to_code(x)) for x in v])


def test_converter_constants():
    c = IP_BIPOLAR_10V_12BIT
    assert (c.lsb, c.zero_code, c.max_code) == (LSB, 2048, 4095)
