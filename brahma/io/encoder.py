"""Incremental quadrature encoder on the motor shaft (HP HEDS-55xx, §3.1; spec §3):
500 counts (lines) per turn, x4 quadrature decoding = 2000 counts per motor turn, and through
the 19:1 gearhead 38 000 counts per joint turn.

Quantization is by floor, the same for negative angles: a count is the cell
[k, k+1) * 2*pi / counts_per_motor_turn, so -1e-9 rad reads -1. Precisely,
`angle_to_counts(theta)` is the largest k with `counts_to_angle(k) <= theta` (both computed in
float64), so the two functions invert each other exactly on cell edges.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from brahma.errors import ConfigError
from brahma.io.errors import ValueRangeError
from brahma.model.sensors import floor_cells


@dataclass(frozen=True)
class EncoderModel:
    counts_per_turn: int  # lines (cycles) per motor turn, before quadrature decoding
    quadrature: int  # edges counted per line: 4 for x4 decoding
    gear_ratio: float  # eta: motor turns per joint turn

    def __post_init__(self) -> None:
        if self.counts_per_turn <= 0 or self.quadrature not in (1, 2, 4):
            raise ConfigError(f"encoder: counts_per_turn must be > 0 and quadrature 1, 2 or 4, "
                             f"got {self.counts_per_turn}, {self.quadrature}")
        if not self.gear_ratio > 0:
            raise ConfigError(f"encoder: gear_ratio must be > 0, got {self.gear_ratio}")

    @classmethod
    def from_actuator(cls, actuator: Any) -> EncoderModel:
        """From the hand model's actuator (`brahma.model.params.Actuator`: `.encoder`,
        `.gearhead`)."""
        return cls(counts_per_turn=int(actuator.encoder.counts_per_turn),
                   quadrature=int(actuator.encoder.quadrature),
                   gear_ratio=float(actuator.gearhead.ratio))

    @property
    def counts_per_motor_turn(self) -> int:
        return self.counts_per_turn * self.quadrature

    @property
    def counts_per_joint_turn(self) -> float:
        return self.counts_per_motor_turn * self.gear_ratio

    @property
    def rad_per_count(self) -> float:
        """Motor-shaft angle of one count."""
        return 2.0 * math.pi / self.counts_per_motor_turn


def counts_to_angle(model: EncoderModel, counts: np.ndarray | int) -> np.ndarray:
    """Motor-shaft angle (rad) of the lower edge of count cell `counts`."""
    return np.asarray(counts, dtype=np.int64) * model.rad_per_count


def angle_to_counts(model: EncoderModel, angle: np.ndarray | float) -> np.ndarray:
    """Counts (int64) of a motor-shaft angle (rad), quantized by floor (see the module doc)."""
    return _floor_cells(np.asarray(angle, dtype=np.float64), model.rad_per_count)


def counts_to_joint_angle(model: EncoderModel, counts: np.ndarray | int) -> np.ndarray:
    """Joint angle (rad) of the lower edge of count cell `counts`: theta_c = theta_m / eta
    (rigid coupling, spec §3)."""
    return np.asarray(counts, dtype=np.int64) * _rad_per_joint_count(model)


def joint_angle_to_counts(model: EncoderModel, angle: np.ndarray | float) -> np.ndarray:
    """Counts of a joint angle seen through a rigid gearhead (theta_m = eta * theta_c)."""
    return _floor_cells(np.asarray(angle, dtype=np.float64), _rad_per_joint_count(model))


def _rad_per_joint_count(model: EncoderModel) -> float:
    return 2.0 * math.pi / model.counts_per_joint_turn


def _floor_cells(angle: np.ndarray, step: float) -> np.ndarray:
    """Largest k with k * step <= angle; non-finite angles are rejected at this edge."""
    if not np.all(np.isfinite(angle)):
        raise ValueRangeError(f"encoder: angle must be finite, got {angle!r}")
    return floor_cells(angle, step)
