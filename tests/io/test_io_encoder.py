"""Encoder model: 500 CPT x4 = 2000 counts per motor turn, 38 000 per joint turn, floor."""

import math
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from brahma.errors import ConfigError
from brahma.io import ValueRangeError
from brahma.io.encoder import (
    EncoderModel,
    angle_to_counts,
    counts_to_angle,
    counts_to_joint_angle,
    joint_angle_to_counts,
)

ENC = EncoderModel(counts_per_turn=500, quadrature=4, gear_ratio=19.0)
ONE = 2 * math.pi / 2000  # one count at the motor shaft


def test_resolution():
    assert ENC.counts_per_motor_turn == 2000
    assert ENC.counts_per_joint_turn == 38000


@pytest.mark.parametrize(("angle", "counts"), [
    (0.0, 0),
    (-0.0, 0),
    (ONE, 1),
    (np.nextafter(ONE, 0.0), 0),
    (0.5 * ONE, 0),
    (-1e-12, -1),  # floor: a hair below zero is count -1
    (-0.5 * ONE, -1),
    (-ONE, -1),
    (np.nextafter(-ONE, -1.0), -2),
    (-1.5 * ONE, -2),
    (math.pi, 1000),
    (2 * math.pi, 2000),
    (-2 * math.pi, -2000),
    (19 * 2 * math.pi + 1e-9, 38000),  # one joint turn (the edge itself is float noise)
    (19 * 2 * math.pi - 1e-9, 37999),
    (-19 * 2 * math.pi + 1e-9, -38000),
])
def test_counts_at_known_angles(angle, counts):
    assert int(angle_to_counts(ENC, angle)) == counts


def test_joint_side():
    assert int(joint_angle_to_counts(ENC, 2 * math.pi)) == 38000
    assert int(joint_angle_to_counts(ENC, -2 * math.pi)) == -38000
    assert int(joint_angle_to_counts(ENC, -1e-12)) == -1
    assert float(counts_to_joint_angle(ENC, 38000)) == pytest.approx(2 * math.pi, rel=1e-15)
    assert float(counts_to_angle(ENC, 2000)) == pytest.approx(2 * math.pi, rel=1e-15)


@given(st.integers(min_value=-(2**40), max_value=2**40))
def test_round_trip_on_cell_edges(k):
    assert int(angle_to_counts(ENC, counts_to_angle(ENC, k))) == k
    assert int(joint_angle_to_counts(ENC, counts_to_joint_angle(ENC, k))) == k


@given(st.floats(min_value=-1e4, max_value=1e4, allow_nan=False))
def test_floor_brackets_the_angle(theta):
    k = int(angle_to_counts(ENC, theta))
    assert float(counts_to_angle(ENC, k)) <= theta < float(counts_to_angle(ENC, k + 1))


def test_vectorized():
    angles = np.array([-ONE, 0.0, ONE, 2 * math.pi])
    assert angle_to_counts(ENC, angles).tolist() == [-1, 0, 1, 2000]


def test_scalar_and_array_paths_agree():
    rng = np.random.default_rng(3)
    k = rng.integers(-(2**40), 2**40, 2000)
    angles = np.concatenate([counts_to_angle(ENC, k), rng.uniform(-1e5, 1e5, 2000),
                             np.nextafter(counts_to_angle(ENC, k), -np.inf)])
    scalar = [int(angle_to_counts(ENC, float(a))) for a in angles]
    assert angle_to_counts(ENC, angles).tolist() == scalar


def test_non_finite_angle():
    with pytest.raises(ValueRangeError):
        angle_to_counts(ENC, float("nan"))


def test_bad_model():
    with pytest.raises(ConfigError):
        EncoderModel(counts_per_turn=500, quadrature=3, gear_ratio=19.0)
    with pytest.raises(ConfigError):
        EncoderModel(counts_per_turn=500, quadrature=4, gear_ratio=0.0)


def test_from_actuator():
    actuator = SimpleNamespace(encoder=SimpleNamespace(counts_per_turn=500, quadrature=4),
                               gearhead=SimpleNamespace(ratio=19))
    assert EncoderModel.from_actuator(actuator) == ENC


def test_from_the_hand_parameter_file():
    params = pytest.importorskip("brahma.model.params")
    hand = params.load_hand()
    assert EncoderModel.from_actuator(hand.actuator) == ENC
