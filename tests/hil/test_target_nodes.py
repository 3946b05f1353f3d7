"""The target's parts in-process: the controller node sees only counts and DAC codes, the plant
node, the gain design, parameter files and the safe state after a fault."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from brahma.blocks.plant_node import PlantDivergedError, PlantNode, stable_substeps
from brahma.blocks.servo_node import ServoNode
from brahma.control.design import design_gain, eigenvalue_set
from brahma.control.servo import ServoController
from brahma.errors import ConfigError
from brahma.hil.scenario import EQ_4_17_STEPS, Scenario, step_amplitudes
from brahma.hil.target import Target, TargetOptions
from brahma.hil.target_params import load_params_file, param_specs
from brahma.io.codes import IP_BIPOLAR_10V_12BIT as DAC
from brahma.io.encoder import EncoderModel
from brahma.model.params import load_hand
from brahma.model.plant import build_plant
from brahma.rt import ParameterError, RtSettings, RunStatus

ETA = 19.0
ENC = EncoderModel(counts_per_turn=500, quadrature=4, gear_ratio=ETA)
JOINT_COUNT = 2 * math.pi / 2000 / ETA  # one count, at the joint


@pytest.fixture(scope="module")
def hand():
    return load_hand()


@pytest.fixture(scope="module")
def design(hand):
    return design_gain(hand, "III,IV,V")


def afap(**kw) -> TargetOptions:
    return TargetOptions(realtime=False, rt=RtSettings.none(), status_every_s=0, **kw)


# ---- gain design ------------------------------------------------------------------------------
def test_design_places_the_nominal_set_on_the_rigid_model(design):
    assert design.K.shape == (12, 36) and design.E.shape == (12, 24)
    from brahma.control.augmented import augment_model, closed_loop
    eig = np.linalg.eigvals(closed_loop(augment_model(design.linear), design.K))
    for value in (-40.0, -50.0, -60.0):  # 12 of each (Eq. 4.16, spec §4)
        assert np.sum(np.abs(eig - value) < 1e-3 * abs(value)) == 12
    assert design.plant.coupling == "rigid" and design.plant.armature == "reduced"


def test_eigenvalue_sets_scale_with_the_joints():
    assert sorted(eigenvalue_set("nominal", 4).real) == [-60] * 4 + [-50] * 4 + [-40] * 4
    with pytest.raises(ConfigError, match="12 closed-loop eigenvalues"):
        eigenvalue_set("-40x4", 4)


def test_step_amplitudes_follow_eq_4_17():
    names = [f"{f}_theta{k}" for f in ("III", "IV", "V") for k in range(3, 7)]
    assert step_amplitudes(names).tolist() == list(EQ_4_17_STEPS)
    assert step_amplitudes(["IV_theta5"]).tolist() == [0.6]


# ---- the controller node ----------------------------------------------------------------------
def test_servo_node_sees_counts_and_writes_codes(design):
    node = ServoNode(design.K, design.E, ENC, 0.004)
    assert dict(node.input_ports) == {"counts": 12, "theta_ref": 12}
    assert dict(node.output_ports) == {"dac_codes": 12}
    state = node.create_state()
    ref = np.full(12, 0.3)
    ctrl = ServoController(design.K, design.E, Ts=0.004)
    cstate = ctrl.create_state()
    rng = np.random.default_rng(1)
    counts = np.zeros(12, dtype=np.int64)
    prev = None
    for _ in range(20):
        counts = counts + rng.integers(-50, 50, 12)
        codes = node.step(state, counts, ref).copy()
        theta = counts * JOINT_COUNT
        omega = np.zeros(12) if prev is None else (theta - prev) / 0.004
        prev = theta
        np.testing.assert_allclose(state.theta, theta, rtol=0, atol=1e-12)
        np.testing.assert_allclose(state.omega, omega, rtol=0, atol=1e-9)
        u = ctrl.step(cstate, np.concatenate([theta, omega]), ref)
        np.testing.assert_allclose(state.u, u, rtol=1e-12, atol=1e-12)
        assert codes.dtype.kind == "i" and np.all((codes >= 0) & (codes <= 4095))
        np.testing.assert_array_equal(codes, DAC.volts_to_code(u))


def test_servo_node_follows_24_bit_wraps(design):
    node = ServoNode(design.K, design.E, ENC, 0.004)
    state = node.create_state()
    top = (1 << 23) - 5
    node.step(state, np.full(12, top), np.zeros(12))
    node.step(state, np.full(12, -(1 << 23) + 5), np.zeros(12))  # wrapped: +10 counts
    np.testing.assert_allclose(state.theta, (top + 10) * JOINT_COUNT, rtol=1e-12)
    np.testing.assert_allclose(state.omega, 10 * JOINT_COUNT / 0.004, rtol=1e-9)


def test_servo_node_rejects_what_hardware_cannot_give(design):
    node = ServoNode(design.K, design.E, ENC, 0.004)
    with pytest.raises(ConfigError, match="integer counter readings"):
        node.step(node.create_state(), np.zeros(12), np.zeros(12))  # float "counts"


def test_output_enable_off_writes_zero_volts_and_holds_reset(design):
    node = ServoNode(design.K, design.E, ENC, 0.004)
    state = node.create_state()
    for _ in range(5):
        node.step(state, np.zeros(12, dtype=np.int64), np.full(12, 0.5))
    assert np.any(state.servo.z != 0)
    codes = node.step(state, np.zeros(12, dtype=np.int64), np.full(12, 0.5), enabled=False)
    assert np.all(codes == DAC.zero_code) and np.all(state.servo.z == 0)


def test_servo_node_bumpless_gain_switch_keeps_the_command(design):
    node = ServoNode(design.K, design.E, ENC, 0.004, u_max=np.inf)
    state = node.create_state()
    counts, ref = np.arange(12, dtype=np.int64) * 40, np.full(12, 0.3)
    for _ in range(5):
        node.step(state, counts, ref)
    x = state.x.copy()
    before = design.K @ np.concatenate([x, state.servo.z])
    with pytest.raises(ConfigError, match="run state"):
        node.set_gains(2 * design.K, bumpless=True)
    node.set_gains(2 * design.K, bumpless=True, state=state)
    node.step(state, counts, ref)  # the same counts: the same x, omega = 0 again
    np.testing.assert_array_equal(state.x, x)
    np.testing.assert_allclose(state.u, before, rtol=1e-9, atol=1e-12)


# ---- the plant node ---------------------------------------------------------------------------
def test_substeps_keep_explicit_methods_stable(hand):
    flex = build_plant(hand, "III,IV,V", coupling="flexible")
    rigid = build_plant(hand, "III,IV,V", coupling="rigid")
    n_flex = stable_substeps(flex, 1e-3, "rk4")
    assert n_flex > 1 and stable_substeps(rigid, 1e-3, "rk4") == 1
    assert stable_substeps(flex, 1e-3, "zoh_implicit") == 1
    for substeps, diverges in ((n_flex, False), (1, True)):
        node = PlantNode(flex, 1e-3, "rk4", substeps)
        st = node.create_state()
        volts = np.full(12, 2.0)
        try:
            for k in range(200):
                node.step(st, k * 1e-3, volts)
        except PlantDivergedError as exc:
            assert diverges, exc
            assert "substep" in str(exc)
        else:
            assert not diverges
            assert np.all(np.abs(node.joint_angles(st)) < 10)


# ---- the whole target, in-process -------------------------------------------------------------
def _read(target: Target, name: str):
    return target.taps[name].read_since(0)


def test_controller_sees_only_quantized_counts_and_plant_only_dac_volts():
    target = Target(Scenario(), afap())
    result = target.run(duration_s=0.8)
    assert result.run.status is RunStatus.COMPLETED
    assert result.offsets() == {0: 200}  # synchronous: the counts show the controller's tick
    meas, motor = _read(target, "measured_angle"), _read(target, "motor_angle")
    cells = meas.values / JOINT_COUNT  # measured angles are whole counts at the joint
    np.testing.assert_allclose(cells, np.round(cells), rtol=0, atol=1e-6)
    assert np.unique(np.round(cells)).size > 50  # and the joints did move
    # ... the floor-quantized motor angle of the same tick, divided by eta
    at = np.searchsorted(motor.ticks, meas.ticks)
    np.testing.assert_array_equal(motor.ticks[at], meas.ticks)
    expected = np.floor(motor.values[at] / (2 * math.pi / 2000) + 1e-9) * JOINT_COUNT
    np.testing.assert_allclose(meas.values, expected, rtol=0, atol=1e-9)
    # the plant's voltage over ticks k..k+3 is the DAC code written at k, in volts
    codes, volts = _read(target, "dac_code"), _read(target, "voltage")
    k = codes.ticks[:-1]  # the last sample is the safe state at the end
    for lag in range(4):
        rows = np.searchsorted(volts.ticks, k + lag)
        np.testing.assert_array_equal(volts.values[rows], DAC.code_to_volts(
            codes.values[:-1].astype(np.int64)))
    assert np.any(np.abs(volts.values) > 1.0)


def test_skipped_ticks_are_counted_as_lost_plant_time():
    target = Target(Scenario(), afap())
    target.boards.bring_up()
    for k in (0, 1, 2, 7, 8, 12):  # the executive skipped 3..6 and 9..11
        target.plant_task.step(k, k * 1e-3)
    assert target.plant_task.missed == 7
    assert _read(target, "joint_angle").ticks.tolist() == [0, 1, 2, 7, 8, 12]


def test_parameter_file_schedule_takes_effect_at_its_tick(tmp_path: Path, design):
    np.savez(tmp_path / "gain.npz", K=2 * np.asarray(design.K))
    (tmp_path / "p.toml").write_text(
        'K = "gain.npz"\n[reference]\nkind = "pulse"\nperiod = 0.4\nt0 = 0.1\n'
        '[[schedule]]\nt = 0.6\nreference.kind = "zero"\n'
        '[[schedule]]\nt = 0.7\noutput.enable = false\n')
    pf = load_params_file(tmp_path / "p.toml", param_specs(12))
    target = Target(Scenario(), afap(), params_file=pf)
    np.testing.assert_array_equal(target.params.get("K"), 2 * np.asarray(design.K))
    target.run(duration_s=0.8)
    changes = {(c.name, c.tick) for c in target.params.change_log}
    assert changes == {("reference.kind", 600), ("output.enable", 700)}
    ref = _read(target, "reference")
    pulse_on = (ref.ticks >= 100) & (ref.ticks < 300)
    assert np.all(ref.values[pulse_on] != 0) and np.all(ref.values[ref.ticks >= 600] == 0)
    assert np.all(ref.values[(ref.ticks > 300) & (ref.ticks < 500)] == 0)  # 300: float edge
    codes = _read(target, "dac_code")
    assert np.all(codes.values[codes.ticks >= 700] == DAC.zero_code)
    assert np.any(codes.values[(codes.ticks > 100) & (codes.ticks < 600)] != DAC.zero_code)


def test_parameter_file_errors_name_the_problem(tmp_path: Path):
    specs = param_specs(12)
    bad = tmp_path / "bad.toml"
    bad.write_text('[reference]\nkynd = "step"\n')
    with pytest.raises(ConfigError, match=r"reference\.kynd"):
        load_params_file(bad, specs)
    bad.write_text("[reference]\namplitude = [0.1, 0.2]\n")
    with pytest.raises(ParameterError, match=r"reference.amplitude.*shape \(2,\)"):
        load_params_file(bad, specs)
    bad.write_text('[[schedule]]\nreference.kind = "zero"\n')
    with pytest.raises(ConfigError, match="time t"):
        load_params_file(bad, specs)


def test_a_fault_in_a_task_drives_the_dac_to_zero_and_closes_the_log(tmp_path: Path):
    target = Target(Scenario(), afap(log_path=tmp_path / "run.mcap"))
    original = target.plant_task.step

    def failing(tick: int, t: float) -> None:
        if tick == 300:
            raise RuntimeError("injected")
        original(tick, t)

    target.plant_task.step = failing  # the executive calls the bound step
    result = target.run(duration_s=1.0)
    assert result.run.status is RunStatus.FAULT and not result.ok
    assert "injected" in result.run.fault.message and result.run.fault.task == "plant"
    volts, codes = _read(target, "voltage"), _read(target, "dac_code")
    assert np.any(volts.values[:-1] != 0)  # the outputs were driving before the fault ...
    assert np.all(volts.values[-1] == 0) and np.all(codes.values[-1] == DAC.zero_code)  # ...
    assert all("fault" in (d.last_fault or "") for d in target.boards.dacs)
    from brahma.logs import read_log
    log = read_log(tmp_path / "run.mcap")
    assert log.complete and log.end is not None
    assert log.timing[-1]["status"] == "fault"
    assert np.all(log.signals["voltage"].values[-1] == 0)
