"""The plant's types and its affine part, shared by `brahma.model.plant` (which builds the
model, and re-exports all of these) and `brahma.model.plant_implicit`; the layout, W and the
ports are described in `brahma.model.plant`'s docstring."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from brahma.model import actuators as act
from brahma.model.params import HandModel


@dataclass(frozen=True)
class Port:
    """A named vector port: its size, one name per signal, and the unit."""

    name: str
    size: int
    signals: tuple[str, ...]
    unit: str


@dataclass(frozen=True)
class Layout:
    """Where each group of states lives in x (slices; None when the group is absent)."""

    nj: int
    q: slice
    theta_m: slice | None
    v: slice
    omega_m: slice | None
    current: slice | None
    n_positions: int  # x[:n_positions] are positions, x[n_positions:2 n_positions] their rates
    n: int


@dataclass(frozen=True, eq=False)
class PlantModel:
    """The immutable plant: Pinocchio model, drive constants, layout and the affine matrix W.

    `pin_model` is a Pinocchio object and so technically mutable: treat it as read-only.
    """

    hand: HandModel
    fingers: tuple[str, ...]
    joint_names: tuple[str, ...]
    coupling: str
    armature: str
    posture: str
    saturate: bool
    drive: act.Drive
    pin_model: pin.Model
    joint_damping: np.ndarray  # beta per joint (Eq. 3.1)
    layout: Layout
    W: np.ndarray  # (n + nj, n + nj): [x'; tau] = W [x; u]
    state_names: tuple[str, ...]
    input_port: Port
    output_ports: dict[str, Port] = field(repr=False)

    @property
    def n_states(self) -> int:
        return self.layout.n

    @property
    def n_inputs(self) -> int:
        return self.layout.nj

    @property
    def F(self) -> np.ndarray:
        """d x'/d x of the affine part (joint-acceleration rows are zero)."""
        return self.W[: self.layout.n, : self.layout.n]

    @property
    def G(self) -> np.ndarray:
        """d x'/d u of the affine part."""
        return self.W[: self.layout.n, self.layout.n:]

    @property
    def motor_index(self) -> np.ndarray:
        """The drive states (theta_m, omega_m, i): their derivative is affine in (x, u)."""
        L = self.layout
        idx = [np.arange(s.start, s.stop) for s in (L.theta_m, L.omega_m, L.current)
               if s is not None]
        return np.concatenate(idx) if idx else np.zeros(0, dtype=int)

    def create_data(self) -> PlantData:
        return PlantData(self)


class PlantData:
    """Per-run workspace of a `PlantModel`: Pinocchio data and preallocated buffers."""

    def __init__(self, model: PlantModel) -> None:
        n, nj = model.n_states, model.n_inputs
        self.pin_data = model.pin_model.createData()
        self.xu = np.zeros(n + nj)  # [x; sat(u)]
        self.r = np.zeros(n + nj)  # [x'_affine; tau]
        self.implicit: dict[tuple, tuple] = {}  # caches of `brahma.model.plant_implicit`


def applied_input(model: PlantModel, u: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """The voltage the armature sees: u clipped to ±voltage_limit when the plant saturates."""
    if not model.saturate:
        if out is None:
            return np.array(u, dtype=float)
        out[:] = u
        return out
    lim = model.drive.voltage_limit
    out = np.minimum(u, lim, out=out)  # np.clip is several times slower on short vectors
    return np.maximum(out, -lim, out=out)


def affine_part(model: PlantModel, data: PlantData, x: np.ndarray, u: np.ndarray,
                out: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(out, tau): r = W [x; sat(u)] (module docstring); `out` holds its first n rows (x'
    but for the joint accelerations, left for the caller's ABA), `tau` the joint torques (a
    view into `data`, valid until the next call)."""
    n = model.layout.n
    xu, r = data.xu, data.r
    xu[:n] = x
    applied_input(model, u, out=xu[n:])
    np.dot(model.W, xu, out=r)
    if out is None:
        out = np.empty(n)
    out[:] = r[:n]
    return out, r[n:]
