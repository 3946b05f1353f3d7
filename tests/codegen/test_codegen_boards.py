"""The generated boards against the simulated ones (`SimBoardSet`, `SimIp320`, the encoder's
floor quantization): integers, so equal, at the quantization edges and across the 24-bit wrap."""

from __future__ import annotations

import math

import numpy as np
import pytest

from brahma.blocks.sim_boards import SimBoardSet
from brahma.codegen.boards_c import boards_spec, boards_unit
from brahma.codegen.runtime import view
from brahma.io.codes import IP_BIPOLAR_10V_12BIT as CONV
from brahma.io.counter import COUNTER_BITS
from brahma.io.encoder import EncoderModel, angle_to_counts
from brahma.io.sim import SimIp320

N = 12  # the 3-finger rig: one IP220, three IP-Quadrature boards


@pytest.fixture(scope="module")
def encoder(hand) -> EncoderModel:
    return EncoderModel.from_actuator(hand.actuator)


@pytest.fixture(scope="module")
def boards(build_c, encoder):
    return build_c(boards_unit(boards_spec(N, encoder, COUNTER_BITS, CONV)))


def new(boards):
    m = boards.ffi.new("brahma_boards_M *")
    boards.lib.brahma_boards_init(m)
    return m


def arr(boards, field) -> np.ndarray:
    return view(boards.ffi, field)


def edge_volts() -> np.ndarray:
    """Volts at and next to every kind of edge: codes, half-codes (ties to even), the ends."""
    lsb = CONV.lsb
    k = np.array([-2049, -2048, -2047, -1, 0, 1, 2, 3, 1000, 2046, 2047, 2048])
    base = np.concatenate([k * lsb, (k + 0.5) * lsb, [-10.0, 10.0, -1e3, 1e3, 0.0, -0.0]])
    return np.concatenate([base, np.nextafter(base, np.inf), np.nextafter(base, -np.inf)])


def test_dac_quantization_at_the_edges(boards) -> None:
    v = edge_volts()
    lib = boards.lib
    got = np.array([lib.brahma_boards_volts_to_code(float(x)) for x in v])
    assert np.array_equal(got, CONV.volts_to_code(v))
    assert {0, CONV.zero_code, CONV.max_code} <= set(got.tolist())  # both ends and 0 V seen


def test_dac_write_and_pins_match_the_sim_boards(boards, encoder) -> None:
    sim = SimBoardSet(N, encoder)
    sim.bring_up()
    m = new(boards)
    boards.lib.brahma_boards_activate(m)
    v = edge_volts()
    for i in range(0, len(v) - N, 5):
        volts = v[i:i + N]
        sim.write_codes(CONV.volts_to_code(volts))
        arr(boards, m.in_volts)[:] = volts
        assert boards.lib.brahma_boards_write_volts(m) == 0
        boards.lib.brahma_boards_dac_pins(m)
        assert np.array_equal(arr(boards, m.dac_codes), sim.dac_codes())
        assert np.array_equal(arr(boards, m.pin_volts), sim.dac_volts())


def test_rejected_writes_go_to_0_volts(boards) -> None:
    m = new(boards)
    lib = boards.lib
    arr(boards, m.in_volts)[:] = 5.0
    assert lib.brahma_boards_write_volts(m) == 0
    arr(boards, m.in_volts)[3] = math.nan
    assert lib.brahma_boards_write_volts(m) == -1
    assert np.all(arr(boards, m.dac_codes) == CONV.zero_code)
    arr(boards, m.in_codes)[:] = 100
    arr(boards, m.in_codes)[5] = CONV.max_code + 1
    assert lib.brahma_boards_write_codes(m) == -1
    assert np.all(arr(boards, m.dac_codes) == CONV.zero_code)
    arr(boards, m.in_codes)[5] = CONV.max_code
    assert lib.brahma_boards_write_codes(m) == 0
    assert arr(boards, m.dac_codes)[5] == CONV.max_code


def test_encoder_floor_at_cell_edges(boards, encoder) -> None:
    step = encoder.rad_per_count
    k = np.array([-3, -1, 0, 1, 2, 1999, 2000, 10**6, (1 << 23) - 1, 1 << 23, -(1 << 23)])
    edges = k * step
    angles = np.concatenate([edges, np.nextafter(edges, np.inf), np.nextafter(edges, -np.inf),
                             [-1e-9, 1e-300, -0.0]])
    got = [boards.lib.brahma_boards_floor_cells(float(a), step) for a in angles]
    assert np.array_equal(got, angle_to_counts(encoder, angles))


def test_counters_match_the_sim_boards_across_the_wrap(boards, encoder) -> None:
    sim = SimBoardSet(N, encoder)
    m = new(boards)
    lib = boards.lib
    start = np.linspace(-1.0, 1.0, N)  # counters zeroed here (bring_up / activate)
    sim.set_motor_angles(start)
    arr(boards, m.in_shaft_angle)[:] = start
    assert lib.brahma_boards_encoder_shafts(m) == 0
    sim.bring_up()
    lib.brahma_boards_activate(m)
    wrap = (1 << (COUNTER_BITS - 1)) * encoder.rad_per_count  # half the register, in rad
    sign = np.where(np.arange(N) % 2, -1.0, 1.0)
    seen_wrap = False
    for t in np.linspace(0.0, 2.2, 400):  # out past +-2^23 counts and further
        angles = start + sign * wrap * t + 0.3 * np.sin(7 * t)
        sim.set_motor_angles(angles)
        arr(boards, m.in_shaft_angle)[:] = angles
        assert lib.brahma_boards_encoder_shafts(m) == 0
        lib.brahma_boards_read_counts(m)
        c = arr(boards, m.counts)
        assert np.array_equal(c, sim.read_counts())
        seen_wrap |= bool(np.any(np.sign(c) == -sign) and t > 1.01)
    assert seen_wrap  # some counter read the other sign after passing 2^23 counts
    arr(boards, m.in_shaft_angle)[2] = math.inf
    assert lib.brahma_boards_encoder_shafts(m) == -1  # rejected, nothing changed
    lib.brahma_boards_read_counts(m)
    assert np.array_equal(arr(boards, m.counts), sim.read_counts())


def test_adc_matches_the_sim_ip320(boards) -> None:
    adc = SimIp320()
    adc.configure({"slot": "a"})
    adc.activate()
    m = new(boards)
    v = edge_volts()
    for i in range(0, len(v) - 16, 7):
        adc.set_input_volts(v[i:i + 16])
        arr(boards, m.adc_in)[:] = v[i:i + 16]
        boards.lib.brahma_boards_adc_convert(m)
        assert np.array_equal(arr(boards, m.adc_codes), adc.read_codes())
        assert np.array_equal(arr(boards, m.adc_volts), adc.read_volts())
