"""The simulated board set's per-tick encoder path (`SimBoardSet.set_motor_angles`: every
shaft quantized in one pass) against each board's own checked `set_shaft_angles`."""

import numpy as np
import pytest

from brahma.blocks.sim_boards import SimBoardSet
from brahma.io import ValueRangeError
from brahma.io.encoder import EncoderModel
from brahma.io.sim import SimIpQuadrature

ENC = EncoderModel(500, 4, 19.0)


@pytest.mark.parametrize("n_joints", [4, 6, 12])
def test_the_board_sets_shaft_path_equals_each_boards_checked_setter(n_joints):
    boards = SimBoardSet(n_joints, ENC)
    boards.bring_up()
    ref = [SimIpQuadrature(ENC, q.name) for q in boards.quads]
    for q in ref:
        q.configure()
        q.activate()
    rng = np.random.default_rng(3)
    angles = np.zeros(n_joints)
    for step in range(500):
        angles += rng.normal(0, 1.0, n_joints) * rng.choice([1e-4, 0.1, 3.0], n_joints)
        boards.set_motor_angles(angles)
        for b, q in enumerate(ref):
            part = angles[4 * b:4 * b + 4]
            q.set_shaft_angles(part, np.arange(part.size))
        expect = np.concatenate([q.read_counts(np.arange(min(4, n_joints - 4 * b)))
                                 for b, q in enumerate(ref)])
        assert boards.read_counts().tolist() == expect.tolist(), step


def test_the_board_sets_shaft_path_refuses_a_nan_and_moves_nothing():
    boards = SimBoardSet(6, ENC)
    boards.bring_up()
    boards.set_motor_angles(np.full(6, 0.5))
    before = boards.read_counts().copy()
    with pytest.raises(ValueRangeError, match="not finite"):
        boards.set_motor_angles(np.array([0.0, 1.0, np.nan, 0.0, 0.0, 0.0]))
    with pytest.raises(ValueRangeError):
        boards.set_motor_angles(np.zeros(5))  # one angle per joint
    assert boards.read_counts().tolist() == before.tolist()
