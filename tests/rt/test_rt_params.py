"""Parameter server: validation, read-only values, versions and change log, atomic updates at
tick boundaries under a running executive."""

from __future__ import annotations

import bisect
import threading
import time
import tracemalloc

import numpy as np
import pytest

from brahma.errors import ConfigError
from brahma.rt import (
    Executive,
    ExecutiveConfig,
    FunctionTask,
    OverrunPolicy,
    ParameterError,
    ParamServer,
    ParamSpec,
    RtSettings,
    RunStatus,
)
from brahma.rt.params import ChangeLog, ChangeRecord

K_SPEC = ParamSpec("float", shape=(12, 36), doc="state feedback gain")


def server(listener=None) -> ParamServer:
    s = ParamServer(listener)
    s.declare("K", K_SPEC, np.zeros((12, 36)))
    s.declare("gen", ParamSpec("int", range=(0, 10**9)), 0)
    s.declare("kp", ParamSpec("float", range=(0.0, 100.0), unit="V/rad"), 9.9)
    s.declare("on", ParamSpec("bool"), True)
    s.declare("method", ParamSpec("enum", choices=("euler", "rk4")), "euler")
    return s


@pytest.mark.parametrize(("name", "value", "match"), [
    ("K", np.zeros((12, 35)), r"parameter 'K': got shape \(12, 35\) \(expected float of shape "
                              r"\(12, 36\)\)"),
    ("K", [[1.0, 2.0], [3.0]], r"parameter 'K': .*ragged|parameter 'K': cannot"),
    ("K", np.full((12, 36), "a"), r"parameter 'K': got dtype <U1"),
    ("K", np.where(np.eye(12, 36) > 0, np.nan, 0.0), r"'K': value nan at index \(0, 0\) is not "
                                                      r"finite"),
    ("kp", float("inf"), r"'kp': value inf .* not finite"),
    ("kp", 100.5, r"'kp': value 100.5 at index \(\) is outside the range \[0.0, 100.0\]"),
    ("kp", "9.9", r"'kp': got str '9.9' \(expected scalar float\)"),
    ("kp", True, r"'kp': got dtype bool"),
    ("kp", [1.0], r"'kp': got shape \(1,\)"),
    ("gen", 1.5, r"'gen': got dtype float64 \(expected scalar int\)"),
    ("gen", -1, r"'gen': value -1 .* outside the range"),
    ("on", 1, r"'on': got dtype int64 \(expected scalar bool\)"),
    ("method", "rk45", r"'method': 'rk45' is not a valid choice \(expected one of \['euler', "
                       r"'rk4'\]\)"),
    ("method", 3, r"'method': got int 3"),
    ("nope", 1.0, r"no parameter named 'nope'"),
])
def test_request_rejects_bad_values_with_clear_errors(name, value, match):
    s = server()
    with pytest.raises(ParameterError, match=match) as e:
        s.request(name, value)
    assert isinstance(e.value, ConfigError)
    assert s.pending() == 0  # nothing was queued


def test_valid_values_are_normalised():
    s = server()
    s.request("kp", 3)  # an int is a valid float
    s.request("gen", np.int32(7))
    s.request("on", np.bool_(False))
    s.request("method", "rk4")
    s.apply_pending(0)
    assert s.get("kp") == 3.0 and type(s.get("kp")) is float
    assert s.get("gen") == 7 and type(s.get("gen")) is int
    assert s.get("on") is False and s.get("method") == "rk4"
    with pytest.raises(ParameterError, match="NaN"):
        s.request("kp", float("nan"))


def test_infinite_allowed_when_finite_is_false():
    s = ParamServer()
    s.declare("limit", ParamSpec("float", finite=False), float("inf"))
    assert s.get("limit") == float("inf")


def test_values_are_read_only_and_copied():
    s = server()
    src = np.ones((12, 36))
    s.request("K", src)
    src[0, 0] = 99.0  # changing the caller's array afterwards changes nothing
    s.apply_pending(1)
    K = s.get("K")
    assert K[0, 0] == 1.0 and not K.flags.writeable
    with pytest.raises(ValueError, match="read-only"):
        K[0, 0] = 2.0
    with pytest.raises(ValueError, match="read-only"):
        K += 1.0


