"""The Appendix A experiment: outputs, cross-checks and the physics its numbers must obey."""

from __future__ import annotations

import numpy as np
import pytest

from brahma.experiments import dynamics as exp
from brahma.host.commands.reproduce import chapters
from brahma.model import lagrange as lg
from brahma.model.params import load_hand


@pytest.fixture(scope="module")
def result(reproduce):
    return reproduce("dynamics", exp.run)


def test_the_cli_finds_the_chapter():
    assert "dynamics" in chapters()


def test_writes_the_figures_tables_and_report(result):
    where, _ = result
    names = {p.name for p in where.iterdir()}
    for fig in ("fig_A3_A10_sigmoid", "fig_A4_A5_energy_1x", "fig_A6_torques_1x",
                "fig_A7_A9_split_1x", "fig_A11_A12_energy_2x", "fig_A13_torques_2x",
                "fig_A14_A16_split_2x"):
        assert f"{fig}.png" in names
    assert {"dynamics_1x.csv", "dynamics_2x.csv", "report.md", "metrics.json"} <= names
    report = (where / "report.md").read_text()
    assert "Peak joint torques" in report and "nan" not in report.lower()


def test_closed_form_agrees_with_pinocchio_along_the_runs(result):
    _, m = result
    for errors in m["pinocchio_max_rel_error"].values():
        assert max(errors.values()) <= 1e-9, errors


def test_speeds_and_thesis_numbers_are_reported(result):
    _, m = result
    assert m["peak_rate_rad_s"]["1x"] == pytest.approx(1.0, rel=1e-3)
    assert m["peak_rate_rad_s"]["2x"] == pytest.approx(2.0, rel=1e-3)
    assert m["thesis"]["peak_torque_Nmm"] == {"theta4": 6.5, "theta5": 2.3, "theta6": 0.45}
    for key in ("1x", "2x"):
        for j, ratio in m["ratio_to_thesis"][key].items():
            assert ratio == pytest.approx(m["peak_torque_Nmm"][key][j]
                                          / m["thesis"]["peak_torque_Nmm"][j])


def test_distal_peak_is_gravity_on_the_horizontal_distal_link(result):
    # θ4+θ5+θ6 passes π/2 on the way to 3 x amplitude, where G6 = m6 g (aD/2) at most
    _, m = result
    hand = load_hand()
    dist = hand.fingers["IV"].links[3]
    assert 3 * m["setup"]["amplitude_rad"] > np.pi / 2
    bound = dist.mass * hand.gravity * dist.com[0] * 1e3
    assert m["peak_torque_Nmm"]["1x"]["theta6"] == pytest.approx(bound, rel=0.03)


def test_doubling_the_speed_quadruples_the_dynamic_share(result):
    # inertia and centripetal torques scale with speed², gravity not at all (same path)
    _, m = result
    for j in exp.JOINTS:
        ratio = m["dynamic_share"]["2x"][j] / m["dynamic_share"]["1x"][j]
        assert 3.5 < ratio < 4.5, (j, ratio)
    assert m["peak_rate_for_5pct_share_rad_s"] < 2.0


def test_implied_lengths_reproduce_the_thesis_peaks(result):
    _, m = result
    for j, reached in m["implied_lengths_reached_Nmm"].items():
        assert reached == pytest.approx(m["thesis"]["peak_torque_Nmm"][j], rel=1e-4)
    assert m["max_tau4_over_amplitude_Nmm"]["tau4"] < 6.5


def test_csv_torques_are_the_closed_form(result):
    where, _ = result
    data = np.genfromtxt(where / "dynamics_2x.csv", delimiter=",", names=True)
    model = lg.finger_dynamics(load_hand(), "IV")
    k = len(data) // 3
    q = np.array([data[f"{j}_rad"][k] for j in exp.JOINTS])
    dq = np.array([data[f"{j}_rate_rad_s"][k] for j in exp.JOINTS])
    ddq = np.array([data[f"{j}_acc_rad_s2"][k] for j in exp.JOINTS])
    tau = np.array([data[f"tau_{j}_rigid_body_Nmm"][k] for j in exp.JOINTS])
    expected = (lg.inverse_dynamics(model, q, dq, ddq) - model.damping * dq) * 1e3
    np.testing.assert_allclose(tau, expected, rtol=1e-6)


def test_sigmoid_motion_rests_at_both_ends():
    amp = exp.amplitude(1.0, 1.1)
    t, motion = exp.sigmoid_motion(1.1, amp)
    assert t[-1] == pytest.approx(1.1 * (1 + 2 * exp.HOLD))
    np.testing.assert_allclose(motion.position[0], 0.0)
    np.testing.assert_allclose(motion.position[-1], amp)
    np.testing.assert_allclose(motion.rate[[0, -1]], 0.0)
    assert np.abs(motion.rate).max() == pytest.approx(1.0, rel=1e-4)
