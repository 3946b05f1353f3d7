"""Fuzzing the parameter server (brahma.rt.params): for any spec and any value, `request`
either raises ParameterError naming the parameter, or accepts a value that, once applied, is
exactly what the spec allows (shape, kind, finite, in range, read-only) and equal to what was
sent. bench/bench_fuzz_params.py runs >= 100 000 inputs of the same kind."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from brahma.errors import ConfigError
from brahma.rt.params import ParameterError, ParamServer, ParamSpec

FUZZ = settings(max_examples=700, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
INT64 = (-(2**63), 2**63 - 1)

shapes = st.sampled_from([(), (1,), (3,), (2, 3), (4, 12)])


@st.composite
def specs(draw):
    kind = draw(st.sampled_from(["float", "int", "bool", "enum"]))
    if kind == "enum":
        choices = tuple(draw(st.lists(st.text(max_size=6), min_size=1, max_size=4, unique=True)))
        return ParamSpec("enum", choices=choices)
    shape = draw(shapes)
    rng = None
    if kind in ("float", "int") and draw(st.booleans()):
        number = st.floats(-1e6, 1e6) if kind == "float" else st.integers(-10**6, 10**6)
        lo = draw(number)
        rng = (lo, lo + abs(draw(number)))
    finite = draw(st.booleans()) if kind == "float" else True
    return ParamSpec(kind, shape=shape, range=rng, finite=finite)


scalars = st.one_of(
    st.floats(), st.integers(*INT64), st.booleans(), st.text(max_size=8), st.none(),
    st.binary(max_size=4), st.complex_numbers(), st.just(10**400),
    st.sampled_from([np.float32(1.5), np.int8(-3), np.uint16(7), np.float16(np.inf),
                     np.datetime64("2020-01-01"), np.str_("sine"), np.bool_(True)]))
values = st.one_of(
    scalars,
    st.recursive(scalars, lambda inner: st.lists(inner, max_size=4), max_leaves=12),
    hnp.arrays(st.sampled_from([np.float64, np.float32, np.int64, np.int32, np.uint8, bool,
                                np.complex128]), shapes),
    st.dictionaries(st.text(max_size=3), scalars, max_size=2))


def valid_for(spec):
    """Values the spec allows (so that acceptance is exercised as much as refusal)."""
    if spec.kind == "enum":
        return st.sampled_from(spec.choices)
    if spec.kind == "bool":
        return hnp.arrays(bool, spec.shape)
    if spec.kind == "int":
        lo, hi = spec.range or INT64
        return hnp.arrays(np.int64, spec.shape, elements=st.integers(int(lo), int(hi)))
    elements = (st.floats(*spec.range) if spec.range else st.floats(allow_nan=not spec.finite,
                                                                    allow_infinity=not spec.finite))
    return hnp.arrays(np.float64, spec.shape, elements=elements).map(
        lambda a: a.item() if a.ndim == 0 else a.tolist())


def conforms(spec, requested, stored):
    """What an accepted value must be, once applied."""
    if spec.kind == "enum":
        return isinstance(stored, str) and stored in spec.choices and stored == requested
    arr = np.asarray(stored)
    assert arr.shape == spec.shape
    if spec.shape:
        assert isinstance(stored, np.ndarray) and not stored.flags.writeable
    kind = {"float": "f", "int": "i", "bool": "b"}[spec.kind]
    assert arr.dtype.kind == kind, arr.dtype
    if spec.kind == "float" and spec.finite:
        assert np.all(np.isfinite(arr))
    if spec.range is not None:
        lo, hi = spec.range
        assert np.all((arr >= lo) & (arr <= hi))
    sent = np.asarray(requested)
    if sent.dtype.kind == "f" and arr.dtype.kind == "f":
        return np.array_equal(arr, sent.astype(np.float64), equal_nan=True)
    return np.array_equal(arr, sent)


@FUZZ
@given(spec=specs(), data=st.data(), name=st.text(min_size=1, max_size=12))
def test_request_accepts_only_what_the_spec_allows_and_refuses_the_rest_by_name(spec, data,
                                                                                  name):
    value = data.draw(st.one_of(values, valid_for(spec)), label="value")
    server = ParamServer()
    initial = (spec.choices[0] if spec.kind == "enum" else
               np.full(spec.shape, spec.range[0] if spec.range else 0,
                       dtype={"float": float, "int": np.int64, "bool": bool}[spec.kind]))
    server.declare(name, spec, initial)
    try:
        with np.errstate(all="ignore"):
            server.request(name, value)
    except ParameterError as e:
        assert repr(name) in str(e) and "expected" in str(e)
        assert server.pending() == 0
        event("refused")
        return
    event("accepted")
    records = server.apply_pending(1)
    assert len(records) == 1 and records[0].version == 1
    assert conforms(spec, value, server.get(name)), (spec, value, server.get(name))


@FUZZ
@given(st.text(max_size=12), values)
def test_unknown_names_are_refused_with_the_known_ones(name, value):
    server = ParamServer()
    server.declare("kp", ParamSpec("float"), 1.0)
    if name == "kp":
        return
    with pytest.raises(ParameterError, match="no parameter named") as e:
        server.request(name, value)
    assert "'kp'" in str(e.value) and isinstance(e.value, ConfigError)


@FUZZ
@given(st.dictionaries(st.sampled_from(["a", "b", "c"]), values, min_size=1))
def test_request_all_is_all_or_nothing(batch):
    server = ParamServer()
    for n in "abc":
        server.declare(n, ParamSpec("float", range=(-1.0, 1.0)), 0.0)
    try:
        with np.errstate(all="ignore"):
            server.request_all(batch)
    except ParameterError:
        assert server.pending() == 0
        assert server.apply_pending(1) == ()
        return
    records = server.apply_pending(1)
    assert {r.name for r in records} == set(batch)
    assert all(math.isfinite(server.get(n)) for n in batch)


@pytest.mark.parametrize("value", [np.uint64(2**64 - 1), 2**63])
def test_int_values_outside_int64_are_refused_not_wrapped(value):
    server = ParamServer()
    server.declare("n", ParamSpec("int"), 0)
    try:
        server.request("n", value)
    except ParameterError:
        return
    server.apply_pending(0)
    assert server.get("n") == value