def test_apply_is_atomic_versioned_and_logged():
    heard = []
    s = server(listener=heard.append)
    before = s.snapshot()
    s.request_all({"K": np.full((12, 36), 2.0), "kp": 5.0})
    s.request("kp", 6.0)  # replaces the queued 5.0
    assert s.get("kp") == 9.9 and s.version("kp") == 0  # nothing before the boundary
    recs = s.apply_pending(tick=42)
    assert {r.name for r in recs} == {"K", "kp"}
    assert s.get("kp") == 6.0 and s.version("kp") == 1 and s.version("K") == 1
    assert s.version("gen") == 0
    kp = next(r for r in s.change_log if r.name == "kp")
    assert (kp.version, kp.tick, kp.value, kp.superseded) == (1, 42, 6.0, 1)
    assert heard == s.change_log and len(heard) == 2
    assert before["kp"] == 9.9 and before.versions["kp"] == 0  # old snapshot unchanged
    assert s.snapshot().tick == 42 and s.apply_pending(43) == ()


def test_request_all_queues_nothing_if_one_is_bad():
    s = server()
    with pytest.raises(ParameterError, match="'kp'"):
        s.request_all({"K": np.ones((12, 36)), "kp": -1.0})
    assert s.pending() == 0


def test_spec_and_declare_errors():
    s = server()
    with pytest.raises(ValueError, match="already declared"):
        s.declare("kp", ParamSpec(), 1.0)
    with pytest.raises(ParameterError, match=r"'x'.*shape"):
        s.declare("x", ParamSpec(shape=(3,)), [1.0, 2.0])
    with pytest.raises(ValueError, match="choices"):
        ParamSpec("enum")
    with pytest.raises(ValueError, match="range"):
        ParamSpec("float", range=(2.0, 1.0))
    assert s.spec("K") is K_SPEC and "K" in s.names()


N_CHANGES = 4000


def changer(s: ParamServer, done: threading.Event, n: int = N_CHANGES) -> threading.Thread:
    """Requests generations 1..n of (K, gen); waits after every 2nd until it took effect, so at
    least n/2 changes are applied (the others may be replaced before a boundary)."""

    def body():
        give_up = time.monotonic() + 30
        for g in range(1, n + 1):
            s.request_all({"K": np.full((12, 36), float(g)), "gen": g})
            while g % 2 == 0 and s.pending() and time.monotonic() < give_up:
                time.sleep(0.0001)
        done.set()
    return threading.Thread(target=body, daemon=True)


def test_thousands_of_changes_are_atomic_at_tick_boundaries_synchronous():
    s = server()
    ex = Executive(ExecutiveConfig(rt=RtSettings.none(), overrun=OverrunPolicy("catch_up")),
                   params=s)
    seen_a: dict[int, tuple[float, float, int]] = {}
    seen_b: dict[int, float] = {}
    done = threading.Event()

    def reader_a(k, t):
        K = s.get("K")
        seen_a[k] = (float(K.min()), float(K.max()), s.get("gen"))
        if done.is_set() and s.get("gen") == N_CHANGES:
            ex.request_stop()

    def reader_b(k, t):  # a second task later in the same tick sees the same generation
        seen_b[k] = float(s.get("K")[5, 17])

    ex.add_task(FunctionTask("a", reader_a))
    ex.add_task(FunctionTask("b", reader_b))
    th = changer(s, done)
    th.start()
    r = ex.run(duration_s=60.0)
    th.join(5)
    assert r.status is RunStatus.STOPPED  # stopped by the reader, after the last change
    assert done.is_set() and s.get("gen") == N_CHANGES
    # every tick: K all one generation, equal to gen, and the same for both tasks
    for k, (lo, hi, gen) in seen_a.items():
        assert lo == hi == float(gen) == seen_b[k], k
    # every change took effect at a tick boundary: what a tick saw is the last change applied
    # at or before it
    log = [c for c in s.change_log if c.name == "K"]
    assert [c.version for c in log] == list(range(1, len(log) + 1))
    ticks = [c.tick for c in log]
    assert ticks == sorted(set(ticks))  # at most one apply per tick
    for k, (lo, _, _) in seen_a.items():
        i = bisect.bisect_right(ticks, k) - 1
        assert lo == (0.0 if i < 0 else float(log[i].value[0, 0]))
    superseded = sum(c.superseded for c in log)
    assert len(log) + superseded == N_CHANGES  # every request accounted for
    assert len(log) >= N_CHANGES // 2 and len(seen_a) >= len(log)


