"""The executive: rate ratios and order, both modes, as-fast-as-possible equivalence, stop,
faults and the safe-state hook, mailbox lag, and the real-time settings report."""

from __future__ import annotations

import gc
import os
import threading
import time

import numpy as np
import pytest

from brahma.rt import (
    Executive,
    ExecutiveConfig,
    FunctionTask,
    Mailbox,
    OverrunPolicy,
    RtSettings,
    RunStatus,
)
from brahma.rt.rtsetup import locked_memory_kib

CATCH_UP = OverrunPolicy("catch_up")


def cfg(**kw) -> ExecutiveConfig:
    kw.setdefault("rt", RtSettings.none())
    kw.setdefault("overrun", CATCH_UP)
    return ExecutiveConfig(**kw)


class Recorder:
    """Logs (name, tick, t, thread id) at every step."""

    def __init__(self, name: str, log: list) -> None:
        self.name = name
        self.log = log

    def step(self, tick: int, t: float) -> None:
        self.log.append((self.name, tick, t, threading.get_ident()))


def ticks_of(log: list, name: str) -> list[int]:
    return [e[1] for e in log if e[0] == name]


RATES = [("plant", 1, 0), ("ctl", 4, 0), ("enc", 4, 1), ("slow", 10, 3)]


def build(config: ExecutiveConfig, log: list) -> Executive:
    ex = Executive(config)
    for name, d, o in RATES:
        ex.add_task(Recorder(name, log), divisor=d, offset=o)
    return ex


@pytest.mark.parametrize("realtime", [False, True])
def test_synchronous_rates_and_order(realtime):
    log: list = []
    r = build(cfg(realtime=realtime), log).run(ticks=40)
    assert r.status is RunStatus.COMPLETED and r.ticks == 40
    for name, d, o in RATES:
        assert ticks_of(log, name) == list(range(o, 40, d))
        assert r.tasks[name].activations == len(range(o, 40, d))
    # within a tick: in the order added
    assert [(e[0], e[1]) for e in log[:10]] == [
        ("plant", 0), ("ctl", 0), ("plant", 1), ("enc", 1), ("plant", 2), ("plant", 3),
        ("slow", 3), ("plant", 4), ("ctl", 4), ("plant", 5)]
    assert all(t == tick * r.base_period_s for _, tick, t, _ in log)
    assert len({e[3] for e in log}) == 1  # one thread


def test_multitask_rates_threads_and_time():
    log: list = []
    r = build(cfg(mode="multitask", base_rate_hz=500), log).run(ticks=60)
    assert r.status is RunStatus.COMPLETED and r.ticks == 60
    threads = {}
    for name, d, o in RATES:
        assert ticks_of(log, name) == list(range(o, 60, d))
        threads[name] = {e[3] for e in log if e[0] == name}
        assert len(threads[name]) == 1
        assert r.tasks[name].cpu_s is not None and r.tasks[name].latency is not None
    assert len(set.union(*threads.values())) == len(RATES)  # one thread per task
    assert threading.get_ident() not in set.union(*threads.values())
    assert all(t == tick * r.base_period_s for _, tick, t, _ in log)
    assert r.tick is None


class Plant:
    """x'' = -k x - c x' + u, explicit Euler at the base tick; writes its state to a mailbox."""

    name = "plant"

    def __init__(self, u: Mailbox, y: Mailbox, out: list) -> None:
        self.x = np.array([1.0, 0.0])
        self.u, self.y, self.out = u, y, out

    def step(self, tick: int, t: float) -> None:
        u = self.u.read_at(tick).value
        dx = np.array([self.x[1], -40.0 * self.x[0] - 0.7 * self.x[1] + u + np.sin(7.0 * t)])
        self.x = self.x + 1e-3 * dx
        self.y.write(self.x, tick)
        self.out.append((tick, t, *self.x))


class Controller:
    """PD with an integrator, every 4th tick, from the plant's mailbox."""

    name = "ctl"

    def __init__(self, u: Mailbox, y: Mailbox, out: list) -> None:
        self.i = 0.0
        self.u, self.y, self.out = u, y, out

    def step(self, tick: int, t: float) -> None:
        x = self.y.read_at(tick).value
        self.i += 4e-3 * (0.5 - x[0])
        u = 30.0 * (0.5 - x[0]) - 2.0 * x[1] + 5.0 * self.i
        self.u.write(u, tick)
        self.out.append((tick, t, u, self.i))


