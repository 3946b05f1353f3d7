"""Safe stops: the safety monitor (brahma.hil.safety) on its own and hooked into the target, and
the ±10 V clamp of the servo and DAC path (property tests).

Each target case states the expected detection and the safe state, and checks both:
  a joint past its range of motion  -> SafetyStopError "joint_limit" naming the joint -> run FAULT,
                                       every DAC output 0 V (code 2048)
  a runaway motor past 500 rad      -> "motor_angle" (Appendix C's limit) -> FAULT, 0 V
  an encoder frozen while driven    -> "frozen_encoder" within frozen_periods of being driven
                                       -> FAULT, 0 V
and a run inside the limits completes with the monitor checking every controller period."""

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from brahma.blocks.servo_node import ServoNode
from brahma.errors import ConfigError
from brahma.hil.safety import (
    SafetyLimits,
    SafetyTrip,
    check,
    controller_source,
    create_state,
    hook_target,
)
from brahma.hil.scenario import Scenario, step_amplitudes
from brahma.hil.target import Target, TargetOptions
from brahma.io.codes import IP_BIPOLAR_10V_12BIT
from brahma.io.encoder import EncoderModel
from brahma.io.errors import IoError
from brahma.io.sim import SimIp220
from brahma.model.params import load_hand
from brahma.rt import RtSettings, RunStatus

ZERO_CODE = IP_BIPOLAR_10V_12BIT.zero_code
AFAP = TargetOptions(realtime=False, rt=RtSettings.none(), status_every_s=0)


def limits(**kw):
    return SafetyLimits(("a", "b"), np.array([-1.0, 0.0]), np.array([1.0, 2.0]), 19.0, **kw)


# --------------------------------------------------------------------------- the checks

def test_inside_the_limits_nothing_trips():
    lim = limits()
    s = create_state(lim)
    for k in range(100):
        theta = np.array([0.5 - 1e-3 * k, 1.0 + 1e-3 * k])
        assert check(lim, s, theta, np.array([5.0, -5.0])) is None
    assert s.checks == 100 and s.trip is None


@pytest.mark.parametrize("theta, kind, joint, words", [
    ([1.11, 0.0], "joint_limit", "a", "joint a at 1.11 rad is past its limit [-1, 1]"),
    ([0.0, -0.101], "joint_limit", "b", "joint b at -0.101 rad is past its limit [0, 2]"),
    ([np.nan, 0.0], "joint_limit", "a", "not finite"),
])
def test_a_joint_past_its_limit_trips_and_is_named(theta, kind, joint, words):
    lim = limits()
    trip = check(lim, create_state(lim), np.array(theta), np.ones(2))
    assert isinstance(trip, SafetyTrip) and (trip.check, trip.joint) == (kind, joint)
    assert words in trip.message


def test_a_motor_past_500_rad_trips_even_inside_wide_joint_limits():
    lim = limits(margin=100.0)
    s = create_state(lim)
    assert check(lim, s, np.array([500 / 19 - 1e-6, 0.0]), np.ones(2)) is None
    trip = check(lim, s, np.array([500 / 19 + 1e-6, 0.0]), np.ones(2))
    assert trip.check == "motor_angle" and trip.joint == "a" and trip.limit == 500.0
    assert "beyond 500 rad (Appendix C safety limit)" in trip.message


def test_a_frozen_encoder_trips_only_while_driven_and_moving_resets_it():
    lim = limits(frozen_periods=5, frozen_volts=2.0)
    s = create_state(lim)
    theta = np.array([0.1, 0.2])
    for _ in range(20):  # the same count, not driven: a motor at rest
        assert check(lim, s, theta, np.array([1.9, 0.0])) is None
    for _ in range(4):  # driven, frozen: 4 periods
        assert check(lim, s, theta, np.array([3.0, 0.0])) is None
    assert check(lim, s, theta + np.array([1e-3, 0]), np.array([3.0, 0.0])) is None  # it moved
    trips = [check(lim, s, theta + np.array([1e-3, 0]), np.array([-3.0, 0.0])) for _ in range(5)]
    assert trips[:4] == [None] * 4
    assert trips[4].check == "frozen_encoder" and trips[4].joint == "a"
    assert "unchanged for 5 periods while driven at -3 V" in trips[4].message


