"""The fingers with their drives as a continuous system with explicit ports (spec §3, §4 "Plant").

`PlantModel` is immutable (built once by `build_plant`); `PlantData` is the per-run workspace
(both defined in `brahma.model.plant_core`, with the affine part, so that
`brahma.model.plant_implicit` need not import this module); the algorithms are functions of the
two (Pinocchio style). `PlantSystem` binds one model to one
data and exposes the ports and f(t, x, u) (Drake style) for the integrators in `brahma.sim`.

State layout (positions first, then their rates, then first-order states), nj joints:
    x = [q (nj), theta_m (nj, flexible only), v (nj), omega_m (nj, flexible only),
         i (nj, full armature only)]
Input port "voltage": the armature voltages (nj), saturated at ±voltage_limit inside the plant.

Everything except the joint accelerations is affine in (x, u). So the model keeps one matrix W
with  [x'; tau] = W [x; sat(u)]  (the rows of x' that are joint accelerations are zero in W), and
the joint accelerations come from one Pinocchio ABA call, v' = ABA(q, v, tau) (Eq. 3.3/3.5):
  rigid coupling (Eq. 3.6-3.7): theta_m = eta q; the motor inertia eta^2 eps Dm is Pinocchio's
      armature (added to the mass-matrix diagonal), tau = eta eps tau_m - (beta + eta^2 eps Bm) v;
  flexible coupling (Fig. 5.21): tau = tau_c - beta v, and the motor side is per-joint linear
      (Eq. 3.4); the gearhead convention is in `brahma.model.actuators`;
  full armature: di/dt from Eq. 3.10, tau_m = Km i (Eq. 3.11); reduced: tau_m = Km (Va - Kb
      omega_m)/Ra (§3.1.1).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from brahma.errors import ConfigError
from brahma.model import actuators as act
from brahma.model import plant_implicit
from brahma.model.choices import ARMATURES, COUPLINGS
from brahma.model.multibody import build_model
from brahma.model.params import HandModel
from brahma.model.plant_core import (  # re-exported: they are used as brahma.model.plant.X
    Layout,
    PlantData,
    PlantModel,
    Port,
    affine_part,
    applied_input,
)
from brahma.model.sensors import encoder_counts
from brahma.model.urdf import select_fingers

FINGER_SETS = {"all": None, "thesis": ("III", "IV", "V")}  # §4: fingers III, IV and V


def _layout(nj: int, coupling: str, armature: str) -> Layout:
    flex = coupling == "flexible"
    npos = 2 * nj if flex else nj
    n = 2 * npos + (nj if armature == "full" else 0)
    return Layout(nj=nj, q=slice(0, nj), theta_m=slice(nj, 2 * nj) if flex else None,
                  v=slice(npos, npos + nj),
                  omega_m=slice(npos + nj, npos + 2 * nj) if flex else None,
                  current=slice(2 * npos, n) if armature == "full" else None,
                  n_positions=npos, n=n)


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def _check_choice(name: str, value: str, allowed: Sequence[str]) -> str:
    if value not in allowed:
        raise ConfigError(f"{name}: expected one of {', '.join(allowed)}, got {value!r}")
    return value


def resolve_fingers(fingers: str | Sequence[str] | None) -> tuple[str, ...]:
    """A finger selection: None or "all" (all five), "thesis" (III, IV, V of §4), one finger
    ("III"), a comma list ("III,IV,V") or a sequence; returned in the hand's order I..V."""
    if isinstance(fingers, str):
        key = fingers.strip().lower()
        fingers = FINGER_SETS[key] if key in FINGER_SETS else [
            f for f in fingers.split(",") if f.strip()]
    return select_fingers(fingers)


