"""The closed-form finger dynamics: derivation, generated code, structure and the spec's G terms."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import sympy as sp

from brahma.errors import ConfigError
from brahma.model import lagrange as lg
from brahma.model.lagrange_derivation import GENERATED, PARAM_NAMES, derive, generate_source
from brahma.model.params import FINGERS, load_hand


@pytest.fixture(scope="module")
def derivation():
    return derive()


@pytest.fixture(scope="module")
def hand():
    return load_hand()


def random_states(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return (rng.uniform(-1.5, 1.5, (n, 3)), rng.uniform(-5, 5, (n, 3)),
            rng.uniform(-50, 50, (n, 3)))


def test_generated_module_is_what_the_derivation_writes(derivation):
    assert GENERATED.read_text() == generate_source(derivation), (
        "brahma/model/lagrange_generated.py is stale: run "
        "python -m brahma.model.lagrange_derivation")


def test_equations_of_motion_follow_from_the_lagrangian(derivation):
    # d/dt dL/d(dq) - dL/dq (Eq. 3.1 with L = K - P, Eq. 3.2) equals D ddq + C dq + G (Eq. 3.3)
    assert sp.expand(derivation.lagrange_residual()) == sp.zeros(3, 1)


def test_kinetic_energy_matches_the_link_velocities(derivation):
    # K from the centre-of-mass velocities and link rates, independent of how D was built
    d = derivation
    qv, dqv = sp.Matrix(d.q), sp.Matrix(d.dq)
    masses = (d.p["m4"], d.p["m5"], d.p["m6"])
    izz = (d.p["Izz4"], d.p["Izz5"], d.p["Izz6"])
    k_direct = sum((masses[i] * ((d.com[i].jacobian(qv) * dqv).T * (d.com[i].jacobian(qv) * dqv))[0]
                    + izz[i] * sum(d.dq[: i + 1]) ** 2) / 2 for i in range(3))
    args = (*d.q, *d.dq, *(d.p[n] for n in PARAM_NAMES))
    f_direct = sp.lambdify(args, k_direct)
    f_d = sp.lambdify(args, d.K)
    rng = np.random.default_rng(1)
    for _ in range(20):
        x = rng.uniform(-2, 2, len(args))
        assert f_d(*x) == pytest.approx(f_direct(*x), rel=1e-12, abs=1e-12)


def test_gravity_matches_the_spec_for_its_assumptions(derivation):
    # spec §2 / Appendix A: COM at mid-length, gravity g along +x (the hanging finger)
    d = derivation
    g, aD = sp.symbols("g aD", positive=True)
    m4, m5, m6, aB, aC = (d.p[n] for n in ("m4", "m5", "m6", "aB", "aC"))
    t4, t5, t6 = d.q
    subs = {d.p["cx4"]: aB / 2, d.p["cx5"]: aC / 2, d.p["cx6"]: aD / 2, d.p["cy4"]: 0,
            d.p["cy5"]: 0, d.p["cy6"]: 0, d.p["gx"]: g, d.p["gy"]: 0}
    g6 = m6 * g * aD / 2 * sp.sin(t4 + t5 + t6)
    g5 = (m5 * g * aC / 2 * sp.sin(t4 + t5)
          + m6 * g * (aC * sp.sin(t4 + t5) + aD / 2 * sp.sin(t4 + t5 + t6)))
    g4 = (m4 * g * aB / 2 * sp.sin(t4) + m5 * g * (aB * sp.sin(t4) + aC / 2 * sp.sin(t4 + t5))
          + m6 * g * (aB * sp.sin(t4) + aC * sp.sin(t4 + t5) + aD / 2 * sp.sin(t4 + t5 + t6)))
    ours = derivation.G.subs(subs)
    for n, spec in enumerate((g4, g5, g6)):
        assert sp.expand(ours[n] - spec) == 0, f"G{n + 4}"


def test_mass_matrix_depends_only_on_relative_angles(derivation):
    # the spec: inertia terms in cos θ5, cos θ6, cos(θ5+θ6); nothing depends on θ4
    assert all(sp.diff(e, derivation.q[0]) == 0 for e in derivation.D)


def test_ddot_minus_2c_is_skew_symmetric(derivation):
    n = derivation.Ddot - 2 * derivation.C
    assert sp.expand(n + n.T) == sp.zeros(3, 3)


def test_ddot_minus_2c_is_skew_symmetric_numerically(hand):
    model = lg.finger_dynamics(hand, "IV")
    for q, dq, _ in zip(*random_states(200, 2), strict=True):
        n = lg.mass_matrix_dot(model, q, dq) - 2 * lg.coriolis_matrix(model, q, dq)
        assert np.abs(n + n.T).max() <= 1e-12 * np.abs(n).max()


def test_mass_matrix_dot_is_the_time_derivative(hand):
    model = lg.finger_dynamics(hand, "II")
    h = 1e-6
    for q, dq, _ in zip(*random_states(20, 3), strict=True):
        fd = (lg.mass_matrix(model, q + h * dq) - lg.mass_matrix(model, q - h * dq)) / (2 * h)
        np.testing.assert_allclose(lg.mass_matrix_dot(model, q, dq), fd, rtol=1e-6,
                                   atol=1e-9 * np.abs(fd).max())


def test_mass_matrix_is_symmetric_positive_definite(hand):
    for fid in FINGERS:
        model = lg.finger_dynamics(hand, fid)
        for q, _, _ in zip(*random_states(50, 4), strict=True):
            d = lg.mass_matrix(model, q)
            np.testing.assert_array_equal(d, d.T)
            assert np.linalg.eigvalsh(d)[0] > 0


def test_power_balance(hand):
    # dE/dt = θ̇'(τ − βθ̇): follows from the forward dynamics and the skew symmetry
    model = lg.finger_dynamics(hand, "V", theta3=0.2, posture="horizontal")
    rng = np.random.default_rng(5)
    for q, dq, _ in zip(*random_states(50, 6), strict=True):
        tau = rng.uniform(-0.01, 0.01, 3)
        ddq = lg.forward_dynamics(model, q, dq, tau)
        de_dt = (dq @ lg.mass_matrix(model, q) @ ddq
                 + dq @ lg.mass_matrix_dot(model, q, dq) @ dq / 2
                 + lg.gravity_torque(model, q) @ dq)
        power = dq @ (tau - model.damping * dq)
        assert de_dt == pytest.approx(power, rel=1e-9, abs=1e-12 * np.abs(tau).max())


def test_inverse_and_forward_dynamics_agree(hand):
    model = lg.finger_dynamics(hand, "III")
    for q, dq, ddq in zip(*random_states(50, 7), strict=True):
        tau = lg.inverse_dynamics(model, q, dq, ddq)
        np.testing.assert_allclose(lg.forward_dynamics(model, q, dq, tau), ddq, rtol=1e-9,
                                   atol=1e-9)


def test_torque_split_sums_to_the_inverse_dynamics(hand):
    model = lg.finger_dynamics(hand, "IV")
    q, dq, ddq = random_states(30, 8)
    split = lg.torque_split(model, q, dq, ddq)
    assert split.total.shape == (30, 3)
    for k in range(30):
        np.testing.assert_allclose(split.total[k], lg.inverse_dynamics(model, q[k], dq[k], ddq[k]),
                                   rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(split.coriolis[k],
                                   lg.coriolis_matrix(model, q[k], dq[k]) @ dq[k], rtol=1e-12,
                                   atol=1e-15)
    one = lg.torque_split(model, q[0], dq[0], ddq[0])
    np.testing.assert_array_equal(one.inertia, split.inertia[0])
    np.testing.assert_array_equal(one.friction, model.damping * dq[0])


def test_hanging_finger_rests_at_zero_and_theta3_tilts_gravity(hand):
    # vertical hand: gravity along +x0 lies in the flexion plane of I..IV scaled by cos(θ3+ϕm)
    q = np.array([0.4, 0.3, 0.2])
    for fid in ("I", "II", "III", "IV"):
        f = hand.fingers[fid]
        model = lg.finger_dynamics(hand, fid)
        np.testing.assert_allclose(lg.gravity_torque(model, np.zeros(3)), 0.0, atol=1e-15)
        tilted = lg.finger_dynamics(hand, fid, theta3=0.3)
        ratio = np.cos(0.3 + f.phi_m) / np.cos(f.phi_m)
        np.testing.assert_allclose(lg.gravity_torque(tilted, q),
                                   ratio * lg.gravity_torque(model, q), rtol=1e-12)
    # the thumb's ϕp turns part of gravity along y3': θ = 0 is no longer a rest
    thumb = lg.finger_dynamics(hand, "V")
    assert np.abs(lg.gravity_torque(thumb, np.zeros(3))).min() > 1e-5


def test_gravity_scales_with_the_posture_vector(hand):
    model = lg.finger_dynamics(hand, "IV", posture="horizontal")
    assert np.linalg.norm(model.gravity_frame3) == pytest.approx(hand.gravity)
    assert model.gravity_frame3[1] == pytest.approx(-hand.gravity)  # -y0 = -y3 for Rot_y


def test_inertia_uses_the_parameter_file_com_and_izz(hand):
    model = lg.finger_dynamics(hand, "IV")
    f = hand.fingers["IV"]
    dist = f.links[3]
    d = lg.mass_matrix(model, np.zeros(3))
    assert d[2, 2] == pytest.approx(dist.inertia[2, 2] + dist.mass * dist.com[:2] @ dist.com[:2])
    moved = dataclasses.replace(dist, com=np.array([0.004, 0.001, 0.0]))
    links = (*f.links[:3], moved)
    hand2 = dataclasses.replace(hand, fingers={**hand.fingers,
                                               "IV": dataclasses.replace(f, links=links)})
    d2 = lg.mass_matrix(lg.finger_dynamics(hand2, "IV"), np.zeros(3))
    assert d2[2, 2] == pytest.approx(dist.inertia[2, 2] + dist.mass * (0.004**2 + 0.001**2))


def test_bad_input_is_rejected(hand):
    with pytest.raises(ConfigError, match="finger"):
        lg.finger_dynamics(hand, "VI")
    with pytest.raises(ConfigError, match="posture"):
        lg.finger_dynamics(hand, "IV", posture="sideways")
    with pytest.raises(ConfigError, match="theta3"):
        lg.finger_dynamics(hand, "IV", theta3=float("nan"))
    model = lg.finger_dynamics(hand, "IV")
    with pytest.raises(ValueError, match="shape"):
        lg.mass_matrix(model, np.zeros(4))
    with pytest.raises(ValueError, match="shapes"):
        lg.torque_split(model, np.zeros((2, 3)), np.zeros((3, 3)), np.zeros((2, 3)))