def closed_loop(config: ExecutiveConfig) -> tuple[np.ndarray, np.ndarray]:
    u, y = Mailbox("u", 0.0), Mailbox("y", np.zeros(2))
    p_out: list = []
    c_out: list = []
    ex = Executive(config)
    ex.add_task(Plant(u, y, p_out))
    ex.add_task(Controller(u, y, c_out), divisor=4, offset=1)
    r = ex.run(ticks=300)
    assert r.status is RunStatus.COMPLETED
    return np.array(p_out), np.array(c_out)


def test_as_fast_as_possible_is_bit_identical_to_real_time():
    p_rt, c_rt = closed_loop(cfg(realtime=True))
    p_fast, c_fast = closed_loop(cfg(realtime=False))
    assert p_rt.shape == (300, 4) and c_rt.shape == (75, 4)
    assert p_rt.tobytes() == p_fast.tobytes()
    assert c_rt.tobytes() == c_fast.tobytes()
    assert np.ptp(p_rt[:, 2]) > 0.1  # the loop really moved


def test_afap_needs_synchronous_mode():
    with pytest.raises(ValueError, match="synchronous"):
        ExecutiveConfig(realtime=False, mode="multitask")


def test_duration_and_stop_from_a_task():
    log: list = []
    ex = Executive(cfg())
    ex.add_task(Recorder("a", log))
    r = ex.run(duration_s=0.05)
    assert r.status is RunStatus.COMPLETED and ticks_of(log, "a") == list(range(50))

    log.clear()
    ex2 = Executive(cfg(realtime=False))
    ex2.add_task(FunctionTask("stopper", lambda k, t: k == 20 and ex2.request_stop()))
    ex2.add_task(Recorder("b", log))
    r = ex2.run()  # no limit: only the stop request ends it
    assert r.status is RunStatus.STOPPED
    assert r.ticks == 21 and ticks_of(log, "b") == list(range(21))  # tick 20 completes


@pytest.mark.parametrize("mode", ["synchronous", "multitask"])
def test_request_stop_from_another_thread(mode):
    log: list = []
    ex = Executive(cfg(mode=mode))
    ex.add_task(Recorder("a", log))
    ex.add_task(Recorder("b", log), divisor=3)
    results = []
    th = threading.Thread(target=lambda: results.append(ex.run()))
    th.start()
    t_end = time.monotonic() + 10
    while len(log) < 30 and time.monotonic() < t_end:
        time.sleep(0.005)
    assert ex.running
    ex.request_stop()
    th.join(10)
    assert not th.is_alive()
    (r,) = results
    assert r.status is RunStatus.STOPPED
    assert ticks_of(log, "a") == list(range(r.tasks["a"].activations))
    assert not ex.running


def test_stop_before_run_and_reuse():
    log: list = []
    ex = Executive(cfg(realtime=False))
    ex.add_task(Recorder("a", log))
    ex.request_stop()
    r = ex.run(ticks=10)
    assert r.status is RunStatus.STOPPED and log == [] and r.ticks == 0
    r = ex.run(ticks=10)  # the request was consumed by the first run
    assert r.status is RunStatus.COMPLETED and len(log) == 10


class Boom:
    name = "bad"

    def __init__(self, at: int) -> None:
        self.at = at

    def step(self, tick: int, t: float) -> None:
        if tick == self.at:
            raise RuntimeError(f"boom at {tick}")


