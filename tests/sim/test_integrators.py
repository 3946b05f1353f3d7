"""Fixed-step integrators: convergence order, exactness of the hold, sub-stepping, stiffness."""

import tracemalloc

import numpy as np
import pytest
from sim_toy import Toy

from brahma.errors import ConfigError
from brahma.model import plant as pl
from brahma.model.params import load_hand
from brahma.sim.integrators import METHODS, Substepped, make_integrator
from brahma.sim.scenario import run_bdf, run_fixed_step

X0 = np.array([0.3, -0.2, 0.1])
U = np.array([0.7])


def _final_error(system, method, h, t_final=1.0):
    integ = make_integrator(system, method, h)
    x = X0.copy()
    for k in range(round(t_final / h)):
        integ.step(k * h, x, U)
    return np.abs(x - system.exact(X0, U, t_final)).max()


@pytest.mark.parametrize(("method", "order"), [("euler", 1), ("semi_implicit_euler", 1),
                                               ("rk4", 4), ("zoh", 1)])
def test_convergence_order(method, order):
    toy = Toy()
    e1, e2 = _final_error(toy, method, 0.01), _final_error(toy, method, 0.005)
    assert e2 < e1
    assert 2 ** order * 0.8 < e1 / e2 < 2 ** order * 1.25


def test_zoh_is_exact_when_every_state_is_affine():
    toy = Toy(all_linear=True)
    for h in (0.001, 0.05, 0.4):
        assert _final_error(toy, "zoh", h, t_final=2.0) < 1e-12


def test_substeps_are_n_inner_steps():
    toy = Toy()
    sub = make_integrator(toy, "rk4", 0.01, substeps=5)
    inner = make_integrator(toy, "rk4", 0.002)
    assert isinstance(sub, Substepped) and sub.name == "rk4x5" and sub.h == pytest.approx(0.01)
    x1, x2 = X0.copy(), X0.copy()
    for k in range(10):
        sub.step(k * 0.01, x1, U)
        for j in range(5):
            inner.step(k * 0.01 + j * 0.002, x2, U)
    np.testing.assert_array_equal(x1, x2)


def test_bad_arguments_are_named():
    toy = Toy()
    with pytest.raises(ConfigError, match="integrator"):
        make_integrator(toy, "rk45", 0.01)
    with pytest.raises(ConfigError, match="substeps"):
        make_integrator(toy, "rk4", 0.01, substeps=0)
    with pytest.raises(ConfigError, match="step"):
        make_integrator(toy, "rk4", -0.01)


@pytest.fixture(scope="module")
def stiff_runs():
    """Finger III, 0.2 s of constant voltages, against BDF: the full armature (pole near
    -9600 rad/s) and the default flexible coupling (light distal links: poles near -6000)."""
    hand = load_hand()
    u = np.array([2.0, -1.5, 1.0, 0.5])
    out = {}
    for coupling in ("rigid", "flexible"):
        s = pl.PlantSystem(pl.build_plant(hand, "III", coupling=coupling, armature="full"))
        x0 = s.rest_state()
        t = np.arange(201) * 1e-3
        ref = run_bdf(s, x0, lambda _t: u, 0.2, t)
        out[coupling] = (s, x0, u, ref)
    return out


def _max_error(run, method, h, substeps=1):
    s, x0, u, ref = run
    tr = run_fixed_step(make_integrator(s, method, h, substeps), x0, lambda _t: u, 0.2)
    q = s.model.layout.q
    idx = np.round(tr.t / 1e-3).astype(int)
    return np.abs(tr.x[:, q] - ref.x[idx][:, q]).max()


def test_explicit_methods_blow_up_on_the_full_armature_at_1ms(stiff_runs):
    for method in ("euler", "semi_implicit_euler", "rk4"):
        assert not _max_error(stiff_runs["rigid"], method, 1e-3) < 1.0  # NaN or huge


def test_zoh_and_substeps_fix_the_full_armature(stiff_runs):
    run = stiff_runs["rigid"]
    scale = np.abs(run[3].x[:, run[0].model.layout.q]).max()
    assert _max_error(run, "zoh", 1e-3) < 0.01 * scale
    assert _max_error(run, "zoh", 5e-3) < 0.05 * scale
    assert _max_error(run, "rk4", 1e-3, substeps=5) < 1e-6 * scale  # h = 0.2 ms


def test_implicit_methods_survive_the_flexible_coupling(stiff_runs):
    run = stiff_runs["flexible"]
    scale = np.abs(run[3].x[:, run[0].model.layout.q]).max()
    for m in ("euler", "rk4", "zoh"):
        assert not _max_error(run, m, 1e-3) < 1.0
    for h in (1e-3, 5e-3):
        assert _max_error(run, "zoh_implicit", h) < 0.1 * scale
        assert _max_error(run, "imex_euler", h) < 0.05 * scale


def test_imex_midpoint_is_the_most_accurate_one_call_method(stiff_runs):
    for key in ("rigid", "flexible"):
        run = stiff_runs[key]
        for h in (1e-3, 5e-3):
            mid = _max_error(run, "imex_midpoint", h)
            assert mid < _max_error(run, "imex_euler", h) / 2
            assert mid < _max_error(run, "zoh_implicit", h) / 2


@pytest.mark.parametrize("method", METHODS)
def test_steps_do_not_accumulate_memory(method):
    s = pl.PlantSystem(pl.build_plant(load_hand(), "III", coupling="flexible", armature="full"))
    integ = make_integrator(s, method, 1e-3, substeps=10)
    x, u = s.rest_state(), np.ones(4)
    integ.step(0.0, x, u)
    tracemalloc.start()
    base = tracemalloc.get_traced_memory()[0]
    for k in range(200):
        integ.step(k * 1e-3, x, u)
    grown = tracemalloc.get_traced_memory()[0] - base
    tracemalloc.stop()
    assert grown < 2048
