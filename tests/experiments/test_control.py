"""The Chapter 4 / Appendix C experiment: outputs, metrics against independent computations,
nonlinear vs linear agreement for small steps, and the voltage limit when it is on."""

from __future__ import annotations

import csv
import re

import numpy as np
import pytest
from scipy.linalg import expm

from brahma.control.lqr import design_lqr
from brahma.control.response import linear_response, settling_time
from brahma.experiments import control as exp
from brahma.experiments.control.metrics import (
    best_shift_lag,
    lag_chain_settling,
    lag_chain_step,
)
from brahma.experiments.control.setup import (
    SCENARIOS,
    STEP_EQ_4_17,
    Reference,
    build_setup,
)
from brahma.experiments.control.sim import simulate_bdf, simulate_discrete, simulate_linear
from brahma.host.commands.reproduce import chapters

R = np.array(STEP_EQ_4_17)


@pytest.fixture(scope="module")
def setup():
    return build_setup()


@pytest.fixture(scope="module")
def result(reproduce):
    return reproduce("control", exp.run)


def _read_csv(path):
    with path.open() as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], dtype=float)


def test_the_cli_finds_the_chapter_and_not_its_helpers():
    names = chapters()
    assert "control" in names
    assert not [n for n in names if n.startswith("_control") or n.startswith("control_")]


def test_writes_figures_tables_and_report(result):
    where, _ = result
    names = {p.name for p in where.iterdir()}
    for fig in ("fig_step", "fig_pulse", "fig_sine", "fig_grasp", "fig_step_discrete",
                "fig_4_21_4_23_sets", "fig_saturation", "fig_fastest_move",
                "fig_5_9_appendix_c_sine", "fig_5_10_appendix_c_pulse", "fig_lqr_energy"):
        assert f"{fig}.png" in names
        assert (where / f"{fig}.png").stat().st_size > 10_000
    for scenario in SCENARIOS:
        assert f"control_{scenario}.csv" in names
    assert {"appendix_c_sine.csv", "appendix_c_pulse.csv", "report.md", "metrics.json"} <= names
    report = (where / "report.md").read_text()
    for heading in ("Comparison with the thesis", "10-20 % gap", "Saturation on",
                    "fastest smooth move", "Appendix C", "LQR"):
        assert heading in report
    assert not re.search(r"\b(nan|None)\b|\|\s*-?inf\b", report)  # no missing numbers


def test_linear_settling_matches_an_independent_computation(result, setup):
    """The nominal step on the linear loop, recomputed here with linear_response from t = 0,
    and the analytic third-order lag chain of {-40, -50, -60}."""
    _, m = result
    K = setup.design("nominal").K
    t = np.arange(1001) * 1e-3
    xa, _ = linear_response(setup.aug, K, t, R)
    ts = settling_time(t, xa[:, :12], final=R, initial=np.zeros(12)).max()
    reported = m["scenarios"]["step"]["linear"]["settling_s"]
    assert reported == pytest.approx(ts, abs=1.5e-3)  # 1 ms grids, offset by the step time
    assert reported == pytest.approx(lag_chain_settling([-40, -50, -60]), abs=1.5e-3)
    for name in ("set1", "set2", "set3"):
        g = m["settling_gap"]["sets"][name]
        assert g["linear_run_2pct_s"] == pytest.approx(g["exact_2pct_s"], abs=1.5e-3)
        # the band said to reproduce the thesis's time does reproduce it
        poles = g["eigenvalue_groups"]
        assert lag_chain_settling(poles, g["band_matching_thesis"]) == pytest.approx(
            g["thesis_s"], rel=1e-9)


def test_lag_chain_is_the_exact_response_of_the_pole_chain():
    """Against the matrix exponential of a chain of first-order lags, distinct and repeated."""
    t = np.linspace(0.0, 0.5, 501)
    for poles in ([-20.0, -30.0, -40.0], [-25.0] * 3, [-7.0]):
        n = len(poles)
        A = np.diag(poles) + np.diag([-p for p in poles[1:]], -1)  # x_k' = λk x_k − λk x_{k−1}
        b = np.zeros(n)
        b[0] = -poles[0]
        y = [expm(np.block([[A, b[:, None]], [np.zeros((1, n + 1))]]) * s)[n - 1, n] for s in t]
        np.testing.assert_allclose(lag_chain_step(poles, t), y, atol=1e-12)
    assert lag_chain_settling([-1.0]) == pytest.approx(np.log(50.0), rel=1e-10)


def test_metrics_agree_with_the_csv(result, setup):
    where, m = result
    header, data = _read_csv(where / "control_step.csv")
    col = {h: i for i, h in enumerate(header)}
    joint = setup.joint_names[m["scenarios"]["step"]["nonlinear_bdf"]["peak_voltage_V_joint"]]
    assert np.abs(data[:, col[f"{joint}_V"]]).max() == pytest.approx(
        m["scenarios"]["step"]["nonlinear_bdf"]["peak_voltage_V"], rel=1e-8)
    header, data = _read_csv(where / "appendix_c_sine.csv")
    col = {h: i for i, h in enumerate(header)}
    e = data[:, col["ref_rad"]] - data[:, col["motor_rad"]]
    assert np.sqrt(np.mean(e**2)) == pytest.approx(
        m["appendix_c"]["sine"]["motor"]["rms_error_rad"], rel=1e-8)


