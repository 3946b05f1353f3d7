"""The generated reference generator against `ReferenceBlock` at the executive's times
(tick x 1 ms), every kind, the pulse edges falling on samples; and a kind switch through the
parameter block at a tick boundary."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from brahma.blocks.reference import ReferenceBlock
from brahma.codegen.reference_c import reference_params, reference_unit
from brahma.codegen.runtime import Model
from brahma.control.choices import REFERENCE_KINDS

H = 1e-3
TICKS = 6000
AMPLITUDE = np.array([0.1, -0.2, 0.3, 0.61, 1.0])


def initial(kind: str) -> dict:
    return {"reference.kind": kind, "reference.amplitude": AMPLITUDE, "reference.t0": 0.5,
            "reference.period": 0.3, "reference.duty": 0.4, "reference.omega": 5.0}


@pytest.mark.parametrize("kind", REFERENCE_KINDS)
def test_reference_matches_python(build_c, kind: str) -> None:
    values = initial(kind)
    block = ReferenceBlock(tuple("abcde"), 4, values)
    params = reference_params(values)
    c = Model(build_c(reference_unit(params)), params)
    y = [np.zeros(AMPLITUDE.size)]
    py, cc = [], []
    for tick in range(0, TICKS, 4):  # the controller's ticks of the base rate
        t = tick * H
        block.step(SimpleNamespace(y=y, params=values, t=t), None)
        c.m.in_t = t
        c.step()
        py.append(y[0].copy())
        cc.append(c["theta_ref"].copy())
    py, cc = np.array(py), np.array(cc)
    assert np.array_equal(cc, py)
    if kind != "zero":
        assert np.any(py != 0.0) and np.any(py == 0.0)
    if kind == "pulse":  # 0.4 x 0.3 s = 0.12 s on: edges every 120/180 ms land on samples
        on = np.flatnonzero(np.diff((py[:, 0] != 0).astype(int)) == 1) + 1
        assert np.allclose(np.diff(on * 4 * H), 0.3)


def test_kind_switch_at_the_next_step(build_c) -> None:
    params = reference_params(initial("step"))
    c = Model(build_c(reference_unit(params)), params)
    c.m.in_t = 1.0
    c.step()
    assert np.array_equal(c["theta_ref"], AMPLITUDE)
    c.write_params(reference_params(initial("zero")))
    assert np.array_equal(c["theta_ref"], AMPLITUDE)  # nothing until the step
    c.step()
    assert np.all(c["theta_ref"] == 0.0)
