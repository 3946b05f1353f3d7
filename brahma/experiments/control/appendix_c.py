"""Appendix C: the single-motor servo "controle_moderno" (Ts = 4 ms) on a motor model, with the
half-wave sine (15 rad, 5 rad/s) and the pulse (15 rad, period 2 s) for 4 s (Fig. 5.9-5.10).

Two plants, both with the reduced armature (§3.1.1):
- "motor": the RE 25 rotor plus the gearhead's inertia at the motor shaft, no load, as the
  thesis's H1 "discretized motor model" (Fig. 5.7); integrated exactly (ZOH matrix
  exponential, `brahma.sim.integrators.zoh_matrices`) over each 4 ms sample.
- "finger": the same motor driving finger III's θ4 through the 19:1 gear (rigid coupling, hand
  vertical, the other joints fixed), the nonlinear plant with gravity, integrated by RK4 at
  1 ms; the servo reads the motor angle η θ4 (the encoder is on the motor shaft).
The position θ is the model's exact motor angle (no encoder quantization). The torque is the
motor torque at the motor shaft, τm = Km (V − Kb ω)/Ra (Fig. 5.10, panel 4).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from brahma.control.appendix_c import AppendixCServo, closed_loop_poles, reduced_motor
from brahma.control.references import half_wave_sine, pulse
from brahma.control.response import settling_time
from brahma.experiments.control.metrics import best_shift_lag
from brahma.experiments.control.setup import Reference
from brahma.model import actuators as act
from brahma.model import plant as pl
from brahma.model.params import HandModel
from brahma.rates import CONTROLLER_PERIOD_S
from brahma.sim.integrators import make_integrator, zoh_matrices

TS = CONTROLLER_PERIOD_S  # s
DURATION = 4.0  # s
AMPLITUDE = 15.0  # rad at the motor shaft
OMEGA = 5.0  # rad/s
PULSE_PERIOD = 2.0  # s
LOAD_JOINT = ("III", "III_theta4")


@dataclass(frozen=True)
class MotorRun:
    label: str
    t: np.ndarray
    ref: np.ndarray
    theta: np.ndarray  # motor angle (rad)
    u: np.ndarray  # V
    torque: np.ndarray  # N*m at the motor shaft


REFERENCES = {
    "sine": lambda t: half_wave_sine(t, AMPLITUDE, OMEGA).position,
    "pulse": lambda t: pulse(t, AMPLITUDE, PULSE_PERIOD),
}


def time_grid() -> np.ndarray:
    return np.arange(round(DURATION / TS) + 1) * TS


def motor_parameters(hand: HandModel) -> dict[str, float]:
    """`reduced_motor` keywords from the parameter file (rotor + gearhead inertia)."""
    m, g = hand.actuator.motor, hand.actuator.gearhead
    return dict(Ra=m.resistance, Km=m.torque_constant, Kb=m.back_emf_constant,
                J_rotor=m.rotor_inertia, b_viscous=m.viscous_friction, J_extra=g.inertia)


def run_motor(hand: HandModel, ref: np.ndarray, label: str) -> MotorRun:
    """The servo on the unloaded motor, ZOH-exact between samples."""
    A, B = reduced_motor(**motor_parameters(hand))
    Ad, Bd = zoh_matrices(A, B, TS)
    servo = AppendixCServo()
    state = servo.create_state()
    x = np.zeros(2)
    theta, u, omega = (np.zeros(ref.size) for _ in range(3))
    for k in range(ref.size):
        out = servo.step(state, x[0], ref[k])
        theta[k], omega[k], u[k] = x[0], x[1], out.u
        x = Ad @ x + Bd[:, 0] * out.u
    drive = act.Drive.from_actuator(hand.actuator)
    t = np.arange(ref.size) * TS
    return MotorRun(label, t, ref, theta, u, act.reduced_motor_torque(drive, u, omega))


def run_finger(hand: HandModel, ref: np.ndarray, label: str) -> MotorRun:
    """The servo on the motor driving finger III θ4 (nonlinear plant, RK4 at 1 ms)."""
    finger, joint = LOAD_JOINT
    plant = pl.build_plant(hand, (finger,), joints=(joint,), coupling="rigid",
                           armature="reduced")
    system = pl.PlantSystem(plant)
    x, _ = system.equilibrium()
    integ = make_integrator(system, "rk4", TS, substeps=4)
    servo = AppendixCServo()
    state = servo.create_state()
    theta, u, omega = (np.zeros(ref.size) for _ in range(3))
    uk = np.zeros(1)
    for k in range(ref.size):
        theta[k] = system.output("motor_angle", x)[0]
        omega[k] = system.output("motor_rate", x)[0]
        uk[0] = servo.step(state, theta[k], ref[k]).u
        u[k] = uk[0]
        integ.step(k * TS, x, uk)
    t = np.arange(ref.size) * TS
    return MotorRun(label, t, ref, theta, u,
                    act.reduced_motor_torque(plant.drive, u, omega))


def run_metrics(run: MotorRun, reference) -> dict:
    """RMS and max error, best-shift lag (`control.metrics.best_shift_lag`), voltage,
    saturation (samples at the ±10 V clamp), peak motor torque; for the pulse also the 2 %
    settling time and overshoot after the first rising edge (t = 0)."""
    e = run.ref - run.theta
    extra = {}
    if run.ref[0] > 0:  # the pulse is on from t = 0 for half a period
        k = run.t < PULSE_PERIOD / 2
        extra = {"settling_2pct_s": float(settling_time(run.t[k], run.theta[k], final=AMPLITUDE,
                                                        initial=0.0)[0]),
                 "overshoot": float(max(run.theta[k].max() / AMPLITUDE - 1.0, 0.0))}
    ref = Reference(lambda t: reference(t)[:, None], ())
    lag = best_shift_lag(run.t, run.theta[:, None], ref, max_lag=0.6, resolution=1e-3)[0]
    return {"rms_error_rad": float(np.sqrt(np.mean(e**2))),
            "max_abs_error_rad": float(np.abs(e).max()),
            "lag_best_shift_s": float(lag),
            "peak_voltage_V": float(np.abs(run.u).max()),
            "saturation_fraction": float(np.mean(np.abs(run.u) >= 10.0)),
            "peak_torque_mNm": float(np.abs(run.torque).max() * 1e3), **extra}


def poles(hand: HandModel) -> dict[str, list]:
    p = closed_loop_poles(**motor_parameters(hand))
    return {"continuous_poles_rad_s": [[float(z.real), float(z.imag)] for z in p]}
