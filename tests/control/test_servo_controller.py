"""The servo controller: ports, continuous and discrete forms, saturation, anti-windup, gains."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from brahma.control.augmented import augment
from brahma.control.eigenstructure import assign_eigenstructure
from brahma.control.eigsets import parse_eigenvalues
from brahma.control.servo import ServoController
from brahma.errors import ConfigError


@pytest.fixture(scope="module")
def hand():
    """Decoupled thesis-shaped hand (24 states, 12 inputs) and its nominal gain."""
    rng = np.random.default_rng(7)
    j = 12
    k, d, b = rng.uniform(0.5, 10, j), rng.uniform(80, 100, j), rng.uniform(300, 600, j)
    A = np.block([[np.zeros((j, j)), np.eye(j)], [-np.diag(k), -np.diag(d)]])
    B = np.vstack([np.zeros((j, j)), np.diag(b)])
    E = np.hstack([np.eye(j), np.zeros((j, j))])
    aug = augment(A, B, E)
    K = assign_eigenstructure(aug.A, aug.B, parse_eigenvalues("nominal")).K
    return A, B, E, K


def zoh(A, B, Ts):
    n, m = B.shape
    M = expm(np.block([[A, B], [np.zeros((m, n + m))]]) * Ts)
    return M[:n, :n], M[:n, n:]


def simulate_discrete(ctrl, A, B, r, steps):
    Ad, Bd = zoh(A, B, ctrl.Ts)
    state = ctrl.create_state()
    x = np.zeros(A.shape[0])
    us, xs = [], []
    for _ in range(steps):
        u = ctrl.step(state, x, r)
        us.append(u.copy())
        xs.append(x.copy())
        x = Ad @ x + Bd @ u
    return np.array(xs), np.array(us), state


def test_ports_and_state_sizes(hand):
    _, _, E, K = hand
    c = ServoController(K, E)
    assert dict(c.input_ports) == {"x": 24, "theta_ref": 12}
    assert dict(c.output_ports) == {"u": 12}
    assert dict(c.state_sizes) == {"z": 12}


def test_continuous_form_is_eq_4_4_and_4_6():
    K = np.array([[1.0, 2.0, 3.0]])
    E = np.array([[1.0, 0.5]])
    c = ServoController(K, E, u_max=100.0)
    x, z, r = np.array([0.2, -0.4]), np.array([0.7]), np.array([1.5])
    assert c.derivative(x, r, z) == pytest.approx([1.5 - (0.2 - 0.2)])
    assert c.output(x, z) == pytest.approx([0.2 - 0.8 + 2.1])
    c_sat = ServoController(K, E, u_max=1.0)
    assert c_sat.output(x, z * 10) == pytest.approx([1.0])
    assert c_sat.output(x, -z * 10) == pytest.approx([-1.0])


def test_continuous_closed_loop_tracks_with_zero_error(hand):
    """Integral action: w = E x → θ_ref. Small steps keep |u| < 10 V, so the response equals
    the linear closed loop."""
    A, B, E, K = hand
    c = ServoController(K, E)
    r = np.linspace(0.001, 0.012, 12)

    def rhs(_t, s):
        x, z = s[:24], s[24:]
        return np.concatenate([A @ x + B @ c.output(x, z), c.derivative(x, r, z)])

    sol = solve_ivp(rhs, (0, 1.0), np.zeros(36), method="LSODA", rtol=1e-9, atol=1e-12)
    assert np.allclose(E @ sol.y[:24, -1], r, rtol=1e-5, atol=1e-9)


@pytest.mark.parametrize("Ts", [0.004, 0.005])
@pytest.mark.parametrize("integrator", ["forward_euler", "trapezoidal"])
def test_discrete_closed_loop_at_thesis_rates(hand, Ts, integrator):
    A, B, E, K = hand
    c = ServoController(K, E, Ts=Ts, integrator=integrator)
    r = np.linspace(0.001, 0.012, 12)
    xs, us, _ = simulate_discrete(c, A, B, r, int(1.5 / Ts))
    assert np.max(np.abs(us)) < 10.0
    assert np.allclose(E @ xs[-1], r, rtol=1e-4, atol=1e-9)


def test_forward_euler_step_by_hand():
    K = np.array([[2.0, -1.0, 4.0]])
    E = np.array([[1.0, 0.0]])
    c = ServoController(K, E, Ts=0.01, u_max=50.0)
    s = c.create_state()
    u0 = c.step(s, np.array([0.1, 0.2]), np.array([1.0]))
    assert u0 is s.u  # the output buffer, no new array
    assert u0 == pytest.approx([2 * 0.1 - 0.2 + 4 * 0.0])  # z_0 = 0
    assert s.z == pytest.approx([0.01 * (1.0 - 0.1)])  # z_1 = z_0 + Ts e_0
    u1 = c.step(s, np.array([0.3, 0.0]), np.array([1.0]))
    assert u1 == pytest.approx([0.6 + 4 * 0.009])
    assert s.z == pytest.approx([0.009 + 0.01 * 0.7])


def test_trapezoidal_step_by_hand():
    K = np.array([[2.0, -1.0, 4.0]])
    E = np.array([[1.0, 0.0]])
    c = ServoController(K, E, Ts=0.01, u_max=50.0, integrator="trapezoidal")
    s = c.create_state()
    u0 = c.step(s, np.array([0.1, 0.2]), np.array([1.0]))
    z0 = 0.01 * (0.9 + 0.0) / 2  # e_{-1} = 0 after reset
    assert u0 == pytest.approx([0.2 - 0.2 + 4 * z0])
    u1 = c.step(s, np.array([0.3, 0.0]), np.array([1.0]))
    z1 = z0 + 0.01 * (0.7 + 0.9) / 2
    assert u1 == pytest.approx([0.6 + 4 * z1])
    c.reset(s)
    assert np.all(s.z == 0) and np.all(s.e_prev == 0)


def test_set_gains_validates_and_keeps_state(hand):
    _, _, E, K = hand
    c = ServoController(K, E, Ts=0.004)
    s = c.create_state()
    x, r = np.full(24, 0.01), np.full(12, 0.1)
    for _ in range(5):
        c.step(s, x, r)
    z = s.z.copy()
    old = c.gains
    with pytest.raises(ConfigError, match="shape"):
        c.set_gains(K[:, :-1])
    with pytest.raises(ConfigError, match="non-finite"):
        bad = K.copy()
        bad[0, 0] = np.nan
        c.set_gains(bad)
    assert c.gains is old  # a rejected K leaves the old gains in place
    c.set_gains(2 * K)
    assert np.array_equal(s.z, z)
    u = c.step(s, x, r).copy()
    assert u == pytest.approx(np.clip(2 * K @ np.concatenate([x, z]), -10, 10))
    with pytest.raises(ValueError):
        c.gains.K[0, 0] = 1.0  # read-only: the live gains cannot be edited in place


def test_bumpless_gain_switch_keeps_the_command_continuous(hand):
    """At the same x, the first output after a bumpless switch equals the command the old
    gains would have given (and the default switch jumps)."""
    _, _, E, K = hand
    x, r = np.full(24, 0.01), np.full(12, 0.1)
    rng = np.random.default_rng(3)
    K_new = K * rng.uniform(0.5, 2.0, K.shape)  # a different K1 and K2
    outputs = {}
    for bumpless in (False, True):
        c = ServoController(K, E, Ts=0.004, u_max=np.inf)
        s = c.create_state()
        for _ in range(5):
            c.step(s, x, r)
        old = K @ np.concatenate([x, s.z])  # what the next step would output with K
        if bumpless:
            c.set_gains(K_new, bumpless=True, state=s, x=x)
        else:
            c.set_gains(K_new)
        outputs[bumpless] = (old, c.step(s, x, r).copy())
    old, u = outputs[True]
    np.testing.assert_allclose(u, old, rtol=1e-9, atol=1e-12)
    old, jumped = outputs[False]
    assert np.max(np.abs(jumped - old)) > 1e-2  # the kept integrators times the new K2


def test_bumpless_switch_to_a_singular_k2_matches_in_least_squares(hand):
    _, _, E, K = hand
    c = ServoController(K, E, Ts=0.004, u_max=np.inf)
    s = c.create_state()
    x, r = np.full(24, 0.02), np.full(12, 0.2)
    for _ in range(5):
        c.step(s, x, r)
    z_old = s.z.copy()
    v_old = K @ np.concatenate([x, z_old])
    K_new = K.copy()
    K_new[0, 24:] = 0.0  # joint 0 gets no integral action: its command cannot be kept
    c.set_gains(K_new, bumpless=True, state=s, x=x)
    v_new = c.gains.K1 @ x + c.gains.K2 @ s.z
    np.testing.assert_allclose(v_new[1:], v_old[1:], rtol=1e-9, atol=1e-12)
    assert v_new[0] == pytest.approx(K_new[0, :24] @ x)
    # least squares: no other z does better
    best = np.linalg.lstsq(c.gains.K2, v_old - c.gains.K1 @ x, rcond=None)[0]
    np.testing.assert_allclose(s.z, best, rtol=1e-9, atol=1e-12)


def test_bumpless_switch_needs_the_state_and_x(hand):
    _, _, E, K = hand
    c = ServoController(K, E, Ts=0.004)
    s = c.create_state()
    s.z[:] = 0.5
    old = c.gains
    with pytest.raises(ConfigError, match="needs the run's state"):
        c.set_gains(2 * K, bumpless=True, state=s)
    with pytest.raises(ConfigError, match="24 finite values"):
        c.set_gains(2 * K, bumpless=True, state=s, x=np.zeros(12))
    assert c.gains is old and np.all(s.z == 0.5)  # nothing changed


def test_saturation_and_anti_windup(hand):
    """A large step saturates: conditional integration and back-calculation cut the overshoot
    of the windup case (the thesis ran without anti-windup and exceeded ±10 V)."""
    A, B, E, K = hand
    r = np.full(12, 5.0)
    overshoot = {}
    for aw in ("none", "conditional", "back_calculation"):
        c = ServoController(K, E, Ts=0.004, anti_windup=aw, tracking_time=0.02)
        xs, us, _ = simulate_discrete(c, A, B, r, 600)
        assert np.max(np.abs(us)) == pytest.approx(10.0)  # saturated
        theta = xs[:, :12]
        assert np.allclose(theta[-1], r, atol=1e-6)  # still reaches the reference
        overshoot[aw] = np.max(theta - r) / 5.0
    assert overshoot["none"] > 0.2  # windup: ~32 % here
    assert overshoot["conditional"] < 0.1 * overshoot["none"]
    assert overshoot["back_calculation"] < 0.1 * overshoot["none"]


def test_anti_windup_is_inactive_without_saturation(hand):
    A, B, E, K = hand
    r = np.linspace(0.001, 0.012, 12)
    runs = [simulate_discrete(ServoController(K, E, Ts=0.004, anti_windup=aw), A, B, r, 200)[1]
            for aw in ("none", "conditional", "back_calculation")]
    assert np.array_equal(runs[0], runs[1]) and np.array_equal(runs[0], runs[2])


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"u_max": 0.0}, "u_max"),
    ({"anti_windup": "clamp"}, "anti_windup"),
    ({"integrator": "rk4"}, "integrator"),
    ({"Ts": -0.004}, "Ts"),
    ({"tracking_time": 0.0}, "tracking_time"),
])
def test_bad_configuration_is_rejected(kwargs, message):
    with pytest.raises(ConfigError, match=message):
        ServoController(np.zeros((1, 3)), np.array([[1.0, 0.0]]), **kwargs)


def test_step_needs_a_sample_time():
    c = ServoController(np.zeros((1, 3)), np.array([[1.0, 0.0]]))
    with pytest.raises(ConfigError, match="Ts"):
        c.step(c.create_state(), np.zeros(2), np.zeros(1))


def test_continuous_anti_windup_terms():
    K = np.array([[1.0, 0.0, 2.0]])  # K2 = [[2]]
    E = np.array([[1.0, 0.0]])
    x, r = np.array([0.0, 0.0]), np.array([1.0])
    z = np.array([10.0])  # v = 20 > u_max = 10
    plain = ServoController(K, E, u_max=10.0)
    cond = ServoController(K, E, u_max=10.0, anti_windup="conditional")
    back = ServoController(K, E, u_max=10.0, anti_windup="back_calculation", tracking_time=0.5)
    assert plain.derivative(x, r, z) == pytest.approx([1.0])
    assert cond.derivative(x, r, z) == pytest.approx([0.0])  # e > 0 would push v further out
    assert cond.derivative(x, -r, z) == pytest.approx([-1.0])  # e < 0 unwinds: integrate
    # dz = e + K2⁺ (u − v)/T_t = 1 + 0.5·(10 − 20)/0.5
    assert back.derivative(x, r, z) == pytest.approx([1.0 + 0.5 * (10.0 - 20.0) / 0.5])
