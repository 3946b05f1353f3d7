"""Scenario runs (fixed step and BDF) and piecewise-constant signals."""

import numpy as np
import pytest
from scipy.linalg import expm
from sim_toy import Toy

from brahma.errors import ConfigError
from brahma.sim.integrators import make_integrator
from brahma.sim.scenario import run_bdf, run_fixed_step
from brahma.sim.signals import PiecewiseConstant

SIGNAL = PiecewiseConstant(np.round(np.arange(0, 1.0, 0.1), 12),
                           np.array([[1.0], [-0.5], [2.0], [0.0], [1.0], [-1.0], [0.3], [0.3],
                                     [-2.0], [1.0]]))


def _exact(toy, x0, signal, t):
    """The exact response on a grid t (step h) for a signal switching on that grid."""
    h = t[1] - t[0]
    X = [x0]
    for k in range(len(t) - 1):
        X.append(toy.exact(X[-1], signal(t[k]), h))
    return np.array(X)


def test_bdf_matches_the_exact_piecewise_response():
    toy = Toy()
    x0 = np.array([0.3, -0.2, 0.1])
    t = np.arange(1001) * 1e-3
    tr = run_bdf(toy, x0, SIGNAL, 1.0, t)
    np.testing.assert_allclose(tr.x, _exact(toy, x0, SIGNAL, t), atol=1e-7)
    assert tr.stats["nfev"] > 0
    np.testing.assert_array_equal(tr.u[[0, 99, 100, 1000]].ravel(), [1.0, 1.0, -0.5, 1.0])


class PiecewiseRamp:
    """u(t) = c[k] + d[k] (t - a[k]) on [a[k], a[k+1]): varies between its breakpoints and
    jumps at them."""

    a = np.array([0.0, 0.25, 0.6])
    c = np.array([1.0, -2.0, 0.5])
    d = np.array([4.0, 3.0, -6.0])

    def piece(self, t):
        return int(np.searchsorted(self.a, t, side="right")) - 1

    def __call__(self, t):
        k = self.piece(t)
        return np.array([self.c[k] + self.d[k] * (t - self.a[k])])

    def breakpoints(self, t_final):
        return self.a[(self.a > 0) & (self.a < t_final)]


def _exact_ramp(toy, x0, ramp, t):
    """Exact response to `ramp`: per piece, e^{M s} on [x; t - a; 1], M = [[A, B d, B c], ...]."""
    X = np.zeros((len(t), 3))
    x, t_prev = np.array(x0, dtype=float), 0.0
    for k, tk in enumerate(t):
        while t_prev < tk:  # advance x from t_prev to tk, piece by piece
            j = ramp.piece(t_prev)
            end = min(tk, ramp.a[j + 1] if j + 1 < len(ramp.a) else np.inf)
            M = np.zeros((5, 5))
            M[:3, :3] = toy.A
            M[:3, 3], M[:3, 4] = toy.B[:, 0] * ramp.d[j], toy.B[:, 0] * ramp.c[j]
            M[3, 4] = 1.0
            w = expm(M * (end - t_prev)) @ np.r_[x, t_prev - ramp.a[j], 1.0]
            x, t_prev = w[:3], end
        X[k] = x
    return X


def test_bdf_without_hold_follows_an_input_that_varies_between_breakpoints():
    toy, ramp = Toy(), PiecewiseRamp()
    x0 = np.array([0.3, -0.2, 0.1])
    t = np.arange(1001) * 1e-3
    exact = _exact_ramp(toy, x0, ramp, t)
    tr = run_bdf(toy, x0, ramp, 1.0, t, hold=False)
    np.testing.assert_allclose(tr.x, exact, atol=1e-7)
    held = run_bdf(toy, x0, ramp, 1.0, t)  # each piece's first value, held: not the response
    assert np.max(np.abs(held.x - exact)) > 1e-3


def test_fixed_step_exact_hold_samples_the_signal_on_its_breakpoints():
    """k*h is rarely the decimal switching time in binary; the signal takes it as the switch."""
    toy = Toy(all_linear=True)
    x0 = np.array([0.3, -0.2, 0.1])
    for h in (1e-3, 4e-3, 5e-3):
        tr = run_fixed_step(make_integrator(toy, "zoh", h), x0, SIGNAL, 1.0)
        np.testing.assert_allclose(tr.x, _exact(toy, x0, SIGNAL, tr.t), atol=1e-12)


def test_fixed_step_run_stops_when_it_diverges():
    toy = Toy(k=1e12, c=1.0)  # Euler grows by |1 + 1e4 j| per step
    tr = run_fixed_step(make_integrator(toy, "euler", 0.01), np.ones(3), SIGNAL, 1.0)
    bad = ~np.all(np.isfinite(tr.x), axis=1)
    assert bad.any() and bad[np.argmax(bad):].all()


def test_signal_validation_and_breakpoints():
    assert SIGNAL.size == 1
    np.testing.assert_allclose(SIGNAL.breakpoints(0.35), [0.1, 0.2, 0.3])
    assert float(SIGNAL(300 * 0.001)[0]) == 0.0  # 0.3 switches to the 4th value
    assert float(SIGNAL(0.2999)[0]) == 2.0
    with pytest.raises(ConfigError, match="start at 0"):
        PiecewiseConstant(np.array([0.1, 0.2]), np.zeros((2, 1)))
    with pytest.raises(ConfigError, match="rows"):
        PiecewiseConstant(np.array([0.0, 0.2]), np.zeros((3, 1)))


def test_grid_must_divide_the_duration():
    with pytest.raises(ConfigError, match="whole number of steps"):
        run_fixed_step(make_integrator(Toy(), "rk4", 0.003), np.zeros(3), SIGNAL, 0.01)
