"""The HIL chapter's rigs on their own: the finger rig is the production target (its traces are
the target's run log, tick for tick), the test signals reach the target's reference exactly,
the motor rig against the offline Appendix C run, the run options, the test signals and the
one-difference device models."""

import numpy as np
import pytest

from brahma.experiments.control import appendix_c as appc
from brahma.experiments.hil.device import DeviceSpec
from brahma.experiments.hil.device_replica import one_difference_models
from brahma.experiments.hil.finger import (
    SCENARIO,
    RunSpec,
    finger_setup,
    run_finger,
    signal_reference,
)
from brahma.experiments.hil.motor import run_motor_rig
from brahma.experiments.hil.rig import rig_scenario
from brahma.experiments.hil.signals import test_signals as make_signals
from brahma.hil.target import Target, TargetOptions
from brahma.io.sim import bench_motor as dm
from brahma.logs import read_signals
from brahma.model.params import load_hand

HAND = load_hand()


def test_the_classical_finger_rig_is_the_project_target_tick_for_tick(tmp_path):
    """The run's traces (the target's taps) are what `brahma target` logs for that scenario."""
    Target(rig_scenario(), TargetOptions(realtime=False, log_path=tmp_path / "run.mcap",
                                         status_every_s=0)).run(duration_s=0.6)
    q = read_signals(tmp_path / "run.mcap")["joint_angle"]
    run = run_finger(finger_setup(HAND, None, rig_scenario()),
                     RunSpec("classical", "synchronous", False), 0.6)
    assert q.values.shape == (600, 4) and np.ptp(q.values[:, 2]) > 0.3
    np.testing.assert_array_equal(run.trace.q[q.ticks], q.values)
    assert run.counts_lag.histogram == {0: 150}
    assert run.trace.probe is None and run.reference_off == 0


def test_the_test_signals_reach_the_targets_reference_sample_for_sample(tmp_path):
    """The target's reference block plays the minimum-jerk moves exactly at every controller
    sample, and the target's run log records them as its reference."""
    signals = make_signals(0.5)
    Target(SCENARIO, TargetOptions(realtime=False, log_path=tmp_path / "run.mcap",
                                   status_every_s=0),
           reference=signal_reference(signals, 1000)).run(duration_s=1.0)
    ref = read_signals(tmp_path / "run.mcap")["reference"]
    assert ref.ticks.tolist() == list(range(0, 1000, 4))
    np.testing.assert_array_equal(ref.values, signals.sampled(ref.ticks * 1e-3))
    assert np.ptp(ref.values[:, 1]) > 0.2
    run = run_finger(finger_setup(HAND, signals), RunSpec("classical", "synchronous", False),
                     1.0)
    assert run.reference_off == 0


def test_the_motor_rig_is_the_offline_appendix_c_loop_up_to_quantization():
    ref = appc.REFERENCES["sine"]
    run = run_motor_rig(HAND, lambda t: float(ref(np.array(t))), 1.0, "sine", realtime=False)
    c = run.controller
    offline = appc.run_motor(HAND, ref(np.arange(c.t.size) * 0.004), "sine")
    assert np.max(np.abs(c.theta[:, 0])) > 5  # it moved
    err = np.max(np.abs(offline.theta - c.theta[:, 0]))
    assert 0 < err < 3 * 2 * np.pi / 2000  # a few encoder counts, not a different loop
    assert run.counts_lag.histogram == {0: c.t.size}


@pytest.mark.parametrize("spec, words", [
    (lambda: RunSpec("x", "sometimes", True), "executive"),
    (lambda: RunSpec("x", "multitask", False), "real time"),
    (lambda: RunSpec("x", "multitask", True, DeviceSpec("lockstep", 1e-3)), "lockstep"),
    (lambda: RunSpec("x", "synchronous", False, DeviceSpec("free", 1e-3)), "real-time"),
    (lambda: RunSpec("x", "synchronous", False, DeviceSpec("lockstep", 4e-3)), "period"),
])
def test_bad_run_specs_are_refused(spec, words):
    with pytest.raises(ValueError, match=words):
        spec()


def test_the_test_signals_are_smooth_start_and_end_at_rest_and_stay_in_range():
    for scale in (1.0, 0.5):
        s = make_signals(scale)
        t = np.arange(0, 4.0 * scale, 1e-3)
        ref = s.sampled(t)
        assert np.all(ref[0] == 0) and np.allclose(ref[-1], 0)
        assert s.end <= t[-1]
        f = HAND.fingers["IV"]
        for j, joint in enumerate(f.joints):
            assert joint.lower <= ref[:, j].min() and ref[:, j].max() <= joint.upper
            assert ref[:, j].max() > 0.05
        rate = np.diff(ref, axis=0) / 1e-3
        # no corner: a rate step of these moves would be ~ amplitude / rise > 2 rad/s in 1 ms;
        # a minimum-jerk move changes it by at most 5.8 amplitude / rise^2 * 1 ms (0.15 here)
        assert np.max(np.abs(rate)) > 2.0
        assert np.max(np.abs(np.diff(rate, axis=0))) < 0.2
        np.testing.assert_allclose(s(0.3 * scale), ref[round(0.3 * scale / 1e-3)], atol=1e-12)


def test_one_difference_models_differ_from_nominal_in_the_named_values_only():
    actual, _ = dm.build_named("bench-1", seed=3, load="inertia", hand=HAND)
    nominal, _ = dm.build_named("nominal", tolerance=False, load="inertia", hand=HAND)
    models = one_difference_models(actual, nominal)
    assert models["nominal (datasheet values)"] is nominal
    assert models[f"all (unit {actual.unit})"] is actual
    ra = models["winding resistance Ra"]
    assert ra.differences() == {"resistance": actual.differences()["resistance"]}
    assert ra.friction == nominal.friction and ra.backlash == nominal.backlash == 0
    km = models["torque constant Km = Kb"].differences()
    assert set(km) == {"torque_constant", "back_emf_constant"}
    fr = models["dry friction (Coulomb + static)"]
    assert fr.differences() == {} and fr.friction == actual.friction and fr.friction.coulomb > 0
    bl = models["gearhead backlash"]
    assert bl.backlash == actual.backlash > 0 and bl.differences() == {}


def test_the_classical_rig_in_lockstep_is_the_in_process_run_exactly():
    """`brahma run` (target and controller node as processes, --afap lockstep) against the
    chapter's in-process classical run for the same reference."""
    from brahma.experiments.hil.rig import RIG_RUNS, baseline, compare, run_rig

    lockstep = next(r for r in RIG_RUNS if "--afap" in r.args)
    res = run_rig(lockstep, 0.6)
    assert res["exit_code"] == 0, res["outcome"]
    base = baseline(HAND, 0.6)
    assert np.ptp(base[:, 2]) > 0.1
    np.testing.assert_array_equal(res["q"], base)
    c = compare(res["q"], base)
    assert c["compared_ticks"] == 600 and c["max_abs_difference_rad"] == 0.0
