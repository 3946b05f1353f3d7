"""The device node's motor model: parameters of the unit, armature, stick-slip friction, backlash,
quantization of DAC codes and encoder counts, seeded noise."""

import dataclasses
import math

import numpy as np
import pytest

from brahma.errors import ConfigError
from brahma.io.codes import IP_BIPOLAR_10V_12BIT, volts_to_code
from brahma.io.encoder import angle_to_counts
from brahma.io.errors import ValueRangeError
from brahma.io.sim import bench_motor as dm
from brahma.model.params import load_hand

HAND = load_hand()
LSB = IP_BIPOLAR_10V_12BIT.lsb
STEP = 2 * math.pi / 2000  # rad per count at the motor shaft


def device(unit="bench-1", load=None, sensing=None, substep_s=1e-4):
    u = dm.get_unit(unit) if isinstance(unit, str) else unit
    ld = load or dm.finger_load(HAND)
    return dm.build_device(HAND.actuator, ld, u, sensing or dm.Sensing(), substep_s)


def run(model, state, volts, seconds, period_s=1e-3):
    dm.set_dac_code(model, state, int(volts_to_code(volts)))
    for _ in range(round(seconds / period_s)):
        dm.advance(model, state, period_s)


def test_bench_unit_applies_its_differences_to_the_nominal_drive():
    m = device("bench-1")
    a = HAND.actuator.motor
    d = m.differences()
    assert d["resistance"] == (a.resistance, pytest.approx(1.08 * a.resistance))
    assert d["torque_constant"] == (a.torque_constant, pytest.approx(0.95 * a.torque_constant))
    assert d["back_emf_constant"][1] == pytest.approx(0.95 * a.back_emf_constant)
    assert m.drive.inertia == pytest.approx(1.03 * m.nominal.inertia)
    assert m.backlash == pytest.approx(HAND.actuator.gearhead.backlash)
    assert m.friction.coulomb > 0 and m.amp_offset_v == 0.005
    assert device("nominal").differences() == {}
    assert device("nominal").backlash == 0 and device("nominal").friction.static == 0


def test_drawn_units_stay_within_tolerance_and_are_reproducible_by_seed():
    base = dm.get_unit("bench-1")
    tol = dict(base.tolerance)
    draws = [dm.draw_unit(base, s) for s in range(20)]
    for u in draws:
        assert abs(u.resistance_scale / base.resistance_scale - 1) <= tol["resistance_scale"]
        assert abs(u.friction.coulomb / base.friction.coulomb - 1) <= tol["friction"]
        assert u.friction.static >= u.friction.coulomb and u.tolerance == ()
    assert len({u.resistance_scale for u in draws}) == 20
    assert dm.draw_unit(base, 7) == dm.draw_unit(base, 7)
    m1, s1 = dm.build_named("bench-1", seed=4)
    m2, s2 = dm.build_named("bench-1", seed=4)
    assert s1.entropy == s2.entropy and s1.spawn_key == s2.spawn_key
    m3, _ = dm.build_named("bench-1", seed=5)
    assert m1 == m2 and m1.drive != m3.drive and m1.unit == "bench-1~4"
    exact, _ = dm.build_named("bench-1", seed=4, tolerance=False)
    assert exact.drive == device("bench-1").drive


def test_steady_speed_follows_the_unit_parameters_not_the_nominal_ones():
    """A bare inertia at constant voltage settles at Km (Va - Kb w)/Ra = Bm w + Coulomb."""
    load = dm.inertia_load(2e-5)
    for unit in ("nominal", "bench-1"):
        m = device(unit, load)
        s = dm.initial_state(m)
        run(m, s, 3.0, 0.3)
        va = 3.0 + m.amp_offset_v
        assert s.omega_m == pytest.approx(dm.steady_speed(m.drive, va, m.friction.coulomb),
                                          rel=2e-3)
    bench, nominal = device("bench-1", load), device("nominal", load)
    assert dm.steady_speed(bench.drive, 3.0, bench.friction.coulomb) != pytest.approx(
        dm.steady_speed(nominal.drive, 3.0), rel=5e-3)


