"""What the generated plant needs, read from the project's own model objects (no number typed
here): the layout and integrator (`PlantSpec`, fixed at generation) and the numeric parameters
(`PlantParams`, the swappable block).

The generated plant is the closed form of Appendix A per finger, over one of two joint sets:
every joint theta3..theta6 (the rig's plant, `build_plant(hand, fingers, ...)`; the chain form
of `lagrange_derivation.derive_chain`), or the flexion joints theta4..6 with theta3 locked at 0
(`flexion_plant`, the domain of `brahma.model.lagrange`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from brahma.codegen.errors import CodegenError
from brahma.model import lagrange, plant_implicit
from brahma.model import plant as pl
from brahma.model.lagrange_derivation import chain_params
from brahma.model.params import JOINTS, HandModel

FLEXION = JOINTS[1:]  # theta4, theta5, theta6: the planar closed form's coordinates
METHODS = ("euler", "semi_implicit_euler", "rk4", "imex_euler", "imex_midpoint")
_THETA = {"imex_euler": 1.0, "imex_midpoint": 0.5}


@dataclass(frozen=True)
class PlantSpec:
    """Fixed at generation: sizes, state layout (offsets into x, -1 if absent), integrator."""

    fingers: tuple[str, ...]
    joint_names: tuple[str, ...]
    finger_joints: int  # 4: theta3..theta6 free (the chain form), 3: theta3 locked at 0
    coupling: str
    armature: str
    method: str
    substeps: int
    h: float  # s, one call of the step function (the base tick)
    n: int  # states
    nj: int  # joints = inputs
    npos: int  # positions (x[:npos]), their rates at x[npos:2 npos]
    theta_m: int
    omega_m: int
    current: int
    saturate: bool

    @property
    def h_inner(self) -> float:
        return self.h / self.substeps  # as `make_integrator` computes it


@dataclass(frozen=True)
class PlantParams:
    """The swappable block: finger constants, mass-matrix diagonal, the affine matrices."""

    p: np.ndarray  # per finger: (fingers, 41) in `lagrange_derivation.CHAIN_PARAM_NAMES`
    #                order (4 joints per finger), (fingers, 16) in `PARAM_NAMES` order (3)
    armature: np.ndarray  # (nj,) added to D's diagonal: reflected rotor (+ implicit terms)
    Wp: np.ndarray  # (n + nj, n + nj): [r; tau'] = Wp [x; sat(u)]
    Q: np.ndarray  # (n, n + nj): the rate d = Q [r; a]
    u_lim: float  # V, the amplifier limit
    ratio: float  # eta
    Km: float  # N*m/A
    Kb: float  # V*s/rad
    Ra: float  # ohm


def flexion_plant(hand: HandModel, fingers: str | Sequence[str] | None, *,
                  coupling: str = "flexible", armature: str = "reduced",
                  posture: str | None = None, saturate: bool = True) -> pl.PlantModel:
    """The project's plant of `fingers` with only theta4..6 free (theta3 locked at 0)."""
    selected = pl.resolve_fingers(fingers)
    joints = [f"{f}_{j}" for f in selected for j in FLEXION]
    return pl.build_plant(hand, selected, coupling=coupling, armature=armature,
                          posture=posture, joints=joints, saturate=saturate)


def finger_joints(model: pl.PlantModel) -> int:
    """4 if every joint of the model's fingers is free, 3 if exactly theta4..6 are."""
    for n, joints in ((4, JOINTS), (3, FLEXION)):
        if model.joint_names == tuple(f"{f}_{j}" for f in model.fingers for j in joints):
            return n
    raise CodegenError(
        f"plant: the generated plant is the closed form of Appendix A per finger, over "
        f"theta3..6 (`build_plant`) or theta4..6 with theta3 locked (`flexion_plant`); this "
        f"model's joints are {', '.join(model.joint_names)}")


def _check(method: str, substeps: int) -> None:
    if method not in METHODS:
        raise CodegenError(f"plant integrator {method!r} is not generated yet; expected one "
                           f"of {', '.join(METHODS)}")
    if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
        raise CodegenError(f"substeps: expected a positive integer, got {substeps!r}")


def _explicit_matrices(model: pl.PlantModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Wp = W and Q = [I, E_v]: the rate is then plain f(x, u) (`plant.derivatives`)."""
    L = model.layout
    Q = np.zeros((L.n, L.n + L.nj))
    Q[:, : L.n] = np.eye(L.n)
    Q[L.v, L.n:] = np.eye(L.nj)
    return np.array(model.W), Q, np.array(model.pin_model.armature)


def plant_spec(model: pl.PlantModel, h: float, method: str = "imex_midpoint",
               substeps: int = 1) -> tuple[PlantSpec, PlantParams]:
    """The spec and parameters of `model` stepped by h with `method` (as `PlantNode` steps it:
    `substeps` inner steps of h/substeps, the input held)."""
    nfj = finger_joints(model)
    _check(method, substeps)
    if not (np.isfinite(h) and h > 0):
        raise CodegenError(f"plant step: expected a positive step in s, got {h!r}")
    L = model.layout
    start = lambda s: -1 if s is None else s.start  # noqa: E731
    spec = PlantSpec(fingers=model.fingers, joint_names=model.joint_names, finger_joints=nfj,
                     coupling=model.coupling, armature=model.armature, method=method,
                     substeps=substeps, h=float(h), n=L.n, nj=L.nj, npos=L.n_positions,
                     theta_m=start(L.theta_m), omega_m=start(L.omega_m),
                     current=start(L.current), saturate=model.saturate)
    return spec, plant_params(model, spec)


def plant_params(model: pl.PlantModel, spec: PlantSpec) -> PlantParams:
    """The numeric block of `model` for `spec` (e.g. a new block to swap in)."""
    if method_theta := _THETA.get(spec.method):
        Wp, Q, pm, _, _ = plant_implicit.linearly_implicit_matrices(model, spec.h_inner,
                                                                    method_theta)
        arm = np.array(pm.armature)
    else:
        Wp, Q, arm = _explicit_matrices(model)
    if spec.finger_joints == 4:
        p = [chain_params(model.hand, f, model.posture) for f in spec.fingers]
    else:
        p = [lagrange.finger_dynamics(model.hand, f, 0.0, model.posture).params
             for f in spec.fingers]
    d = model.drive
    return PlantParams(p=np.array(p), armature=arm, Wp=Wp, Q=Q,
                       u_lim=d.voltage_limit, ratio=d.ratio, Km=d.torque_constant,
                       Kb=d.back_emf_constant, Ra=d.resistance)