def test_a_joint_faster_than_the_speed_limit_trips():
    lim = limits(speed_max=20.0, period_s=0.004)
    s = create_state(lim)
    u = np.ones(2)
    assert check(lim, s, np.array([0.0, 0.5]), u) is None  # the first: no rate yet
    assert check(lim, s, np.array([0.0, 0.5 + 0.079]), u) is None  # 19.75 rad/s
    trip = check(lim, s, np.array([0.0, 0.579 + 0.081]), u)  # 20.25 rad/s
    assert (trip.check, trip.joint, trip.limit) == ("speed", "b", 20.0)
    assert trip.value == pytest.approx(20.25)
    assert "joint b moving at 20.25 rad/s, beyond 20 rad/s" in trip.message


def test_a_loop_that_does_not_follow_its_reference_trips_after_its_periods():
    lim = limits(tracking_error_max=0.3, tracking_periods=3, speed_max=1e6)
    s = create_state(lim)
    theta, ref = np.array([0.0, 0.5]), np.array([0.0, 0.9])  # 0.4 rad off on b
    u = np.array([0.0, 10.0])  # driven
    assert check(lim, s, theta, u, ref) is None
    assert check(lim, s, theta, u, ref) is None
    assert check(lim, s, theta, u, np.array([0.0, 0.7])) is None  # back within
    assert check(lim, s, theta, u, ref) is None
    assert check(lim, s, theta, np.zeros(2), ref) is None  # held at 0 V: not counted
    for _ in range(5):
        assert check(lim, s, theta, np.zeros(2), ref) is None
    assert [check(lim, s, theta, u, ref) is None for _ in range(3)] == [True, True, False]
    assert s.trip.check == "tracking_error" and s.trip.joint == "b"
    assert "tracking error 0.4 rad above 0.3 rad for 3 periods" in s.trip.message
    assert check(lim, create_state(lim), theta, np.zeros(2)) is None  # no reference: skipped


def test_nothing_is_checked_while_every_output_is_at_0_volts():
    lim = limits(speed_max=1.0)
    s = create_state(lim)
    far = np.array([5.0, -5.0])  # past both limits: at 0 V, gravity's or the plant's doing
    assert check(lim, s, far, np.zeros(2)) is None and check(lim, s, -far, np.zeros(2)) is None
    assert check(lim, s, far, np.array([0.0, 0.1])).check == "joint_limit"  # driven again


def test_limits_are_checked_and_come_from_the_hand_file():
    with pytest.raises(ConfigError, match=r"lower 1\.0 > upper 0\.0"):
        SafetyLimits(("a",), np.array([1.0]), np.array([0.0]), 19.0)
    with pytest.raises(ConfigError, match="must be 2 numbers"):
        SafetyLimits(("a", "b"), np.zeros(3), np.ones(3), 19.0)
    with pytest.raises(ConfigError, match="speed_max must be > 0"):
        limits(speed_max=0.0)
    with pytest.raises(ConfigError, match="tracking_periods must be an int >= 1"):
        limits(tracking_periods=True)
    with pytest.raises(ConfigError, match="frozen_periods"):
        limits(frozen_periods=0)
    with pytest.raises(ConfigError, match="no joint"):
        SafetyLimits.from_hand(load_hand(), ["VI_theta3"])
    lim = SafetyLimits.from_hand(load_hand(), ["III_theta5", "V_theta3"])
    assert lim.lower.tolist() == [0.0, -0.7] and lim.upper.tolist() == [1.75, 0.7]
    assert lim.gear_ratio == 19.0


# --------------------------------------------------------------------------- in the target

def assert_safe_state(target, result, kind, joint=None):
    """The run ended by the monitor's trip of `kind` (on `joint`, or on any joint of the
    target), with every output at 0 V and the log's last voltage sample 0 V."""
    assert result.run.status == RunStatus.FAULT
    assert result.run.fault.task == "safety"
    trip = target._safety.state.trip
    assert trip.check == kind and trip.joint == (joint or trip.joint)
    assert trip.joint in target.joint_names
    message = result.run.fault.message
    assert "SafetyStopError: " in message and trip.joint in message
    assert np.all(target.boards.dac_codes() == ZERO_CODE)
    assert np.all(target.boards.dac_volts() == 0.0)
    v = target.taps["voltage"]
    assert np.all(v.read_since(v.count - 1).values[-1] == 0.0)  # the log ends at 0 V
    return trip