def test_full_armature_current_rises_with_the_electrical_time_constant():
    m = device("nominal", dm.inertia_load(1e-3))  # a heavy load: the rate stays ~0
    s = dm.initial_state(m)
    dm.set_dac_code(m, s, int(volts_to_code(5.0)))
    tau = m.drive.inductance / m.drive.resistance
    dm.advance(m, s, tau)
    v = float(IP_BIPOLAR_10V_12BIT.code_to_volts(volts_to_code(5.0)))
    assert s.current == pytest.approx(v / m.drive.resistance * (1 - math.exp(-1)), rel=1e-3)


def test_below_breakaway_the_motor_does_not_move_and_above_it_does():
    m = device("bench-1", dm.inertia_load(2e-5))
    breakaway_v = m.friction.static * m.drive.resistance / m.drive.torque_constant
    s = dm.initial_state(m)
    run(m, s, 0.8 * breakaway_v - m.amp_offset_v, 0.2)
    assert s.theta_m == 0.0 and s.omega_m == 0.0 and s.stuck
    run(m, s, 1.3 * breakaway_v, 0.2)
    assert s.omega_m > 0 and not s.stuck


def test_coulomb_friction_really_stops_the_motor_where_viscous_braking_only_slows_it():
    results = {}
    for unit in ("bench-1", "nominal"):
        m = device(unit)
        s = dm.initial_state(m)
        run(m, s, 3.0, 0.3)
        assert s.omega_m > 50
        run(m, s, 0.0 - m.amp_offset_v, 0.3)
        theta, counts = s.theta_m, dm.read_counts(m, s)
        run(m, s, 0.0 - m.amp_offset_v, 0.5)
        results[unit] = (s.omega_m, s.theta_m - theta, dm.read_counts(m, s) - counts, s.stuck)
    omega, moved, counted, stuck = results["bench-1"]
    assert omega == 0.0 and moved == 0.0 and counted == 0 and stuck
    assert results["nominal"][0] != 0.0 and results["nominal"][1] != 0.0


def test_backlash_dead_zone_passes_no_torque_inside_the_gap_and_only_pushes_outside():
    m = device("bench-1")
    half = m.backlash / 2
    kc, bc = m.drive.coupling_stiffness, m.drive.coupling_damping
    assert dm.backlash_torque(m, 0.9 * half, 5.0) == 0.0
    assert dm.backlash_torque(m, -0.9 * half, -5.0) == 0.0
    assert dm.backlash_torque(m, half + 0.01, 0.0) == pytest.approx(kc * 0.01)
    assert dm.backlash_torque(m, -half - 0.01, 0.1) == pytest.approx(-kc * 0.01 + bc * 0.1)
    assert dm.backlash_torque(m, half + 1e-4, -1.0) == 0.0  # separating fast: no pulling
    nominal = device("nominal")
    assert dm.backlash_torque(nominal, -0.01, 0.2) == pytest.approx(-kc * 0.01 + bc * 0.2)


def test_the_load_stays_at_rest_until_the_motor_has_crossed_half_the_gap():
    m = device("bench-1", dm.inertia_load(2e-5))
    s = dm.initial_state(m)
    dm.set_dac_code(m, s, int(volts_to_code(1.0)))
    eta, half = m.drive.ratio, m.backlash / 2
    engaged_at = None
    for _ in range(4000):
        dm.advance(m, s, 1e-4)
        if s.omega_c != 0.0:
            engaged_at = s.theta_m / eta
            break
        assert s.theta_c == 0.0
    assert engaged_at is not None
    assert engaged_at > half and engaged_at - half < 1e-4 * s.omega_m / eta * 2


def test_dac_codes_are_quantized_and_checked():
    m = device("bench-1")
    s = dm.initial_state(m)
    assert dm.armature_voltage(m, s) == 0.0  # disabled at power-up
    dm.set_dac_code(m, s, 2049)
    assert s.dac_volts == LSB and s.enabled
    assert dm.armature_voltage(m, s) == pytest.approx(LSB + 0.005)
    dm.set_dac_code(m, s, 4095)
    assert dm.armature_voltage(m, s) == m.drive.voltage_limit  # 9.995 V + 5 mV, clamped
    dm.set_enabled(s, False)
    assert dm.armature_voltage(m, s) == 0.0
    for bad in (-1, 4096, 2.5, True, "2048"):
        with pytest.raises(ValueRangeError, match="DAC code"):
            dm.set_dac_code(m, s, bad)


