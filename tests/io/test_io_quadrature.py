"""Simulated IP-Quadrature: 24-bit two's complement counters, unwrapping, index latch/reset."""

import numpy as np
import pytest

from brahma.io import DriverConfigError, LifecycleError, ValueRangeError
from brahma.io.counter import CountsUnwrapper, to_register, to_signed
from brahma.io.encoder import EncoderModel, counts_to_angle
from brahma.io.sim import SimIpQuadrature

ENC = EncoderModel(counts_per_turn=500, quadrature=4, gear_ratio=19.0)
HALF = 1 << 23  # 8 388 608


def board(index_mode="off"):
    q = SimIpQuadrature(ENC)
    q.configure({"index_mode": index_mode})
    q.activate()
    return q


def go(q, counts, channel=0):
    """Move the simulated shaft to the lower edge of an absolute count cell."""
    q.set_shaft_angle(channel, float(counts_to_angle(ENC, counts)))


@pytest.mark.parametrize(("value", "signed", "register"), [
    (0, 0, 0),
    (1, 1, 1),
    (-1, -1, 0xFFFFFF),
    (HALF - 1, HALF - 1, 0x7FFFFF),
    (HALF, -HALF, 0x800000),
    (-HALF, -HALF, 0x800000),
    (-HALF - 1, HALF - 1, 0x7FFFFF),
    (1 << 24, 0, 0),
    ((1 << 24) + 5, 5, 5),
])
def test_twos_complement_table(value, signed, register):
    assert int(to_register(value)) == register
    assert int(to_signed(value)) == signed


def test_counts_follow_the_shaft():
    q = board()
    go(q, 1234)
    go(q, -77, channel=3)
    assert q.read_counts().tolist() == [1234, 0, 0, -77]
    assert q.read().tolist() == [1234, 0, 0, -77]


def test_activation_zeroes_at_the_current_shaft_angle():
    q = SimIpQuadrature(ENC)
    q.set_shaft_angle(0, 5.0)  # tracked before activation
    q.configure()
    q.activate()
    assert q.read_counts()[0] == 0
    q.set_shaft_angle(0, 5.0 + 2 * np.pi)
    assert q.read_counts()[0] == 2000


def test_wrap_forward():
    q = board()
    go(q, HALF - 1)
    assert q.read_counts()[0] == HALF - 1
    assert q.counts_unwrapped()[0] == HALF - 1
    go(q, HALF)
    assert q.read_counts()[0] == -HALF  # wrapped
    assert q.counts_unwrapped()[0] == HALF
    go(q, HALF + 10)
    assert q.read_counts()[0] == -HALF + 10
    assert q.counts_unwrapped()[0] == HALF + 10


def test_wrap_backward():
    q = board()
    go(q, -HALF + 1)
    assert q.counts_unwrapped()[0] == -HALF + 1
    go(q, -HALF)
    assert q.read_counts()[0] == -HALF
    go(q, -HALF - 1)
    assert q.read_counts()[0] == HALF - 1
    assert q.counts_unwrapped()[0] == -HALF - 1


@pytest.mark.parametrize("step", [3_000_000, -3_000_000])
def test_many_wraps_unwrap_exactly(step):
    q = board()
    for i in range(1, 11):
        go(q, i * step)
        raw = int(q.read_counts()[0])
        assert raw == int(to_signed(i * step))
        assert q.counts_unwrapped()[0] == i * step


def test_unwrapper_alone():
    u = CountsUnwrapper(2)
    totals = [0, 5_000_000, 10_000_000, 16_000_000, 22_000_000, 15_000_000, 8_000_000,
              1_000_000, -6_000_000]
    got = [int(u.update(np.array([int(to_register(v)), 0]))[0]) for v in totals]
    assert got == totals  # every step < 2**23, the path crosses the 24-bit wrap twice
    u.reset(np.array([7]), np.array([1]))
    assert u.update(np.array([9]), np.array([1])).tolist() == [9]


def test_reset_counts_zeroes_counter_and_unwrapped():
    q = board()
    go(q, 500)
    q.counts_unwrapped()
    q.reset_counts([0])
    assert q.read_counts()[0] == 0
    assert q.counts_unwrapped()[0] == 0
    go(q, 600)
    assert q.read_counts()[0] == 100


def test_index_latch_is_one_shot_and_rearmed_by_clear():
    q = board("latch")
    go(q, 1990)
    assert not q.read_index().seen[0]
    go(q, 2010)  # crosses the index between absolute counts 1999 and 2000
    status = q.read_index()
    assert status.seen[0] and status.latched_counts[0] == 2000
    assert q.read_counts()[0] == 2010  # latch mode does not touch the counter
    go(q, 4005)  # second pulse: ignored until re-armed
    assert q.read_index().latched_counts[0] == 2000
    q.clear_index([0])
    assert not q.read_index().seen[0] and q.read_index().latched_counts[0] == 0
    go(q, 6001)
    assert q.read_index().latched_counts[0] == 6000