def test_snapshots_are_consistent_across_threads_multitask():
    s = server()
    ex = Executive(ExecutiveConfig(mode="multitask", rt=RtSettings.none(),
                                   overrun=OverrunPolicy("catch_up")), params=s)
    bad: list = []
    versions: dict[str, list[int]] = {"fast": [], "slow": []}
    done = threading.Event()

    def reader(name):
        def step(k, t):
            snap = s.snapshot()
            K = snap["K"]
            if not (K.min() == K.max() == snap["gen"]):
                bad.append((name, k))
            versions[name].append(snap.versions["K"])
            if name == "fast" and done.is_set() and snap["gen"] == 1000:
                ex.request_stop()
        return FunctionTask(name, step)

    ex.add_task(reader("fast"))
    ex.add_task(reader("slow"), divisor=3)
    th = changer(s, done, n=1000)
    th.start()
    r = ex.run(duration_s=60.0)
    th.join(5)
    assert r.status is RunStatus.STOPPED
    assert bad == [] and len(versions["fast"]) >= 500
    for v in versions.values():
        assert v == sorted(v) and v[-1] > 0  # versions never go back


# ---- the change log: bounded, absolute positions
def test_the_change_log_keeps_the_last_changes_with_absolute_positions():
    log = ChangeLog(capacity=4)
    recs = [ChangeRecord("kp", v, 10 * v, float(v)) for v in range(1, 11)]
    log.extend(recs[:3])
    assert len(log) == 3 and log.first == 0 and log[0:3] == recs[:3] and log[-1] == recs[2]
    log.extend(recs[3:])
    assert len(log) == 10 and log.first == 6 and list(log) == recs[6:]
    assert log[6:10] == recs[6:] and log[8:] == recs[8:] and log[-1] == recs[9]
    assert log[0:10] == recs[6:]  # a reader behind the kept ones gets what is kept...
    assert log.first - 2 == 4  # ...and knows it missed first - cursor of them
    assert log[10:10] == [] and log == recs[6:]
    with pytest.raises(IndexError, match="not kept"):
        log[5]
    with pytest.raises(ValueError, match="capacity"):
        ChangeLog(0)


def test_a_long_run_of_writes_does_not_grow_the_server():
    """The 30-min load soak (20 writes/s) grew the target and the controller node by ~20 MB
    each when every change was kept."""
    s = ParamServer()
    s.declare("amp", ParamSpec("float", shape=(12,)), np.zeros(12))
    tracemalloc.start()  # before the warm-up: the kept changes it leaves are traced too
    try:
        for k in range(2 * s.change_log.capacity):
            s.request("amp", np.full(12, float(k)))
            s.apply_pending(k)
        base = tracemalloc.get_traced_memory()[0]
        for k in range(10_000):
            s.request("amp", np.full(12, float(k)))
            s.apply_pending(k)
        grown = tracemalloc.get_traced_memory()[0] - base
    finally:
        tracemalloc.stop()
    assert len(s.change_log) == 2 * s.change_log.capacity + 10_000
    assert grown < 100_000, grown  # a kept change of 12 floats is ~400 bytes: 4 MB if all kept


def test_a_nan_is_outside_every_range_even_where_non_finite_values_are_allowed():
    # NaN compares false with both bounds, so `v < lo or v > hi` let it through (hypothesis
    # found it: range (0, 0), finite=False, NaN accepted)
    s = ParamServer()
    s.declare("g", ParamSpec("float", range=(0.0, 1.0), finite=False), 0.5)
    with pytest.raises(ParameterError, match="outside the range"):
        s.request("g", float("nan"))
    assert s.get("g") == 0.5
    s.request("g", 1.0)
    s.apply_pending(0)
    assert s.get("g") == 1.0
