"""The plant's parameter block swapped at a tick boundary: written into the back buffer and
committed between steps k-1 and k, it runs from step k on, and not before (the servo's gain
swap is tested in test_codegen_servo)."""

from __future__ import annotations

import numpy as np
import pytest

from brahma.blocks.plant_node import PlantNode
from brahma.codegen.plant_c import plant_unit
from brahma.codegen.plant_spec import flexion_plant, plant_params, plant_spec
from brahma.codegen.runtime import Model

H = 1e-3
SWAP = 60
STEPS = 150


def python_run(nodes: tuple[PlantNode, PlantNode], swap_at: int, x0: np.ndarray,
               u: np.ndarray) -> np.ndarray:
    """The Python plant with the first node's model before `swap_at`, the second's after."""
    states = [n.create_state() for n in nodes]
    x = x0.copy()
    out = []
    for k in range(STEPS):
        i = int(k >= swap_at)
        states[i].x[:] = x
        nodes[i].step(states[i], k * H, u)
        x = states[i].x.copy()
        out.append(x)
    return np.array(out)


@pytest.fixture(scope="module")
def setup(hand, build_c):
    # the hand turned from vertical to horizontal: gravity (in the finger constants) changes
    models = [flexion_plant(hand, "IV,V", posture=p) for p in ("vertical", "horizontal")]
    nodes = tuple(PlantNode(m, H) for m in models)
    spec, params = plant_spec(models[0], H, nodes[0].method, nodes[0].substeps)
    second = plant_params(models[1], spec)
    assert not np.array_equal(second.p, params.p)
    return nodes, spec, params, second, build_c(plant_unit(spec, params))


def test_swap_runs_from_the_next_step(setup) -> None:
    nodes, spec, params, second, loaded = setup
    c = Model(loaded, params)
    x0 = nodes[0].create_state(np.full(spec.nj, 0.4)).x
    c["x"][:] = x0
    u = np.linspace(-2.0, 2.0, spec.nj)
    c["in_volts"][:] = u
    got = []
    for k in range(STEPS):
        if k == SWAP:
            before = c["x"].copy()
            c.write_params(second)  # between steps SWAP-1 and SWAP
            assert np.array_equal(c["x"], before) and int(c.m.active) == 0
        c.step()
        got.append(c["x"].copy())
    got = np.array(got)
    scale = np.max(np.abs(got), axis=0)
    err = {at: float(np.max(np.abs(got - python_run(nodes, at, x0, u)) / scale))
           for at in (SWAP - 1, SWAP, SWAP + 1)}
    assert err[SWAP] <= 1e-12, err
    assert err[SWAP - 1] > 1e-9 and err[SWAP + 1] > 1e-9, err  # one step off is visible
    assert int(c.m.active) == 1


def test_uncommitted_block_does_not_run(setup) -> None:
    nodes, spec, params, second, loaded = setup
    a, b = Model(loaded, params), Model(loaded, params)
    for m in (a, b):
        m["x"][:] = nodes[0].create_state(np.full(spec.nj, 0.4)).x
    b.write_params(second, commit=False)
    for _ in range(20):
        a.step()
        b.step()
    assert np.array_equal(a["x"], b["x"])
    b.lib.brahma_plant_params_commit(b.m)
    a.step()
    b.step()
    assert not np.array_equal(a["x"], b["x"])