def _affine_matrix(d: act.Drive, L: Layout, beta: np.ndarray, coupling: str,
                   armature: str) -> np.ndarray:
    """W with [x'; tau] = W [x; u] (module docstring), from the drive equations."""
    n, nj = L.n, L.nj
    W = np.zeros((n + nj, n + nj))
    eye = np.eye(nj)

    def block(rows: slice, cols: slice | None, value: float | np.ndarray) -> None:
        W[rows, cols] += value * eye if np.ndim(value) < 2 else value

    tau = slice(n, n + nj)
    u = slice(n, n + nj)  # the u columns
    eta = d.ratio
    block(L.q, L.v, 1.0)  # q' = v
    if coupling == "rigid":
        refl = act.rigid_reflection(d)
        motor_rate = (L.v, eta)  # omega_m = eta v (Eq. 3.6)
        block(tau, L.v, -(beta + refl.damping))
        gain, torque_rows = refl.torque_gain, tau  # the motor torque acts on the joint
    else:
        block(L.theta_m, L.omega_m, 1.0)  # theta_m' = omega_m
        motor_rate = (L.omega_m, 1.0)
        Kc, Bc = d.coupling_stiffness, d.coupling_damping
        # tau_c = Kc (theta_m/eta - q) + Bc (omega_m/eta - v) on the joint (Fig. 5.21) ...
        coupling_cols = ((L.theta_m, Kc / eta), (L.q, -Kc), (L.omega_m, Bc / eta), (L.v, -Bc))
        for cols, k in coupling_cols:
            block(tau, cols, k)
            # ... and -tau_c/(eta eps) on the motor (Eq. 3.4)
            block(L.omega_m, cols, -k / (d.transmission * d.inertia))
        block(tau, L.v, -beta)
        block(L.omega_m, L.omega_m, -d.viscous_friction / d.inertia)
        gain, torque_rows = 1.0 / d.inertia, L.omega_m  # tau_m accelerates the rotor
    rate_cols, rate_gain = motor_rate
    if armature == "reduced":  # tau_m = Km (Va - Kb omega_m)/Ra
        block(torque_rows, u, gain * d.torque_constant / d.resistance)
        block(torque_rows, rate_cols, -gain * d.electrical_damping * rate_gain)
    else:  # L di/dt = Va - Ra i - Kb omega_m (Eq. 3.10), tau_m = Km i (Eq. 3.11)
        block(L.current, u, 1.0 / d.inductance)
        block(L.current, L.current, -d.resistance / d.inductance)
        block(L.current, rate_cols, -d.back_emf_constant * rate_gain / d.inductance)
        block(torque_rows, L.current, gain * d.torque_constant)
    return W


def _state_names(joints: Sequence[str], L: Layout) -> tuple[str, ...]:
    groups = [("angle", L.q), ("motor_angle", L.theta_m), ("rate", L.v),
              ("motor_rate", L.omega_m), ("current", L.current)]
    names = [""] * L.n
    for suffix, s in groups:
        if s is not None:
            names[s] = [f"{j}.{suffix}" for j in joints]
    return tuple(names)


def build_plant(hand: HandModel, fingers: str | Sequence[str] | None = None, *,
                coupling: str = "rigid", armature: str = "reduced", posture: str | None = None,
                joints: Sequence[str] | None = None, saturate: bool = True) -> PlantModel:
    """Build the plant of the selected fingers with their drives.

    fingers: see `resolve_fingers`; coupling: "rigid" | "flexible"; armature: "full" |
    "reduced"; posture: a name of `hand.postures` (gravity direction; default the hand's);
    joints: the free joints (default all joints of the fingers); the others are locked at 0.
    saturate: clip the voltage input at ±voltage_limit.
    """
    _check_choice("coupling", coupling, COUPLINGS)
    _check_choice("armature", armature, ARMATURES)
    posture = posture or hand.default_posture
    hand.gravity_vector(posture)  # validates the name
    selected = resolve_fingers(fingers)
    pm = build_model(hand, selected, posture)
    if joints is not None:
        free = [str(j) for j in joints]
        names = list(pm.names[1:])
        bad = [j for j in free if j not in names]
        if bad or not free or len(set(free)) != len(free):
            raise ConfigError(f"joints: expected distinct joints of fingers {', '.join(selected)} "
                              f"(e.g. {names[1]}), got {free!r}")
        lock = [pm.getJointId(j) for j in names if j not in free]
        pm = pin.buildReducedModel(pm, lock, np.zeros(pm.nq)) if lock else pm
    joint_names = tuple(pm.names[1:])
    by_name = {j.name: j for f in hand.fingers.values() for j in f.joints}
    beta = np.array([by_name[j].damping for j in joint_names])
    drive = act.Drive.from_actuator(hand.actuator)
    nj = len(joint_names)
    pm.armature = np.full(nj, act.rigid_reflection(drive).armature if coupling == "rigid"
                          else 0.0)
    L = _layout(nj, coupling, armature)
    names = _state_names(joint_names, L)
    cpt = hand.actuator.encoder.counts_per_motor_turn
    ports = {
        "joint_angle": Port("joint_angle", nj, tuple(f"{j}.angle" for j in joint_names), "rad"),
        "joint_rate": Port("joint_rate", nj, tuple(f"{j}.rate" for j in joint_names), "rad/s"),
        "motor_angle": Port("motor_angle", nj, tuple(f"{j}.motor_angle" for j in joint_names),
                            "rad"),
        "motor_rate": Port("motor_rate", nj, tuple(f"{j}.motor_rate" for j in joint_names),
                           "rad/s"),
        "armature_current": Port("armature_current", nj,
                                 tuple(f"{j}.current" for j in joint_names), "A"),
        "encoder_counts": Port("encoder_counts", nj,
                               tuple(f"{j}.encoder_counts" for j in joint_names),
                               f"counts ({cpt} per motor turn)"),
    }
    return PlantModel(hand=hand, fingers=selected, joint_names=joint_names, coupling=coupling,
                      armature=armature, posture=posture, saturate=saturate, drive=drive,
                      pin_model=pm, joint_damping=_frozen(beta), layout=L,
                      W=_frozen(_affine_matrix(drive, L, beta, coupling, armature)),
                      state_names=names,
                      input_port=Port("voltage", nj, tuple(f"{j}.voltage" for j in joint_names),
                                      "V"),
                      output_ports=ports)



