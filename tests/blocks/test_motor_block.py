"""The reduced DC motor block: its samples are the continuous step response of the reduced
motor (the ZOH discretization is exact for a held voltage), and its torque is Eq. 3.11."""

from __future__ import annotations

import math

import numpy as np
from helpers.blocks import BlockHarness

from brahma.blocks.motor import MotorBlock, discrete_motor
from brahma.control.appendix_c import reduced_motor
from brahma.model.actuators import Drive
from brahma.model.params import load_hand
from brahma.rt import ParamServer

HAND = load_hand()
H = 1e-3


def _motor():
    drive = Drive.from_actuator(HAND.actuator)
    A, B = reduced_motor(Ra=drive.resistance, Km=drive.torque_constant,
                         Kb=drive.back_emf_constant, J_rotor=drive.inertia,
                         b_viscous=drive.viscous_friction)
    return drive, discrete_motor(A, B, drive, H)


def test_a_held_voltage_gives_the_continuous_step_response_at_the_samples():
    drive, motor = _motor()
    h = BlockHarness(MotorBlock(motor, ("a", "b")), ParamServer(), H)
    volts = np.array([2.0, -5.0])
    damping = drive.viscous_friction + drive.electrical_damping  # b + Km Kb / Ra
    tau = drive.inertia / damping
    w_ss = drive.torque_constant / drive.resistance * volts / damping
    for k in range(40):
        t = k * H
        h.step(k, volts)
        # the outputs show the state at t, the shaft angle the state at t + h
        w = w_ss * (1 - math.exp(-t / tau))
        theta_end = w_ss * (t + H - tau * (1 - math.exp(-(t + H) / tau)))
        np.testing.assert_allclose(h.y[1], w, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(h.y[4], theta_end, rtol=1e-9, atol=1e-15)
        torque = drive.torque_constant * (volts - drive.back_emf_constant * w) / drive.resistance
        np.testing.assert_allclose(h.y[3], torque, rtol=1e-9)
        assert h.y[2].tolist() == volts.tolist()
    assert abs(h.y[1][0]) > 0.5 * abs(w_ss[0])  # it spun up


def test_the_motors_are_independent_and_start_at_rest():
    _, motor = _motor()
    h = BlockHarness(MotorBlock(motor, ("a", "b", "c")), ParamServer(), H)
    h.step(0, [0.0, 1.0, 0.0])
    assert h.y[0].tolist() == [0.0, 0.0, 0.0]
    assert h.y[4][0] == 0.0 and h.y[4][2] == 0.0 and h.y[4][1] > 0
