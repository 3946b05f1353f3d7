"""Closed-loop runs of the §4 servo: on the nonlinear plant (BDF with the continuous servo, or
the discrete servo at Ts with a fixed-step plant) and on the linear model (matrix exponential).

Every run starts at rest at the operating point with the integrators preloaded so that
K2 z0 = u0 (the holding voltage; u0 = 0 except where gravity loads the thumb): the servo
itself is the thesis's u = K1 x + K2 z (Eq. 4.6), acting on x − x0.

Torques (`joint_torques`): the drive torque is the motor torque through the gearhead,
η ε τm with τm = Km (V − Kb η q̇)/Ra (reduced armature), the quantity the motor's 500 N·mm
output rating refers to; the link torque is what reaches the finger after the motor's own
inertia and friction, η ε τm − η² ε (Dm q̈ + Bm q̇) (Eq. 3.6-3.7 at the joint).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from brahma.control.response import linear_response
from brahma.control.servo import AntiWindup, ServoController
from brahma.errors import ConfigError
from brahma.experiments.control.setup import ControlSetup, Reference
from brahma.model import actuators as act
from brahma.model import plant as pl
from brahma.rates import CONTROLLER_PERIOD_S
from brahma.sim.integrators import make_integrator
from brahma.sim.scenario import run_bdf


@dataclass(frozen=True)
class ClosedLoopRun:
    """One run sampled on t: reference, joint angles/rates/accelerations, the servo output
    u (V, as applied), its unsaturated command K1 x + K2 z, and the torques (N*m), all
    (len(t), 12)."""

    label: str
    t: np.ndarray
    ref: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    u: np.ndarray
    command: np.ndarray
    tau_drive: np.ndarray
    tau_link: np.ndarray
    stats: dict[str, Any] = field(default_factory=dict)


def joint_torques(setup: ControlSetup, u: np.ndarray, v: np.ndarray,
                  a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(drive torque η ε τm, link torque) at the joints (module docstring), N*m."""
    d = setup.plant.drive
    drive = d.transmission * act.reduced_motor_torque(d, u, d.ratio * v)
    refl = act.rigid_reflection(d)
    return drive, drive - refl.armature * a - refl.damping * v


def _run(setup: ControlSetup, label: str, t, ref, q, v, a, u, command,
         stats) -> ClosedLoopRun:
    drive, link = joint_torques(setup, u, v, a)
    return ClosedLoopRun(label, t, ref, q, v, a, u, command, drive, link, stats)