def derivatives(model: PlantModel, data: PlantData, x: np.ndarray, u: np.ndarray,
                out: np.ndarray | None = None) -> np.ndarray:
    """x' = f(x, u): one matrix product and one ABA call (module docstring)."""
    L = model.layout
    out, tau = affine_part(model, data, x, u, out)
    out[L.v] = pin.aba(model.pin_model, data.pin_data, x[L.q], x[L.v], tau)
    return out


def jacobians(model: PlantModel, data: PlantData, x: np.ndarray,
              u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(df/dx, df/du) at (x, u), analytic: Pinocchio's ABA derivatives for the joint
    accelerations, W for the rest. A saturated input has zero derivative."""
    L = model.layout
    n = L.n
    xu = np.concatenate([x, applied_input(model, u)])
    tau = model.W[n:] @ xu
    dq, dv, minv = pin.computeABADerivatives(model.pin_model, data.pin_data, x[L.q], x[L.v], tau)
    A = np.array(model.F)
    B = np.array(model.G)
    A[L.v] = minv @ model.W[n:, :n]
    A[L.v, L.q] += dq
    A[L.v, L.v] += dv
    B[L.v] = minv @ model.W[n:, n:]
    if model.saturate:
        B[:, np.abs(u) > model.drive.voltage_limit] = 0.0
    return A, B


def rest_state(model: PlantModel, q0: np.ndarray | None = None) -> np.ndarray:
    """The state at joint angles q0 (default 0) with everything at rest and no coupling
    preload: theta_m = eta q0, zero rates and current."""
    L = model.layout
    x = np.zeros(L.n)
    x[L.q] = _joint_vector(model, q0, "q0")
    if L.theta_m is not None:
        x[L.theta_m] = model.drive.ratio * x[L.q]
    return x


def equilibrium(model: PlantModel, data: PlantData,
                q0: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(x0, u0): the state and constant voltages that hold the joints at rest at q0 against
    gravity (v0 = 0). Solves the affine equations for the motor angle, current and voltage."""
    L = model.layout
    n = L.n
    q = _joint_vector(model, q0, "q0")
    g = pin.computeGeneralizedGravity(model.pin_model, data.pin_data, q)
    # equations: tau = g (the v rows), and the affine drive rows (omega_m, i) equal zero
    rows = [np.arange(n, n + L.nj)]
    rows += [np.arange(s.start, s.stop) for s in (L.omega_m, L.current) if s is not None]
    rows = np.concatenate(rows)
    unknown = [np.arange(s.start, s.stop) for s in (L.theta_m, L.current) if s is not None]
    unknown = np.concatenate([*unknown, np.arange(n, n + L.nj)])
    xu = np.zeros(n + L.nj)
    xu[L.q] = q
    rhs = np.zeros(len(rows))
    rhs[: L.nj] = g
    E = model.W[rows]
    xu[unknown] = np.linalg.solve(E[:, unknown], rhs - E @ xu)
    u0 = xu[n:]
    lim = model.drive.voltage_limit
    if model.saturate and np.any(np.abs(u0) > lim):
        worst = int(np.argmax(np.abs(u0)))
        raise ConfigError(f"q0: holding {model.joint_names[worst]} needs {u0[worst]:.3g} V, "
                          f"beyond the ±{lim:g} V limit")
    return xu[:n].copy(), u0.copy()


def output(model: PlantModel, port: str, x: np.ndarray, u: np.ndarray | None = None) -> np.ndarray:
    """The value of an output port at state x (and input u, needed only for the
    armature current of the reduced armature, which feeds the voltage through)."""
    L = model.layout
    eta = model.drive.ratio
    if port == "joint_angle":
        return x[L.q].copy()
    if port == "joint_rate":
        return x[L.v].copy()
    if port == "motor_angle":
        return x[L.theta_m].copy() if L.theta_m is not None else eta * x[L.q]
    if port == "motor_rate":
        return x[L.omega_m].copy() if L.omega_m is not None else eta * x[L.v]
    if port == "encoder_counts":
        return encoder_counts(output(model, "motor_angle", x),
                              model.hand.actuator.encoder.counts_per_motor_turn)
    if port == "armature_current":
        if L.current is not None:
            return x[L.current].copy()
        if u is None:
            raise ConfigError("armature_current of the reduced armature needs the input u")
        return act.reduced_current(model.drive, applied_input(model, u),
                                   output(model, "motor_rate", x))
    raise ConfigError(f"unknown output port {port!r}; expected one of "
                      f"{', '.join(model.output_ports)}")


def _joint_vector(model: PlantModel, value: np.ndarray | float | None, name: str) -> np.ndarray:
    nj = model.n_inputs
    if value is None:
        return np.zeros(nj)
    a = np.asarray(value, dtype=float)
    if a.ndim == 0:
        a = np.full(nj, float(a))
    if a.shape != (nj,) or not np.all(np.isfinite(a)):
        raise ConfigError(f"{name}: expected {nj} finite joint values "
                          f"({', '.join(model.joint_names)}), got shape {a.shape}")
    return a


class PlantSystem:
    """One plant model bound to one workspace: the system the integrators and loops use.

    Ports: input `voltage`; outputs as in `model.output_ports`. The continuous state is a flat
    vector (layout in the module docstring); `derivatives(t, x, u)` is f(t, x, u) for scipy's
    solvers and for the fixed-step integrators alike.
    """

    def __init__(self, model: PlantModel) -> None:
        self.model = model
        self.data = model.create_data()
        self.n_states = model.n_states
        self.n_inputs = model.n_inputs
        self.n_positions = model.layout.n_positions
        self.linear_index = model.motor_index

    @property
    def input_port(self) -> Port:
        return self.model.input_port

    @property
    def output_ports(self) -> dict[str, Port]:
        return self.model.output_ports

    @property
    def state_names(self) -> tuple[str, ...]:
        return self.model.state_names

    @property
    def F(self) -> np.ndarray:
        return self.model.F

    @property
    def G(self) -> np.ndarray:
        return self.model.G

    def derivatives(self, t: float, x: np.ndarray, u: np.ndarray,
                    out: np.ndarray | None = None) -> np.ndarray:
        return derivatives(self.model, self.data, x, u, out)

    def implicit_derivatives(self, t: float, x: np.ndarray, u: np.ndarray, h: float,
                             out: np.ndarray | None = None) -> np.ndarray:
        """See `brahma.model.plant_implicit.implicit_derivatives`."""
        return plant_implicit.implicit_derivatives(self.model, self.data, x, u, h, out)

    def linearly_implicit_derivatives(self, t: float, x: np.ndarray, u: np.ndarray, h: float,
                                      theta: float,
                                      out: np.ndarray | None = None) -> np.ndarray:
        """See `brahma.model.plant_implicit.linearly_implicit_derivatives`."""
        return plant_implicit.linearly_implicit_derivatives(self.model, self.data, x, u, h,
                                                            theta, out)

    def jacobians(self, t: float, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return jacobians(self.model, self.data, x, u)

    def applied_input(self, u: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        return applied_input(self.model, u, out)

    def output(self, port: str, x: np.ndarray, u: np.ndarray | None = None) -> np.ndarray:
        return output(self.model, port, x, u)

    def rest_state(self, q0: np.ndarray | None = None) -> np.ndarray:
        return rest_state(self.model, q0)

    def equilibrium(self, q0: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        return equilibrium(self.model, self.data, q0)