@pytest.mark.parametrize("mode", ["synchronous", "multitask"])
def test_fault_in_a_task_stops_the_run_and_calls_safe_state(mode):
    log: list = []
    lock = threading.Lock()
    steps = []

    class Counting(Recorder):
        def step(self, tick, t):
            with lock:
                steps.append(tick)
            super().step(tick, t)

    ex = Executive(cfg(mode=mode, realtime=True, trace_capacity=100))
    ex.add_task(Counting("plant", log))
    ex.add_task(Boom(at=8), divisor=2)
    ex.add_task(Counting("after", log))
    safe = []

    def safe_state(status):
        with lock:
            safe.append((status, len(steps)))

    ex.add_safe_state(safe_state)
    r = ex.run(ticks=1000)
    assert r.status is RunStatus.FAULT
    assert r.fault.task == "bad" and r.fault.tick == 8 and r.fault.t == 8 * r.base_period_s
    assert isinstance(r.fault.error, RuntimeError) and "boom at 8" in r.fault.message
    assert "boom at 8" in r.fault.traceback
    assert len(safe) == 1 and safe[0][0] is RunStatus.FAULT
    assert safe[0][1] == len(steps)  # no step ran after the safe state
    assert r.ticks < 1000
    if mode == "synchronous":  # "after" comes after "bad" in tick 8, so it did not run there
        assert ticks_of(log, "after") == list(range(8))
        assert ticks_of(log, "plant") == list(range(9))
    marks = [e for e in r.trace.events() if e["ph"] == "i" and e["name"] == "fault"]
    assert len(marks) == 1 and marks[0]["args"]["tick"] == 8


def test_safe_state_runs_on_every_end_and_its_errors_are_reported():
    calls = []
    ex = Executive(cfg(realtime=False))
    ex.add_task(FunctionTask("a", lambda k, t: None))

    def failing(status):
        raise OSError("dac gone")

    ex.add_safe_state(failing)
    ex.add_safe_state(calls.append)
    r = ex.run(ticks=5)
    assert r.status is RunStatus.COMPLETED and calls == [RunStatus.COMPLETED]
    assert len(r.safe_state_errors) == 1 and "dac gone" in r.safe_state_errors[0]


def test_fault_in_a_boundary_hook():
    ex = Executive(cfg(realtime=False))
    ran = []
    ex.add_task(FunctionTask("a", lambda k, t: ran.append(k)))

    def hook(tick):
        if tick == 3:
            raise ValueError("bad hook")

    ex.add_boundary_hook(hook)
    r = ex.run(ticks=10)
    assert r.status is RunStatus.FAULT and r.fault.tick == 3
    assert r.fault.task.startswith("boundary hook") and ran == [0, 1, 2]


def test_interrupt_still_calls_safe_state():
    calls = []
    ex = Executive(cfg(realtime=False))

    def interrupt(k, t):
        if k == 2:
            raise KeyboardInterrupt

    ex.add_task(FunctionTask("a", interrupt))
    ex.add_safe_state(calls.append)
    with pytest.raises(KeyboardInterrupt):
        ex.run(ticks=10)
    assert calls == [RunStatus.STOPPED]
    assert not ex.running


class Slow:
    """Writes its tick to a mailbox at the end of a step that takes `work_s`."""

    name = "sim"

    def __init__(self, box: Mailbox, work_s: float) -> None:
        self.box, self.work_s = box, work_s

    def step(self, tick, t):
        time.sleep(self.work_s)
        self.box.write(tick, tick)


def test_mailbox_lag_between_tasks():
    # synchronous: the reader after the writer always sees the same tick (lag 0)
    box = Mailbox("theta", 0, initial_tick=-1)
    ex = Executive(cfg(base_rate_hz=100))
    ex.add_task(Slow(box, 0.002))
    ex.add_task(FunctionTask("control", lambda k, t: box.read_at(k)))
    ex.run(ticks=15)
    assert box.lag_summary().histogram == {0: 15}
    # multi-task: the control thread reads while the simulation is still working on the same
    # tick, so it sees the previous one: the lag the thesis saw in §6 becomes visible
    box = Mailbox("theta", 0, initial_tick=-1)
    ex = Executive(cfg(base_rate_hz=100, mode="multitask"))
    ex.add_task(Slow(box, 0.004))
    ex.add_task(FunctionTask("control", lambda k, t: box.read_at(k)))
    r = ex.run(ticks=20)
    assert r.status is RunStatus.COMPLETED
    lag = box.lag_summary()
    assert lag.count == 20 and lag.histogram.get(1, 0) >= 1