def target_with_monitor(scenario, **options):
    t = Target(scenario, AFAP)
    t._safety = hook_target(t, **options)
    return t


def first_tick_beyond(target, joint, limit):
    """The first controller tick whose measured angle of `joint` is beyond `limit` (rad)."""
    m = target.taps["measured_angle"].read_since(0)
    j = target.joint_names.index(joint)
    over = m.ticks[np.abs(m.values[:, j]) > limit]
    return int(over[0]) if over.size else None


def test_a_step_past_the_thumb_abduction_range_stops_the_run(record):
    # V_theta3 (range +-0.7 rad in the hand file) commanded to 0.85 rad: the monitor stops the
    # run as the joint crosses 0.8 rad (range + the default margin, 0.1 rad)
    names = Target(Scenario(), AFAP).joint_names
    amp = step_amplitudes(names)
    amp[names.index("V_theta3")] = 0.85
    target = target_with_monitor(Scenario(amplitude=tuple(amp)))
    result = target.run(duration_s=2.0)
    trip = assert_safe_state(target, result, "joint_limit", "V_theta3")
    assert 0.8 < trip.value < 0.85
    assert 0.5 < result.run.fault.tick * 1e-3 < 0.8  # after the step at 0.5 s
    crossed = first_tick_beyond(target, "V_theta3", 0.8)
    assert crossed == result.run.fault.tick  # the same controller step
    record("fault", "joint past its range of motion (a 0.85 rad step of V_theta3 vs +-0.7 rad)",
           expected="safety monitor: safe stop, 0 V",
           detection="0 ticks: the controller step that measured it past 0.8 rad",
           data_lost="none (log ends with the 0 V sample)", state="FAULT, every DAC at 0 V")


def test_inside_the_limits_the_monitor_checks_every_period_and_never_trips():
    names = Target(Scenario(), AFAP).joint_names
    amp = step_amplitudes(names)
    assert amp[names.index("V_theta3")] == pytest.approx(0.61)  # the Eq. 4.17 default is inside
    target = target_with_monitor(Scenario(amplitude=tuple(amp)))
    result = target.run(duration_s=2.0)
    assert result.run.status == RunStatus.COMPLETED, result.run.fault
    assert target._safety.state.checks == 500  # 2 s at 250 Hz
    assert result.run.tasks["safety"].activations == 500


def test_a_runaway_motor_is_stopped_at_500_rad(record):
    # joint limits, the speed and the tracking checks off: the Appendix C limit is the last
    target = target_with_monitor(Scenario(fingers="III"), margin=1e6, speed_max=1e6,
                                 tracking_error_max=1e6)
    target.params.request("K", -np.asarray(target.params.get("K")))  # positive feedback
    result = target.run(duration_s=5.0)
    trip = assert_safe_state(target, result, "motor_angle")
    assert 500.0 < trip.value < 520.0  # one period past the limit at most
    crossed = first_tick_beyond(target, trip.joint, 500.0 / target._safety.limits.gear_ratio)
    assert crossed == result.run.fault.tick
    record("fault", "runaway motor (positive-feedback gain) past 500 rad",
           expected="safety monitor (Appendix C limit): safe stop, 0 V",
           detection=f"0 ticks: the step that measured {trip.value:.0f} rad",
           data_lost="none", state="FAULT, every DAC at 0 V")