class ClosedLoop:
    """The plant and the continuous servo as one system with state s = [x; z] and input the
    reference θ_ref: s' = f(t, s, θ_ref), x' = f_plant(x, sat(K1 (x − x0) + K2 z)),
    z' = θ_ref − E (x − x0) (Eq. 4.4-4.6)."""

    def __init__(self, setup: ControlSetup, eig_set: str, *, u_max: float = np.inf,
                 anti_windup: AntiWindup = "none") -> None:
        self.setup = setup
        self.plant = setup.plant_sat if np.isfinite(u_max) else setup.plant
        self.data = self.plant.create_data()
        self.ctrl = ServoController(setup.design(eig_set).K, setup.lin.model.E, u_max=u_max,
                                    anti_windup=anti_windup)
        self.work = self.ctrl.create_state()
        self.x0 = setup.lin.x0
        self.n = self.plant.n_states
        self.s0 = np.concatenate([self.x0, setup.z0[eig_set]])
        m = self.ctrl.E.shape[0]
        self._B_ref = np.vstack([np.zeros((self.n, m)), np.eye(m)])  # ∂s'/∂θ_ref
        self._B_ref.setflags(write=False)

    def command(self, s: np.ndarray) -> np.ndarray:
        """The unsaturated K1 (x − x0) + K2 z."""
        g = self.ctrl.gains
        return g.K1 @ (s[: self.n] - self.x0) + g.K2 @ s[self.n:]

    def output(self, s: np.ndarray) -> np.ndarray:
        """u = sat(K1 (x − x0) + K2 z) (Eq. 4.6)."""
        return self.ctrl.output(s[: self.n] - self.x0, s[self.n:])

    def derivatives(self, t: float, s: np.ndarray, ref: np.ndarray) -> np.ndarray:
        n = self.n
        dx = s[:n] - self.x0
        out = np.empty_like(s)
        pl.derivatives(self.plant, self.data, s[:n], self.output(s), out[:n])
        self.ctrl.derivative(dx, ref, s[n:], out[n:], self.work)
        return out

    def jacobians(self, t: float, s: np.ndarray,
                  ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(∂s'/∂s, ∂s'/∂θ_ref); exact except for anti-windup terms (the solver only needs an
        approximation)."""
        n, g = self.n, self.ctrl.gains
        live = (np.abs(self.command(s)) < self.ctrl.u_max)[:, None]  # saturated: constant
        A, B = pl.jacobians(self.plant, self.data, s[:n], self.output(s))
        J = np.zeros((s.size, s.size))
        J[:n, :n] = A + B @ (g.K1 * live)
        J[:n, n:] = B @ (g.K2 * live)
        J[n:, :n] = -self.ctrl.E
        return J, self._B_ref


@dataclass(frozen=True)
class _ReferenceSignal:
    """A `Reference` as a `run_bdf` signal: one time -> (m,), breakpoints inside (0, t_final)."""

    reference: Reference

    def __call__(self, t: float) -> np.ndarray:
        return self.reference(t)[0]

    def breakpoints(self, t_final: float) -> list[float]:
        return [b for b in self.reference.breakpoints if 0.0 < b < t_final]


def simulate_bdf(setup: ControlSetup, eig_set: str, reference: Reference, t: np.ndarray, *,
                 u_max: float = np.inf, anti_windup: AntiWindup = "none",
                 label: str = "nonlinear BDF") -> ClosedLoopRun:
    """The closed loop on the nonlinear plant by `brahma.sim.scenario.run_bdf` (scipy's BDF,
    its tolerances), restarted at each breakpoint of the reference; `t` starts at 0. The
    "conditional" anti-windup switches the integrators on and off, a discontinuous right-hand
    side that chatters at the limit and stalls BDF: run it with `simulate_discrete`."""
    t = np.asarray(t, dtype=float)
    if t.size < 2 or t[0] != 0.0:
        raise ConfigError(f"simulate_bdf: the time grid must start at 0, got t[0] = {t[:1]}")
    sys = ClosedLoop(setup, eig_set, u_max=u_max, anti_windup=anti_windup)
    traj = run_bdf(sys, sys.s0, _ReferenceSignal(reference), float(t[-1]), t, hold=False)
    S = traj.x
    n, L = sys.n, sys.plant.layout
    V = np.array([sys.command(row) for row in S])
    U = np.clip(V, -sys.ctrl.u_max, sys.ctrl.u_max)
    F = np.array([pl.derivatives(sys.plant, sys.data, row[:n], u)
                  for row, u in zip(S, U, strict=True)])
    stats = {k: traj.stats[k] for k in ("nfev", "njev", "nlu", "rtol", "atol")}
    return _run(setup, label, t, reference(t), S[:, L.q], S[:, L.v], F[:, L.v], U, V, stats)


def simulate_discrete(setup: ControlSetup, eig_set: str, reference: Reference, t_final: float,
                      *, Ts: float = CONTROLLER_PERIOD_S, u_max: float = np.inf,
                      anti_windup: AntiWindup = "none", method: str = "rk4",
                      substeps: int = 4, label: str | None = None) -> ClosedLoopRun:
    """The discrete servo (forward-Euler integrators, `ServoController.step`) at Ts, its
    output held over each sample, on the nonlinear plant integrated by `method` with
    `substeps` steps per sample. Sampled at the controller's instants."""
    plant = setup.plant_sat if np.isfinite(u_max) else setup.plant
    system = pl.PlantSystem(plant)
    ctrl = ServoController(setup.design(eig_set).K, setup.lin.model.E, u_max=u_max, Ts=Ts,
                           anti_windup=anti_windup)
    state = ctrl.create_state()
    state.z[:] = setup.z0[eig_set]
    integ = make_integrator(system, method, Ts, substeps)
    N = round(t_final / Ts)
    t = np.arange(N + 1) * Ts
    ref = reference(t)
    x = setup.lin.x0.copy()
    L = plant.layout
    X, F = np.zeros((N + 1, x.size)), np.zeros((N + 1, x.size))
    U, V = np.zeros((N + 1, plant.n_inputs)), np.zeros((N + 1, plant.n_inputs))
    for k in range(N + 1):
        X[k] = x
        U[k] = ctrl.step(state, x - setup.lin.x0, ref[k])
        V[k] = state.v  # the unsaturated command of this sample
        F[k] = system.derivatives(t[k], x, U[k])
        if k < N:
            integ.step(t[k], x, U[k])
    label = label or f"nonlinear, discrete servo Ts = {Ts * 1e3:g} ms"
    stats = {"Ts": Ts, "plant_integrator": integ.name}
    return _run(setup, label, t, ref, X[:, L.q], X[:, L.v], F[:, L.v], U, V, stats)


def simulate_linear(setup: ControlSetup, eig_set: str, reference: Reference,
                    t: np.ndarray, label: str = "linear (matrix exponential)") -> ClosedLoopRun:
    """The unsaturated linear closed loop (Eq. 4.8) by `linear_response`, the reference held
    over each interval at its midpoint value (exact for steps switching on the grid)."""
    t = np.asarray(t, dtype=float)
    m = setup.lin.model
    K = setup.design(eig_set).K
    dt = t[1] - t[0]
    xa, du = linear_response(setup.aug, K, t, reference(t + dt / 2))
    x = xa[:, : m.n]
    xdot = x @ m.A.T + du @ m.B.T
    L = setup.plant.layout
    u = du + setup.lin.u0
    return _run(setup, label, t, reference(t), x[:, L.q] + setup.lin.q0, x[:, L.v],
                xdot[:, L.v], u, u, {})