def test_bad_task_setup():
    ex = Executive(cfg())
    with pytest.raises(TypeError, match="step"):
        ex.add_task(object())
    ex.add_task(FunctionTask("a", lambda k, t: None))
    with pytest.raises(ValueError, match="already"):
        ex.add_task(FunctionTask("a", lambda k, t: None))
    with pytest.raises(ValueError, match="offset"):
        ex.add_task(FunctionTask("b", lambda k, t: None), divisor=4, offset=4)
    with pytest.raises(ValueError, match="divisor"):
        ex.add_task(FunctionTask("c", lambda k, t: None), divisor=0)
    with pytest.raises(ValueError, match="no tasks"):
        Executive(cfg()).run(ticks=1)


@pytest.mark.parametrize("mode", ["synchronous", "multitask"])
def test_rt_report_matches_what_the_threads_saw(mode):
    before = (os.sched_getscheduler(0), os.sched_getaffinity(0), gc.isenabled())
    cpu = min(os.sched_getaffinity(0))
    seen: dict[str, tuple] = {}

    def probe(name):
        def step(k, t):
            if k == 2:
                seen[name] = (os.sched_getscheduler(0), os.sched_getaffinity(0), gc.isenabled(),
                              locked_memory_kib())
        return FunctionTask(name, step)

    settings = RtSettings(fifo_priority=10, cpus=frozenset({cpu}), mlockall=True,
                          gc_freeze=True, timer_slack_ns=1000)
    ex = Executive(ExecutiveConfig(mode=mode, rt=settings, overrun=CATCH_UP))
    ex.add_task(probe("fast"))
    ex.add_task(probe("slow"), divisor=2)
    r = ex.run(ticks=10)
    assert r.status is RunStatus.COMPLETED
    thread_names = ["executive"] if mode == "synchronous" else ["fast", "slow"]
    assert sorted(r.rt.threads) == sorted(thread_names)
    for task in ("fast", "slow"):
        thread = r.rt.threads["executive" if mode == "synchronous" else task]
        policy, cpus, gc_on, vmlck = seen[task]
        assert thread.sched_fifo.requested
        assert (policy == os.SCHED_FIFO) == thread.sched_fifo.ok
        assert (cpus == {cpu}) == thread.affinity.ok
        assert gc_on == (not r.rt.gc_freeze.ok)
        if vmlck is not None:
            assert (vmlck > 0) == r.rt.mlockall.ok
    if mode == "multitask" and r.rt.threads["fast"].sched_fifo.ok:
        assert "priority 10" in r.rt.threads["fast"].sched_fifo.detail  # rate monotonic
        assert "priority 9" in r.rt.threads["slow"].sched_fifo.detail
    # the calling thread and the process are put back
    assert (os.sched_getscheduler(0), os.sched_getaffinity(0), gc.isenabled()) == before
    assert "SCHED_FIFO" in r.table()


def test_as_fast_as_possible_never_runs_at_real_time_priority():
    seen = []
    ex = Executive(ExecutiveConfig(realtime=False, rt=RtSettings(mlockall=False)))
    ex.add_task(FunctionTask("a", lambda k, t: seen.append(os.sched_getscheduler(0))))
    r = ex.run(ticks=3)
    fifo = r.rt.threads["executive"].sched_fifo
    assert fifo.requested and not fifo.ok and "as fast as possible" in fifo.detail
    assert os.SCHED_FIFO not in seen


def test_a_thread_that_fails_to_set_up_does_not_hang_the_run(monkeypatch):
    import brahma.rt.loops as loops

    real = loops.apply_thread

    def flaky(settings, priority):
        if threading.current_thread().name == "rt:b":
            raise RuntimeError("no such scheduler")
        return real(settings, priority)

    monkeypatch.setattr(loops, "apply_thread", flaky)
    calls = []
    ex = Executive(cfg(mode="multitask"))
    ex.add_task(FunctionTask("a", lambda k, t: None))
    ex.add_task(FunctionTask("b", lambda k, t: None))
    ex.add_safe_state(calls.append)
    r = ex.run(ticks=1000)
    assert r.status is RunStatus.FAULT and r.fault.task == "b"
    assert "no such scheduler" in r.fault.message and calls == [RunStatus.FAULT]
    assert r.tasks["b"].activations == 0 and r.tasks["a"].activations < 1000