def test_encoder_counts_are_the_floor_of_the_motor_angle_in_counts():
    m = device("bench-1")
    s = dm.initial_state(m)
    for k in (-3, 0, 1, 1999, 2000, 123456):
        s.theta_m = k * STEP
        assert dm.read_counts(m, s) == k
        s.theta_m = k * STEP - 1e-9
        assert dm.read_counts(m, s) == k - 1
        s.theta_m = (k + 0.5) * STEP
        assert dm.read_counts(m, s) == k
    s.theta_m = 2 * math.pi  # one motor turn
    assert dm.read_counts(m, s) == 2000


def test_read_counts_quantizes_as_the_encoder_does_and_refuses_a_non_finite_angle():
    m = device("bench-1")
    s = dm.initial_state(m)
    rng = np.random.default_rng(3)
    edges = np.arange(-50, 50) * m.encoder.rad_per_count  # on, just under, just over each edge
    angles = np.concatenate([edges, np.nextafter(edges, -np.inf), np.nextafter(edges, np.inf),
                             rng.uniform(-1e4, 1e4, 2000)])
    for a in angles.tolist():
        s.theta_m = a
        assert dm.read_counts(m, s) == int(angle_to_counts(m.encoder, a)), a
    for bad in (math.nan, math.inf):
        s.theta_m = bad
        with pytest.raises(ValueRangeError, match="finite"):
            dm.read_counts(m, s)


def test_sensor_noise_is_reproducible_by_seed_and_differs_between_seeds():
    m = device("bench-1", sensing=dm.Sensing(encoder_jitter_counts=0.3, current_noise_v=0.01))

    def readings(seed):
        s = dm.initial_state(m, seed)
        s.theta_m = 10 * STEP  # on an edge: jitter flips the count
        return [(dm.read_counts(m, s), dm.read_current_code(m, s)) for _ in range(200)]

    a, b, c = readings(1), readings(1), readings(2)
    assert a == b and a != c
    counts = {x for x, _ in a}
    assert counts == {9, 10}
    codes = np.array([y for _, y in a])
    assert 0.5 < codes.std() * LSB / 0.01 < 1.5  # the configured noise level, in codes
    quiet = device("bench-1", sensing=dm.Sensing(current_noise_v=0.0))
    s = dm.initial_state(quiet)
    assert {dm.read_current_code(quiet, s) for _ in range(50)} == {2048}


def test_finger_load_is_the_carried_links_about_the_joint():
    ld = dm.finger_load(HAND, "III", "theta6")
    distal = HAND.fingers["III"].links[3]
    r = distal.com[0]
    assert ld.inertia == pytest.approx(distal.inertia[2, 2] + distal.mass * r * r)
    assert ld.gravity_torque == pytest.approx(HAND.gravity * distal.mass * r)
    assert dm.finger_load(HAND, "III", "theta5").inertia > ld.inertia


@pytest.mark.parametrize("call, words", [
    (lambda: dm.get_unit("bench-9"), "unknown device unit"),
    (lambda: dm.build_named(load="spring"), "unknown load"),
    (lambda: dm.finger_load(HAND, "VI"), "finger load"),
    (lambda: device(load=dm.inertia_load(1e-9)), "substep_s"),
    (lambda: device(substep_s=0.01), "substep_s"),
    (lambda: dm.Friction(coulomb=2.0, static=1.0), "friction"),
    (lambda: dm.inertia_load(-1.0), "inertia"),
    (lambda: dataclasses.replace(dm.get_unit("nominal"), tolerance=(("colour", 0.1),)),
     "tolerance"),
])
def test_bad_parameters_are_refused_with_a_clear_message(call, words):
    with pytest.raises(ConfigError, match=words):
        call()


def test_advance_refuses_a_non_positive_duration():
    m = device()
    with pytest.raises(ValueRangeError, match="duration"):
        dm.advance(m, dm.initial_state(m), 0.0)
