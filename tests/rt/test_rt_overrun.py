"""Overrun policies, forced deterministically by a task that sleeps 1.5 periods at every step."""

from __future__ import annotations

import itertools
import time

import pytest

from brahma.rt import (
    Executive,
    ExecutiveConfig,
    FunctionTask,
    OverrunPolicy,
    RtSettings,
    RunStatus,
)

RATE_HZ = 100.0  # period 10 ms
SLEEP_S = 0.015  # every step ends after its deadline, whatever the machine does


def run(mode: str, policy: OverrunPolicy, ticks: int, with_light: bool = True):
    ran: dict[str, list[int]] = {"sleeper": [], "light": []}
    safe = []
    ex = Executive(ExecutiveConfig(base_rate_hz=RATE_HZ, mode=mode, overrun=policy,
                                   rt=RtSettings.none(), trace_capacity=1000))

    def sleeper(k, t):
        ran["sleeper"].append(k)
        time.sleep(SLEEP_S)

    ex.add_task(FunctionTask("sleeper", sleeper))
    if with_light:
        ex.add_task(FunctionTask("light", lambda k, t: ran["light"].append(k)), divisor=2)
    ex.add_safe_state(safe.append)
    return ex.run(ticks=ticks), ran, safe


@pytest.mark.parametrize("mode", ["synchronous", "multitask"])
def test_catch_up_runs_every_activation_late(mode):
    r, ran, _ = run(mode, OverrunPolicy("catch_up"), ticks=8)
    assert r.status is RunStatus.COMPLETED
    assert ran["sleeper"] == list(range(8))
    s = r.tasks["sleeper"]
    assert s.activations == 8 and s.overruns == 8 and s.skipped == 0
    assert s.max_consecutive_overruns == 8
    if mode == "synchronous":
        assert ran["light"] == list(range(0, 8, 2))
        assert r.tick.overruns == 8 and r.tick.skipped == 0
    # every overrun has an instant event on the sleeper's track
    tid = r.trace.task_names.index("sleeper") + 1
    inst = [e for e in r.trace.events() if e["ph"] == "i" and e["tid"] == tid]
    assert len(inst) == 8 and all(e["name"] == "overrun" for e in inst)


@pytest.mark.parametrize("mode", ["synchronous", "multitask"])
def test_skip_drops_missed_activations(mode):
    n = 12
    r, ran, _ = run(mode, OverrunPolicy("skip"), ticks=n)
    assert r.status is RunStatus.COMPLETED
    got = ran["sleeper"]
    assert got[0] == 0 and all(b - a >= 2 for a, b in itertools.pairwise(got))
    s = r.tasks["sleeper"]
    assert s.activations == len(got) and s.overruns == len(got)
    assert s.activations + s.skipped == n  # every activation inside the run: run or skipped
    if mode == "synchronous":
        assert r.tick.skipped == n - len(got)
        light = r.tasks["light"]  # the light task loses its activations on skipped ticks
        assert light.activations == len([k for k in got if k % 2 == 0])
        assert light.activations + light.skipped == n // 2


@pytest.mark.parametrize("mode", ["synchronous", "multitask"])
def test_stop_after_n_consecutive_overruns(mode):
    r, ran, safe = run(mode, OverrunPolicy("stop", stop_after=3), ticks=100)
    assert r.status is RunStatus.OVERRUN
    assert ran["sleeper"] == [0, 1, 2]
    assert r.fault.task == "sleeper" and r.fault.tick == 2 and r.fault.error is None
    assert "3 consecutive overruns" in r.fault.message
    assert r.tasks["sleeper"].overruns == 3
    assert safe == [RunStatus.OVERRUN]


def test_stop_counts_consecutive_overruns_only():
    # 50 Hz; ticks 0 and 4 take 25 ms (overrun), the others nothing: catching up leaves 15 ms to
    # spare, so overruns never come 2 in a row and stop_after=2 must not stop the run
    ex = Executive(ExecutiveConfig(base_rate_hz=50.0, overrun=OverrunPolicy("stop", 2),
                                   rt=RtSettings.none()))
    ex.add_task(FunctionTask("s", lambda k, t: time.sleep(0.025) if k % 4 == 0 else None))
    r = ex.run(ticks=8)
    assert r.status is RunStatus.COMPLETED
    assert r.tasks["s"].activations == 8 and r.tasks["s"].overruns >= 2


def test_next_index():
    skip, catch = OverrunPolicy("skip"), OverrunPolicy("catch_up")
    # releases at 100 + 10 j
    assert skip.next_index(0, end_ns=105, origin_ns=100, period_ns=10) == 1  # in time
    assert skip.next_index(0, end_ns=110, origin_ns=100, period_ns=10) == 2  # release 1 passed
    assert skip.next_index(0, end_ns=135, origin_ns=100, period_ns=10) == 4
    assert catch.next_index(0, end_ns=135, origin_ns=100, period_ns=10) == 1
    with pytest.raises(ValueError, match="overrun mode"):
        OverrunPolicy("drop")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="stop_after"):
        OverrunPolicy("stop", 0)
