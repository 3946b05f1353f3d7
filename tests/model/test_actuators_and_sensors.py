"""Drive physics (Eq. 3.4-3.11, Fig. 5.21) and the sensor models (encoder floor, ADC codes)."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from brahma.errors import ConfigError
from brahma.model import actuators as act
from brahma.model.params import load_hand
from brahma.model.sensors import BipolarConverter, encoder_angle, encoder_counts


@pytest.fixture(scope="module")
def drive():
    return act.Drive.from_actuator(load_hand().actuator)


def test_drive_takes_the_parameter_file_values(drive):
    a = load_hand().actuator
    assert drive.inertia == a.motor.rotor_inertia + a.gearhead.inertia
    assert drive.ratio == 19 and drive.efficiency == a.gearhead.efficiency
    assert drive.voltage_limit == 10
    # the RE 25's armature pole, spec §3: L/Ra ~ 0.104 ms
    assert drive.electrical_pole == pytest.approx(-1 / 0.104e-3, rel=0.01)


def test_full_armature_settles_on_the_reduced_current(drive):
    """Integrating L di/dt = Va - Ra i - Kb w (Eq. 3.10) at fixed speed for 20 time constants
    lands on the gain model (Va - Kb w)/Ra (§3.1.1)."""
    va, w = 6.0, 40.0
    i, tau_e = 0.0, drive.inductance / drive.resistance
    h = tau_e / 200
    for _ in range(4000):
        i += h * float(act.armature_current_rate(drive, va, i, w))
    assert i == pytest.approx(float(act.reduced_current(drive, va, w)), rel=1e-6)
    assert float(act.armature_current_rate(drive, va, act.reduced_current(drive, va, w), w)) \
        == pytest.approx(0.0, abs=1e-9)


def test_reduced_motor_torque_stall_and_no_load(drive):
    v = 10.0
    stall = float(act.reduced_motor_torque(drive, v, 0.0))
    assert stall == pytest.approx(0.0356 * 10 / 5.29)
    assert float(act.reduced_motor_torque(drive, v, v / drive.back_emf_constant)) == \
        pytest.approx(0.0, abs=1e-12)
    assert float(act.motor_torque(drive, 2.0)) == pytest.approx(2 * 0.0356)


def test_saturation_clips_at_the_limit(drive):
    np.testing.assert_array_equal(act.saturate(np.array([-20, -10, 3.3, 10, 11]), drive),
                                  [-10, -10, 3.3, 10, 10])


def test_gear_output_torque_applies_ratio_and_efficiency(drive):
    assert float(act.gear_output_torque(drive, 0.01)) == pytest.approx(0.01 * 19 * 0.72)


def test_coupling_torque_vanishes_when_aligned_and_pulls_the_joint_along(drive):
    assert float(act.coupling_torque(drive, 19 * 0.3, 19 * 2.0, 0.3, 2.0)) == pytest.approx(0.0)
    ahead = float(act.coupling_torque(drive, 19 * 0.31, 19 * 2.0, 0.3, 2.0))
    assert ahead == pytest.approx(drive.coupling_stiffness * 0.01)
    faster = float(act.coupling_torque(drive, 19 * 0.3, 19 * 2.1, 0.3, 2.0))
    assert faster == pytest.approx(drive.coupling_damping * 0.1)


@given(st.floats(-0.05, 0.05), st.floats(-20, 20), st.floats(-500, 500), st.floats(0, 1))
def test_rigid_reflection_is_eq_3_4_with_theta_m_eta_theta_c(tau_m, w, a, frac):
    """The joint-space form (Eq. 3.6-3.7) and the motor equation (Eq. 3.4) agree: with the
    joint torque tau_c the reflection predicts, Eq. 3.4 gives the motor acceleration eta*a."""
    d = act.Drive.from_actuator(load_hand().actuator)
    r = act.rigid_reflection(d)
    tau_c = r.torque_gain * tau_m - r.armature * a - r.damping * w
    got = float(act.motor_acceleration(d, tau_m, d.ratio * w, tau_c))
    assert got == pytest.approx(d.ratio * a, rel=1e-9, abs=1e-9)


# --- encoder --------------------------------------------------------------------------------

CPT = 2000


def test_encoder_counts_a_turn_and_floors_negative_angles():
    assert int(encoder_counts(2 * math.pi, CPT)) == 2000
    assert int(encoder_counts(-1e-9, CPT)) == -1
    assert int(encoder_counts(0.0, CPT)) == 0
    assert int(encoder_counts(-2 * math.pi, CPT)) == -2000
    step = 2 * math.pi / CPT
    assert int(encoder_counts(1.5 * step, CPT)) == 1
    assert int(encoder_counts(-1.5 * step, CPT)) == -2


def test_encoder_is_exact_on_cell_edges():
    k = np.arange(-50_000, 50_000, 7)
    np.testing.assert_array_equal(encoder_counts(encoder_angle(k, CPT), CPT), k)


@given(st.floats(-1e4, 1e4, allow_nan=False))
def test_encoder_cell_contains_the_angle(theta):
    k = int(encoder_counts(theta, CPT))
    assert float(encoder_angle(k, CPT)) <= theta < float(encoder_angle(k + 1, CPT))


# --- ADC ------------------------------------------------------------------------------------

def test_adc_codes_round_and_clamp():
    adc = BipolarConverter()
    assert adc.lsb == 20 / 4096
    np.testing.assert_array_equal(adc.volts_to_code([0.0, -10.0, 10.0, 50.0, -50.0]),
                                  [2048, 0, 4095, 4095, 0])
    assert int(adc.volts_to_code(0.6 * adc.lsb)) == 2049
    assert int(adc.volts_to_code(-0.6 * adc.lsb)) == 2047
    assert float(adc.code_to_volts(4095)) == pytest.approx(10 - adc.lsb)


@given(st.floats(-10, 10 - 20 / 4096))
def test_adc_roundtrip_within_half_an_lsb(v):
    adc = BipolarConverter()
    assert abs(float(adc.code_to_volts(adc.volts_to_code(v))) - v) <= adc.lsb / 2 + 1e-12


def test_adc_rejects_bad_geometry():
    with pytest.raises(ConfigError, match="bits"):
        BipolarConverter(bits=0)
    with pytest.raises(ConfigError, match="full scale"):
        BipolarConverter(full_scale=-1)