def test_an_encoder_frozen_while_driven_is_stopped(record):
    target = target_with_monitor(Scenario(fingers="III"), frozen_periods=25)
    j = target.joint_names.index("III_theta5")
    board, ch = target.boards.quads[j // 4], j % 4
    frozen = {}

    def freeze(tick):  # from 0.3 s on the encoder of III_theta5 stops counting
        if tick >= 300:
            frozen.setdefault("angle", target.plant.motor_angles(target.plant_state)[j])
            board.set_shaft_angle(ch, frozen["angle"])

    target.executive.add_boundary_hook(freeze)
    result = target.run(duration_s=2.0)
    trip = assert_safe_state(target, result, "frozen_encoder", "III_theta5")
    assert trip.value == 25
    # the step at 0.5 s winds the integrator up; from the first period driven at >= 2 V, the
    # trip comes exactly 24 periods later (the 25th unchanged reading)
    u = target.taps["command"].read_since(0)
    driven = u.ticks[(np.abs(u.values[:, j]) >= 2.0) & (u.ticks >= 300)]
    assert driven.size and 500 <= driven[0] < 600
    assert result.run.fault.tick - driven[0] == 24 * 4
    record("fault", "encoder frozen (same count) while driven",
           expected="safety monitor: safe stop after 25 periods driven at >= 2 V, 0 V",
           detection="25 controller periods (100 ms) after the first driven period",
           data_lost="none", state="FAULT, every DAC at 0 V")


# --------------------------------------------------------------------------- the ±10 V clamp

ENCODER = EncoderModel(500, 4, 19.0)
finite = st.floats(allow_nan=False, allow_infinity=False)


def dac_board():
    dac = SimIp220("clamp")
    dac.configure({"slot": "a"})
    dac.activate()
    return dac


@settings(max_examples=300, deadline=None)
@given(K=hnp.arrays(float, (2, 6), elements=st.floats(-1e150, 1e150)),
       counts=st.lists(hnp.arrays(np.int64, 2, elements=st.integers(-(1 << 23), (1 << 23) - 1)),
                       min_size=1, max_size=8),
       ref=hnp.arrays(float, 2, elements=st.floats(-1e6, 1e6)))
def test_the_servo_never_commands_more_than_10_volts(K, counts, ref):
    dac = dac_board()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # pinv of extreme gains, on purpose
        node = ServoNode(K, np.hstack([np.eye(2), np.zeros((2, 2))]), ENCODER, 0.004)
        state = node.create_state()
        for c in counts:
            codes = node.step(state, c, ref)
            assert np.all(np.abs(state.u) <= 10.0)
            assert np.all((codes >= 0) & (codes <= 4095))
            dac.write_codes(codes, [0, 1])
            pins = dac.output_volts()
            assert np.all((pins >= -10.0) & (pins <= 10.0))


@settings(max_examples=300, deadline=None)
@given(volts=hnp.arrays(float, 16, elements=st.floats(allow_nan=True, allow_infinity=True)))
def test_the_dac_pins_stay_within_10_volts_whatever_is_written(volts):
    dac = dac_board()
    dac.write(np.full(16, 3.0))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # 1e308 V / LSB overflows to inf
            dac.write(volts)
    except IoError:
        assert not np.all(np.isfinite(volts))  # only non-finite values are refused...
        assert np.all(dac.output_volts() == 0.0)  # ...and then every output is at 0 V
    else:
        assert np.all(np.isfinite(volts))
        c = IP_BIPOLAR_10V_12BIT
        clamped = c.code_to_volts(c.volts_to_code(np.clip(volts, -10.0, 10.0)))
        np.testing.assert_array_equal(dac.output_volts(), clamped)
    pins = dac.output_volts()
    assert np.all((pins >= -10.0) & (pins <= 10.0))


def test_the_servo_clamp_holds_even_for_overflowing_gains():
    node = ServoNode(np.array([[1e308, 0.0, 1e308]]), np.array([[1.0, 0.0]]), ENCODER, 0.004)
    state = node.create_state()
    node.step(state, np.array([0]), np.array([1.0]))
    state.servo.z[:] = -10.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        codes = node.step(state, np.array([50000]), np.array([1.0]))
    assert np.all(np.abs(state.u) <= 10.0) and 0 <= codes[0] <= 4095
    assert state.u[0] == 0.0 and codes[0] == 2048  # NaN (inf - inf) is the safe state, 0 V


def test_the_monitor_reads_the_controller_blocks_outputs():
    # the in-process servo and the rig's remote controller have the same output ports: the
    # monitor reads those
    target = Target(Scenario(fingers="III"), AFAP)
    theta, u, ref = controller_source(target)()
    assert theta is target.signal("measured_angle") and u is target.signal("command")
    assert ref is target.signal("reference")
    target.run(duration_s=0.6)  # past the step at 0.5 s
    servo = target.diagram.state(target.controller).node
    assert np.array_equal(theta, servo.theta) and np.array_equal(u, servo.u)
    assert np.any(u != 0.0)
