"""Linearization: analytic vs finite differences, the §4 model, ranks, Table 3.1, the CLI."""

import numpy as np
import pytest

from brahma.control.linear_model import load_linear_model, make_linear_model
from brahma.control.linearize import (
    THESIS_TABLE_3_1,
    linearize,
    rank_report,
    table_3_1,
    table_3_1_analysis,
)
from brahma.errors import ConfigError
from brahma.host.cli import main
from brahma.model import plant as pl
from brahma.model.params import load_hand


@pytest.fixture(scope="module")
def hand():
    return load_hand()


@pytest.fixture(scope="module")
def thesis_model(hand):
    return linearize(pl.build_plant(hand, "III,IV,V"))


@pytest.mark.parametrize(("coupling", "armature", "posture"),
                         [("rigid", "reduced", "vertical"), ("flexible", "full", "horizontal")])
def test_analytic_matches_finite_differences(hand, coupling, armature, posture):
    p = pl.build_plant(hand, ("IV", "V"), coupling=coupling, armature=armature, posture=posture)
    q0 = np.linspace(-0.3, 0.8, p.n_inputs)
    a = linearize(p, q0).model
    f = linearize(p, q0, method="finite_difference").model
    np.testing.assert_allclose(a.A, f.A, rtol=1e-6, atol=1e-7 * np.abs(a.A).max())
    np.testing.assert_allclose(a.B, f.B, rtol=1e-6, atol=1e-7 * np.abs(a.B).max())


def test_thesis_three_finger_model_has_the_shape_of_section_4(thesis_model):
    m = thesis_model.model
    assert (m.n, m.m, m.p) == (24, 12, 24)
    assert m.state_names[0] == "III_theta3.angle" and m.state_names[12] == "III_theta3.rate"
    assert m.output_names == m.state_names  # angles then rates
    assert m.input_names[-1] == "V_theta6.voltage"
    np.testing.assert_array_equal(m.C, np.eye(24))
    np.testing.assert_array_equal(m.D, 0)
    np.testing.assert_array_equal(m.E, np.eye(24)[:12])
    assert np.all(np.linalg.eigvals(m.A).real < 0)  # hanging at rest: stable


def test_operating_point_holds_gravity(hand):
    p = pl.build_plant(hand, "III", posture="horizontal")
    lin = linearize(p, 0.0)
    assert np.all(lin.x0 == 0)
    assert lin.u0[1] != 0  # theta4 holds the straight finger up
    data = p.create_data()
    np.testing.assert_allclose(pl.derivatives(p, data, lin.x0, lin.u0), 0, atol=1e-12)


def test_rank_report_finds_the_model_controllable_and_observable(thesis_model):
    r = rank_report(thesis_model.model)
    for key in ("controllability", "observability"):
        assert r[key]["pbh_full_rank"]
        assert r[key]["scaled_rank_rtol"] == 24
        assert r[key]["rank_numpy_default"] < 24  # the unscaled Kalman matrix is hopeless


def test_rank_report_detects_an_uncontrollable_and_unobservable_mode(thesis_model):
    m = thesis_model.model
    A = np.zeros((25, 25))
    A[:24, :24] = m.A
    A[24, 24] = -3.0  # a mode no input reaches and no output sees
    B = np.vstack([m.B, np.zeros((1, 12))])
    C = np.hstack([m.C, np.zeros((24, 1))])
    r = rank_report(make_linear_model(A, B, C))
    for key in ("controllability", "observability"):
        assert not r[key]["pbh_full_rank"]
        assert r[key]["scaled_rank_rtol"] < 25


def test_table_3_1_roots_are_the_second_order_model(hand):
    t = table_3_1(hand)
    assert t["thesis_table_3_1"] == THESIS_TABLE_3_1
    an = table_3_1_analysis(hand)
    f = hand.fingers["III"]
    m4, m5, m6 = (link.mass for link in f.links[1:])
    aB, aC, aD = f.lengths
    # gravity stiffness of theta4 hanging straight (dG4/dtheta4 at 0, Appendix A), CM at mid-link
    K = hand.gravity * (m4 * aB / 2 + m5 * (aB + aC / 2) + m6 * (aB + aC + aD / 2))
    slow, fast = t["table_3_1"]["vertical"]
    D = an["vertical"]["inertia_joint"]
    B = an["vertical"]["damping_joint"]
    assert slow * fast == pytest.approx(K / D, rel=1e-9)
    assert slow + fast == pytest.approx(-B / D, rel=1e-9)
    assert slow == pytest.approx(-K / B, rel=0.01) and fast == pytest.approx(-B / D, rel=0.01)
    h_slow, h_fast = t["table_3_1"]["horizontal"]
    assert abs(h_slow) < 1e-9  # straight and horizontal: no gravity stiffness
    assert h_fast == pytest.approx(-B / D, rel=1e-9)
    # the electrical damping (back-EMF) dominates B, as §3.1.1 says
    assert an["vertical"]["electrical_damping_joint"] > 0.9 * B


def test_table_3_1_analysis_inverts_the_thesis_roots(hand):
    an = table_3_1_analysis(hand)["vertical"]
    r1, r2 = THESIS_TABLE_3_1["vertical"]
    D, B = an["thesis_inertia_for_our_damping"], an["damping_joint"]
    K = an["thesis_gravity_stiffness_for_our_damping"]
    np.testing.assert_allclose(sorted(np.roots([D, B, K]).real), [r2, r1], rtol=1e-9)


def test_bad_method_is_named(hand):
    with pytest.raises(ConfigError, match="method"):
        linearize(pl.build_plant(hand, "III"), method="symbolic")


def test_cli_writes_a_model_file(tmp_path, capsys):
    out = tmp_path / "model.npz"
    assert main(["linearize", "--fingers", "III,IV,V", "--out", str(out)]) == 0
    m = load_linear_model(out)
    assert (m.n, m.m, m.p) == (24, 12, 24)
    with np.load(out) as z:
        assert {"x0", "u0", "q0", "E"} <= set(z.files)
        assert z["state_names"].dtype.kind == "U"
    assert "controllability: PBH full rank" in capsys.readouterr().out


def test_cli_options(tmp_path, capsys):
    out = tmp_path / "m"
    assert main(["linearize", "--fingers", "IV", "--coupling", "flexible", "--armature", "full",
                 "--posture", "horizontal", "--q0", "0,0.2,0.3,0.1", "--out", str(out)]) == 0
    m = load_linear_model(tmp_path / "m.npz")
    assert m.n == 20 and m.p == 8
    with np.load(tmp_path / "m.npz") as z:
        np.testing.assert_allclose(z["q0"], [0, 0.2, 0.3, 0.1])


@pytest.mark.parametrize(("args", "message"), [
    (["--fingers", "III,VI"], "fingers"),
    (["--coupling", "soft"], "coupling"),
    (["--armature", "ideal"], "armature"),
    (["--posture", "upside_down"], "posture"),
    (["--q0", "0.1,0.2"], "--q0: expected 1 or 12 values"),
    (["--q0", "abc"], "--q0"),
])
def test_cli_errors_are_named(tmp_path, capsys, args, message):
    assert main(["linearize", *args, "--out", str(tmp_path / "x.npz")]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