def test_index_reset_zeroes_at_the_index():
    q = board("reset")
    go(q, 2010)
    assert q.read_counts()[0] == 10  # distance moved past the index cell
    assert q.read_index().latched_counts[0] == 2000
    go(q, 4010)  # one-shot: no second reset
    assert q.read_counts()[0] == 2010


def test_index_backward_crossing():
    q = board("reset")
    go(q, 10)
    go(q, -5)  # crosses the index between -1 and 0 moving down
    assert q.read_counts()[0] == -5
    assert q.read_index().latched_counts[0] == 0


def test_index_first_pulse_in_direction_of_motion():
    q = board("reset")
    go(q, 7000)  # crosses 2000, 4000, 6000 in one step: the first one (2000) acts
    assert q.read_counts()[0] == 5000
    q2 = board("reset")
    go(q2, -3500)  # down across 0 and -2000: the first one (0) acts
    assert q2.read_counts()[0] == -3500


def test_index_latch_is_relative_to_the_counter_zero():
    q = board("latch")
    go(q, 500)
    q.reset_counts(0)
    go(q, 2001)
    assert q.read_index().latched_counts[0] == 1500


def test_index_off_and_per_channel_modes():
    q = board(["off", "latch", "reset", "off"])
    for ch in range(4):
        go(q, 2100, channel=ch)
    assert q.read_index().seen.tolist() == [False, True, True, False]
    assert q.read_counts().tolist() == [2100, 2100, 100, 2100]


def test_no_counting_of_index_while_not_active():
    q = board("latch")
    q.deactivate()
    go(q, 2500)
    q.activate()
    assert q.read_counts()[0] == 0 and not q.read_index().seen[0]


@pytest.mark.parametrize("mode", ["sometimes", ["latch"] * 3, 3])
def test_bad_index_mode(mode):
    with pytest.raises(DriverConfigError, match="index_mode"):
        SimIpQuadrature(ENC).configure({"index_mode": mode})


def test_plant_side_errors():
    q = board()
    with pytest.raises(ValueRangeError):
        q.set_shaft_angle(0, float("inf"))
    with pytest.raises(IndexError):
        q.set_shaft_angle(4, 0.0)


def test_controller_side_needs_active():
    q = SimIpQuadrature(ENC)
    q.configure()
    for call in (q.read_counts, q.counts_unwrapped, q.reset_counts, q.read_index,
                 q.clear_index):
        with pytest.raises(LifecycleError):
            call()


def test_the_vector_shaft_setter_equals_one_call_per_channel():
    """Random walks crossing index pulses on channels with different encoders and index modes,
    random channel subsets in random order, counters reset and index re-armed now and then:
    every reading of the vector form equals the per-channel form's, bit for bit."""
    encs = [ENC, EncoderModel(512, 4, 5.0), EncoderModel(100, 2, 1.0), EncoderModel(3, 1, 2.0)]
    modes = ["latch", "reset", "off", "reset"]
    per, vec = (SimIpQuadrature(encs) for _ in range(2))
    rng = np.random.default_rng(11)
    angles = rng.uniform(-10, 10, 4)
    for c, a in enumerate(angles.tolist()):
        per.set_shaft_angle(c, a)
    vec.set_shaft_angles(angles)  # all channels
    for q in (per, vec):
        q.configure({"index_mode": modes})
        q.activate()
    latched = 0
    for step in range(3000):
        n = int(rng.integers(1, 5))
        ch = rng.permutation(4)[:n]
        angles[ch] += rng.normal(0, 2.0, n) * rng.choice([1e-3, 1.0, 5.0], n)
        for c in ch.tolist():
            per.set_shaft_angle(c, float(angles[c]))
        vec.set_shaft_angles(angles[ch], ch)
        assert per.read_counts().tolist() == vec.read_counts().tolist(), step
        a, b = per.read_index(), vec.read_index()
        assert a.seen.tolist() == b.seen.tolist() and np.array_equal(a.latched_counts,
                                                                     b.latched_counts), step
        latched += int(a.seen.sum())
        if step % 7 == 0:
            for q in (per, vec):
                q.clear_index()
        if step % 101 == 0:
            for q in (per, vec):
                q.reset_counts([1, 3])
    assert latched > 1000  # the walks crossed index pulses on the armed channels


def test_the_vector_shaft_setter_checks_like_the_scalar_one():
    q = board()
    with pytest.raises(ValueRangeError, match="not finite"):
        q.set_shaft_angles([0.0, float("nan")], [0, 1])
    with pytest.raises(ValueRangeError):
        q.set_shaft_angles([0.0, 1.0], [0, 1, 2])  # one angle per channel
    with pytest.raises(IndexError):
        q.set_shaft_angles([0.0, 1.0], [0, 4])
    with pytest.raises(IndexError, match="repeats"):
        q.set_shaft_angles([0.0, 1.0], [2, 2])
    assert q.read_counts().tolist() == [0, 0, 0, 0]  # a refused call moved nothing
