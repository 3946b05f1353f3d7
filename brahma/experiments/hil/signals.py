"""The test signals of H3/H4 (thesis Fig. 5.22, whose curves the text does not give): joint
references theta3..theta6 of one finger, smooth enough for the servo to stay inside ±10 V.

Project choice, in two parts:
1. staggered moves, one joint at a time, each a minimum-jerk rise, a hold and a minimum-jerk
   return (`brahma.control.references.minimum_jerk`), so each joint's own response and its
   coupling into the others can be told apart;
2. a "grasp": theta4, theta5 and theta6 flex together and return, where the joints load
   each other most (and theta3 holds a small abduction).
`scale` stretches every time (scale 0.5: the same moves in half the time, for short tests).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from brahma.control.references import minimum_jerk

JOINTS = ("theta3", "theta4", "theta5", "theta6")


@dataclass(frozen=True)
class Move:
    """0 -> amplitude (minimum jerk over `rise`) from `start`, held for `hold`, back to 0."""

    amplitude: float  # rad
    start: float  # s
    rise: float
    hold: float

    @property
    def end(self) -> float:
        return self.start + 2 * self.rise + self.hold

    def __call__(self, t: np.ndarray | float) -> np.ndarray:
        up = minimum_jerk(t, 0.0, self.amplitude, self.rise, self.start).position
        down = minimum_jerk(t, 0.0, self.amplitude, self.rise,
                            self.start + self.rise + self.hold).position
        return up - down


@dataclass(frozen=True)
class TestSignals:
    """theta_ref(t) of the four joints: the sum of each joint's moves."""

    moves: tuple[tuple[Move, ...], ...]  # per joint theta3..theta6

    __test__ = False  # not a pytest class

    def __call__(self, t: float) -> np.ndarray:
        return np.array([sum((float(m(t)) for m in ms), 0.0) for ms in self.moves])

    def sampled(self, t: np.ndarray) -> np.ndarray:
        """(len(t), 4) references on a grid."""
        return np.stack([sum((m(t) for m in ms), np.zeros_like(t)) for ms in self.moves],
                        axis=1)

    @property
    def end(self) -> float:
        return max(m.end for ms in self.moves for m in ms)


def test_signals(scale: float = 1.0) -> TestSignals:
    """The project's Fig. 5.22 (module docstring); 4 s windows hold it at scale 1."""
    def mv(amplitude: float, start: float, rise: float, hold: float) -> Move:
        return Move(amplitude, scale * start, scale * rise, scale * hold)

    return TestSignals((
        (mv(0.2, 0.2, 0.35, 0.5), mv(0.1, 2.6, 0.3, 0.5)),  # theta3: abduction
        (mv(0.6, 0.5, 0.35, 0.5), mv(0.3, 2.6, 0.3, 0.5)),  # theta4: MCP flexion
        (mv(0.8, 0.9, 0.35, 0.5), mv(0.5, 2.6, 0.3, 0.5)),  # theta5: PIP flexion
        (mv(0.5, 1.3, 0.35, 0.5), mv(0.3, 2.6, 0.3, 0.5)),  # theta6: DIP flexion
    ))