def test_nonlinear_and_linear_agree_for_small_steps(setup):
    """The linearization error shrinks with the step: quadratic terms, relative to the step,
    fall in proportion to it."""
    t = np.arange(601) * 1e-3
    rel = []
    for scale in (0.1, 0.01):
        ref = Reference(lambda tt, s=scale: np.multiply.outer((tt >= 0.05).astype(float), s * R),
                        (0.05,))
        nl = simulate_bdf(setup, "nominal", ref, t)
        lin = simulate_linear(setup, "nominal", ref, t)
        rel.append(np.abs(nl.q - lin.q).max() / (scale * R.max()))
    assert rel[1] < 5e-5
    assert rel[1] < rel[0] / 5


def test_small_step_discrete_servo_settles_like_the_continuous_one(setup):
    ref = Reference(lambda tt: np.multiply.outer((tt >= 0.1).astype(float), 0.1 * R), (0.1,))
    disc = simulate_discrete(setup, "nominal", ref, 0.6)
    np.testing.assert_allclose(disc.q[-1], 0.1 * R, rtol=1e-4)
    lin = simulate_linear(setup, "nominal", ref, disc.t)
    assert np.abs(disc.q - lin.q).max() < 0.05 * 0.1 * R.max()


def test_saturation_on_never_exceeds_ten_volts(result, setup):
    _, m = result
    for name, entry in m["saturation_on"].items():
        for form in ("bdf", "discrete_4ms"):
            for aw, res in entry[form].items():
                assert res["peak_voltage_V"] <= 10.0 + 1e-12, (name, form, aw)
    # and where the free command needs more, the limit is really active
    assert m["scenarios"]["set3"]["nonlinear_bdf"]["peak_voltage_V"] > 13.0
    assert m["saturation_on"]["set3"]["bdf"]["none"]["saturation_fraction"] > 0.01
    sc = SCENARIOS["set3"]
    run = simulate_bdf(setup, sc.eig_set, sc.reference(), np.arange(1501) * 1e-3, u_max=10.0)
    assert np.abs(run.u).max() <= 10.0
    assert np.abs(run.command).max() > 10.5


def test_sine_lag_is_the_phase_delay_of_the_eigenvalues(result):
    _, m = result
    delay = sum(np.arctan(5.0 / lam) for lam in (40.0, 50.0, 60.0)) / 5.0
    for form in ("nonlinear_bdf", "linear"):
        assert m["scenarios"]["sine"][form]["lag_best_shift_s"] == pytest.approx(delay, abs=2e-3)
    assert m["explanations"]["nominal_sine_phase_delay_s"] == pytest.approx(delay, rel=1e-12)


def test_best_shift_lag_recovers_a_known_delay():
    t = np.arange(2001) * 1e-3

    def ref(tt):
        return np.sin(3.0 * np.atleast_1d(tt))[:, None] * np.array([1.0, 2.0])

    y = ref(t - 0.0371)
    np.testing.assert_allclose(best_shift_lag(t, y, Reference(ref, ())), 0.0371, atol=2e-5)


def test_fastest_move_is_verified_on_the_nonlinear_plant(result):
    _, m = result
    for title, e in m["fastest_duration"].items():
        if "at" not in e:
            assert e["minimum_jerk"]["duration"] == 0.0
            assert e["minimum_jerk"]["step_peak_voltage"] <= 10.0
            continue
        assert e["at"]["nonlinear_peak_V"] <= 10.0, title
        assert e["faster"]["nonlinear_peak_V"] > 10.0, title
        assert e["scan"]["monotone_decreasing"], title


def test_lqr_points_recomputed(result, setup):
    _, m = result
    p = m["lqr"]["lqr_family"][4]
    Q = np.concatenate([np.zeros(24), np.full(12, p["q_z"])])
    K = design_lqr(setup.aug.A, setup.aug.B, Q, 1.0).K
    t = np.arange(5001) * 5e-4
    xa, u = linear_response(setup.aug, K, t, R)
    assert settling_time(t, xa[:, :12], final=R, initial=np.zeros(12)).max() == pytest.approx(
        p["settling_s"], abs=1e-12)
    assert np.trapezoid(np.sum(u**2, axis=1), t) == pytest.approx(p["energy_V2s"], rel=1e-9)


def test_appendix_c_pulse_settles_on_the_reference(result):
    where, m = result
    header, data = _read_csv(where / "appendix_c_pulse.csv")
    col = {h: i for i, h in enumerate(header)}
    t, ref, th = data[:, col["t_s"]], data[:, col["ref_rad"]], data[:, col["motor_rad"]]
    k = (t > 0.9) & (t < 1.0)  # end of the first half period, reference 15 rad
    np.testing.assert_allclose(th[k], ref[k], atol=1e-2)
    pulse = m["appendix_c"]["pulse"]["motor"]
    assert 0.0 < pulse["settling_2pct_s"] < 1.0 and pulse["peak_voltage_V"] <= 10.0
