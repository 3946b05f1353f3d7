"""Scenario runs (fixed step and BDF) and piecewise-constant signals."""

import numpy as np
import pytest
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
