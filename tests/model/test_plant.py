"""The plant: f(x, u) against an independent assembly of Eq. 3.4-3.11 with Pinocchio's CRBA and
RNEA, its analytic Jacobian, operating points, ports, options and the physical limits."""

import dataclasses

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

from brahma.errors import ConfigError
from brahma.model import actuators as act
from brahma.model import plant as pl
from brahma.model import plant_implicit as pli
from brahma.model.multibody import build_model
from brahma.model.params import load_hand

CONFIGS = [(c, a) for c in pl.COUPLINGS for a in pl.ARMATURES]


@pytest.fixture(scope="module")
def hand():
    return load_hand()


def _random_state(p: pl.PlantModel, rng) -> tuple[np.ndarray, np.ndarray]:
    x = rng.uniform(-1, 1, p.n_states)
    x[p.layout.q] *= 0.8
    return x, rng.uniform(-8, 8, p.n_inputs)


def _reference_derivative(hand, p: pl.PlantModel, x, u) -> np.ndarray:
    """Eq. 3.4-3.11 assembled directly: the joint dynamics from CRBA/RNEA on a model without
    armature, the drive from the `actuators` functions."""
    d = act.Drive.from_actuator(hand.actuator)
    L = p.layout
    m = build_model(hand, p.fingers, p.posture)
    data = m.createData()
    q, v = x[L.q], x[L.v]
    M = pin.crba(m, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    nle = pin.rnea(m, data, q, v, np.zeros(m.nv))
    beta = np.array([j.damping for f in p.fingers for j in hand.fingers[f].joints])
    ua = act.saturate(u, d)
    xd = np.zeros(L.n)
    xd[L.q] = v
    if p.coupling == "rigid":
        wm = d.ratio * v
    else:
        wm = x[L.omega_m]
        xd[L.theta_m] = wm
    if p.armature == "full":
        i = x[L.current]
        xd[L.current] = act.armature_current_rate(d, ua, i, wm)
        tau_m = act.motor_torque(d, i)
    else:
        tau_m = act.reduced_motor_torque(d, ua, wm)
    if p.coupling == "rigid":
        # unknowns a (joint accel) and tau_c: M a + nle + beta v = tau_c and Eq. 3.4 with
        # theta_m'' = eta a: Dm eta a = tau_m - Bm eta v - tau_c/(eta eps)
        n = len(q)
        K = np.block([[M, -np.eye(n)],
                      [d.inertia * d.ratio * np.eye(n), np.eye(n) / d.transmission]])
        rhs = np.concatenate([-nle - beta * v, tau_m - d.viscous_friction * wm])
        xd[L.v] = np.linalg.solve(K, rhs)[:n]
    else:
        tau_c = act.coupling_torque(d, x[L.theta_m], wm, q, v)
        xd[L.v] = np.linalg.solve(M, tau_c - beta * v - nle)
        xd[L.omega_m] = act.motor_acceleration(d, tau_m, wm, tau_c)
    return xd


@pytest.mark.parametrize(("coupling", "armature"), CONFIGS)
@pytest.mark.parametrize("fingers", ["IV", "thesis"])
def test_derivatives_match_the_drive_equations(hand, coupling, armature, fingers):
    p = pl.build_plant(hand, fingers, coupling=coupling, armature=armature)
    data = p.create_data()
    rng = np.random.default_rng(1)
    for _ in range(5):
        x, u = _random_state(p, rng)
        np.testing.assert_allclose(pl.derivatives(p, data, x, u),
                                   _reference_derivative(hand, p, x, u), rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize(("coupling", "armature"), CONFIGS)
def test_analytic_jacobian_matches_central_differences(hand, coupling, armature):
    p = pl.build_plant(hand, ("II", "V"), coupling=coupling, armature=armature,
                       posture="horizontal")
    data = p.create_data()
    x, u = _random_state(p, np.random.default_rng(2))
    A, B = pl.jacobians(p, data, x, u)
    f = lambda xx, uu: pl.derivatives(p, data, xx, uu)  # noqa: E731
    for M, z, col in ((A, x, lambda d: (x + d, u)), (B, u, lambda d: (x, u + d))):
        for i in range(len(z)):
            e = np.zeros(len(z))
            e[i] = 1e-6 * (1 + abs(z[i]))
            fd = (f(*col(e)) - f(*col(-e))) / (2 * e[i])
            np.testing.assert_allclose(M[:, i], fd, rtol=1e-5, atol=1e-6 * np.abs(M).max())


def test_saturated_input_acts_as_the_limit(hand):
    p = pl.build_plant(hand, "III", armature="full")
    data = p.create_data()
    x = pl.rest_state(p)
    u = np.array([25.0, -12.0, 3.0, 10.0])
    np.testing.assert_array_equal(pl.derivatives(p, data, x, u),
                                  pl.derivatives(p, data, x, np.array([10.0, -10, 3, 10])))
    B = pl.jacobians(p, data, x, u)[1]
    assert np.all(B[:, :2] == 0) and np.any(B[:, 2] != 0)
    free = pl.build_plant(hand, "III", armature="full", saturate=False)
    assert not np.array_equal(pl.derivatives(free, free.create_data(), x, u),
                              pl.derivatives(p, data, x, u))


@pytest.mark.parametrize(("coupling", "armature"), CONFIGS)
@pytest.mark.parametrize("posture", ["vertical", "horizontal"])
def test_equilibrium_holds_gravity(hand, coupling, armature, posture):
    p = pl.build_plant(hand, "thesis", coupling=coupling, armature=armature, posture=posture)
    data = p.create_data()
    q0 = np.linspace(-0.2, 0.6, p.n_inputs)
    x0, u0 = pl.equilibrium(p, data, q0)
    np.testing.assert_allclose(x0[p.layout.q], q0)
    np.testing.assert_allclose(pl.derivatives(p, data, x0, u0), 0, atol=1e-9)
    g = pin.computeGeneralizedGravity(p.pin_model, data.pin_data, q0)
    d = p.drive
    # the holding voltage: Va = Ra tau_m / Km with tau_m = G/(eta eps) (Eq. 3.7, 3.11)
    np.testing.assert_allclose(u0, g / d.transmission * d.resistance / d.torque_constant,
                               rtol=1e-9, atol=1e-12)
    if coupling == "flexible":  # the coupling is wound up by G/Kc
        np.testing.assert_allclose(x0[p.layout.theta_m] / d.ratio - q0,
                                   g / d.coupling_stiffness, rtol=1e-9, atol=1e-15)


def test_equilibrium_beyond_the_voltage_limit_is_refused(hand):
    weak = dataclasses.replace(hand.actuator, motor=dataclasses.replace(
        hand.actuator.motor, torque_constant=1e-5, back_emf_constant=1e-5))
    p = pl.build_plant(dataclasses.replace(hand, actuator=weak), "V", posture="horizontal")
    with pytest.raises(ConfigError, match="beyond the ±10 V limit"):
        pl.equilibrium(p, p.create_data())


def test_vertical_rest_at_zero_needs_no_voltage_only_for_the_straight_middle_finger(hand):
    """Finger III has phi_m = 0, so hanging straight is its rest; the splayed fingers and the
    rotated thumb need a holding voltage at q = 0."""
    p = pl.build_plant(hand, "all", coupling="flexible", armature="full")
    _, u0 = pl.equilibrium(p, p.create_data())
    middle = [i for i, j in enumerate(p.joint_names) if j.startswith("III_")]
    others = [i for i, j in enumerate(p.joint_names) if not j.startswith("III_")]
    assert np.abs(u0[middle]).max() < 1e-12
    assert np.abs(u0[others]).max() > 1e-3


def test_state_layout_names_and_ports(hand):
    p = pl.build_plant(hand, "III", coupling="flexible", armature="full")
    assert p.n_states == 20 and p.layout.n_positions == 8
    assert p.state_names[:2] == ("III_theta3.angle", "III_theta4.angle")
    assert p.state_names[4] == "III_theta3.motor_angle"
    assert p.state_names[8] == "III_theta3.rate"
    assert p.state_names[16] == "III_theta3.current"
    assert p.input_port.name == "voltage" and p.input_port.size == 4
    assert set(p.output_ports) == {"joint_angle", "joint_rate", "motor_angle", "motor_rate",
                                   "armature_current", "encoder_counts"}
    np.testing.assert_array_equal(p.motor_index, np.r_[4:8, 12:16, 16:20])


def test_outputs(hand):
    rigid = pl.build_plant(hand, "III")
    x = pl.rest_state(rigid, [0.1, -0.2, 0.3, 0.0])
    x[rigid.layout.v] = [1.0, 2.0, 0.0, -1.0]
    np.testing.assert_allclose(pl.output(rigid, "motor_angle", x), 19 * x[rigid.layout.q])
    np.testing.assert_allclose(pl.output(rigid, "motor_rate", x), 19 * x[rigid.layout.v])
    counts = pl.output(rigid, "encoder_counts", x)
    assert counts.dtype == np.int64
    np.testing.assert_array_equal(counts, np.floor(19 * x[:4] * 2000 / (2 * np.pi)))
    u = np.array([1.0, 2.0, 3.0, 20.0])
    cur = pl.output(rigid, "armature_current", x, u)
    d = rigid.drive
    np.testing.assert_allclose(cur, (np.minimum(u, 10) - d.back_emf_constant * 19 * x[4:8])
                               / d.resistance)
    with pytest.raises(ConfigError, match="needs the input"):
        pl.output(rigid, "armature_current", x)
    with pytest.raises(ConfigError, match="unknown output port"):
        pl.output(rigid, "torque", x)
    flex = pl.build_plant(hand, "III", coupling="flexible", armature="full")
    xf = pl.rest_state(flex, 0.2)
    np.testing.assert_allclose(pl.output(flex, "motor_angle", xf), 19 * 0.2)
    xf[flex.layout.current] = 0.5
    np.testing.assert_allclose(pl.output(flex, "armature_current", xf), 0.5)


def test_bad_options_are_named(hand):
    with pytest.raises(ConfigError, match="coupling"):
        pl.build_plant(hand, "III", coupling="soft")
    with pytest.raises(ConfigError, match="armature"):
        pl.build_plant(hand, "III", armature="none")
    with pytest.raises(ConfigError, match="fingers"):
        pl.build_plant(hand, "VI")
    with pytest.raises(ConfigError, match="posture"):
        pl.build_plant(hand, "III", posture="sideways")
    with pytest.raises(ConfigError, match="joints"):
        pl.build_plant(hand, "III", joints=["IV_theta4"])
    with pytest.raises(ConfigError, match="q0"):
        pl.rest_state(pl.build_plant(hand, "III"), [0.1, 0.2])


def test_finger_selections(hand):
    assert pl.resolve_fingers(None) == ("I", "II", "III", "IV", "V")
    assert pl.resolve_fingers("all") == ("I", "II", "III", "IV", "V")
    assert pl.resolve_fingers("thesis") == ("III", "IV", "V")
    assert pl.resolve_fingers("V,III") == ("III", "V")
    p = pl.build_plant(hand, "thesis")
    assert p.n_states == 24 and p.n_inputs == 12
    assert p.joint_names[0] == "III_theta3" and p.joint_names[-1] == "V_theta6"


def test_locked_joints_keep_the_free_joint_inertia(hand):
    full = pl.build_plant(hand, "III")
    one = pl.build_plant(hand, "III", joints=["III_theta4"])
    assert one.joint_names == ("III_theta4",) and one.n_states == 2
    M = pin.crba(full.pin_model, full.pin_model.createData(), np.zeros(4))
    M1 = pin.crba(one.pin_model, one.pin_model.createData(), np.zeros(1))
    assert M1[0, 0] == pytest.approx(M[1, 1], rel=1e-12)


def _simulate(p, x0, u, t):
    s = pl.PlantSystem(p)
    sol = solve_ivp(lambda _, y: s.derivatives(0, y, u), (0, t), x0, method="BDF",
                    rtol=1e-9, atol=1e-11, jac=lambda _, y: s.jacobians(0, y, u)[0])
    return sol.y[:, -1]


def test_full_armature_response_is_the_reduced_one_after_the_electrical_transient(hand):
    """L/Ra ~ 0.1 ms is far faster than the mechanics (§3.1.1): 0.2 s of a voltage step gives
    nearly the same joint motion with either armature model, but not exactly the same."""
    u = np.array([2.0, -1.0, 1.5, 0.5])
    red, full = (pl.build_plant(hand, "III", armature=a) for a in ("reduced", "full"))
    qr = _simulate(red, pl.rest_state(red), u, 0.2)[red.layout.q]
    qf = _simulate(full, pl.rest_state(full), u, 0.2)[full.layout.q]
    diff = np.abs(qr - qf).max()
    assert 1e-7 < diff < 1e-3 * np.abs(qr).max()


def test_stiff_flexible_coupling_approaches_the_rigid_one(hand):
    """Kc -> infinity is the rigid coupling (Eq. 3.6): a stiff, well-damped coupling follows it."""
    stiff = dataclasses.replace(hand.actuator, coupling=dataclasses.replace(
        hand.actuator.coupling, stiffness=200.0, damping=0.2))
    h2 = dataclasses.replace(hand, actuator=stiff)
    u = np.array([2.0, -1.0, 1.5, 0.5])
    rig, flex = pl.build_plant(h2, "III"), pl.build_plant(h2, "III", coupling="flexible")
    qr = _simulate(rig, pl.rest_state(rig), u, 0.2)[rig.layout.q]
    qf = _simulate(flex, pl.rest_state(flex), u, 0.2)[flex.layout.q]
    assert np.abs(qr - qf).max() < 0.01 * np.abs(qr).max()
    soft = pl.build_plant(hand, "III", coupling="flexible")  # the default coupling is softer
    qs = _simulate(soft, pl.rest_state(soft), u, 0.2)[soft.layout.q]
    assert np.abs(qr - qs).max() > np.abs(qr - qf).max()


def test_implicit_derivatives_solve_the_implicit_joint_step(hand):
    """The accelerations a of `implicit_derivatives` satisfy the backward step: with
    v+ = v + h a, q+ = q + h v+, the joint equation holds with the linear terms at (q+, v+)."""
    p = pl.build_plant(hand, "IV", coupling="flexible", armature="full")
    data = p.create_data()
    x, u = _random_state(p, np.random.default_rng(3))
    h = 2e-3
    a = pli.implicit_derivatives(p, data, x, u, h)[p.layout.v]
    D, K = pli.joint_linear_terms(p)
    L = p.layout
    q, v = x[L.q], x[L.v]
    vp = v + h * a
    qp = q + h * vp
    tau = p.W[L.n:] @ np.concatenate([x, u])  # at x, including -D v - K q
    tau_implicit = tau + D * v + K * q - D * vp - K * qp
    M = pin.crba(p.pin_model, data.pin_data, q)
    M = np.triu(M) + np.triu(M, 1).T
    nle = pin.rnea(p.pin_model, data.pin_data, q, v, np.zeros(4))
    np.testing.assert_allclose(M @ a + nle, tau_implicit, rtol=1e-9, atol=1e-12)
    # and for h -> 0 they are the ordinary derivatives
    np.testing.assert_allclose(pli.implicit_derivatives(p, data, x, u, 1e-12),
                               pl.derivatives(p, data, x, u), rtol=1e-6)


@pytest.mark.parametrize(("coupling", "armature"), CONFIGS)
@pytest.mark.parametrize("theta", [1.0, 0.5])
def test_linearly_implicit_derivatives_solve_their_equations(hand, coupling, armature, theta):
    """d = F (x + K d) + G u + [0; a] with M(q) a + b(q, v) = tau(x + K d, u), K = theta h
    (h for the armature current)."""
    p = pl.build_plant(hand, ("IV", "V"), coupling=coupling, armature=armature)
    data = p.create_data()
    x, u = _random_state(p, np.random.default_rng(4))
    h = 4e-3
    d = pli.linearly_implicit_derivatives(p, data, x, u, h, theta)
    L = p.layout
    k = np.full(L.n, theta * h)
    if L.current is not None:
        k[L.current] = h
    xk = x + k * d
    xu = np.concatenate([xk, pl.applied_input(p, u)])
    r = p.W @ xu
    a = d[L.v]
    others = np.setdiff1d(np.arange(L.n), np.arange(L.v.start, L.v.stop))
    np.testing.assert_allclose(d[others], r[: L.n][others], rtol=1e-9, atol=1e-9)
    q, v = x[L.q], x[L.v]
    M = pin.crba(p.pin_model, data.pin_data, q)
    M = np.triu(M) + np.triu(M, 1).T
    nle = pin.rnea(p.pin_model, data.pin_data, q, v, np.zeros(p.n_inputs))
    np.testing.assert_allclose(M @ a + nle, r[L.n:], rtol=1e-8, atol=1e-10)
