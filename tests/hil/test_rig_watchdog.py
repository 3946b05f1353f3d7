"""The target's command watchdog and remote controller task, in process: the watchdog rule in
ticks (late ticks not counted), both policies, the E-stop hold, the parameter relay and the
target's view of the loop. A stand-in link (one piece under test: `RemoteController`) feeds the
commands; the real link and processes are in test_rig_lockstep.py and test_rig_kill.py."""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest
from helpers.blocks import BlockHarness
from hypothesis import given, settings
from hypothesis import strategies as st

from brahma.errors import ConfigError
from brahma.hil.remote_controller import PARAMS_TOPIC, SENSORS_TOPIC, RemoteController
from brahma.hil.rig_boards import ZERO_CODE, RigBoardSet
from brahma.hil.scenario import Scenario, reference_of
from brahma.hil.target_params import default_values, param_specs
from brahma.hil.watchdog import (
    CommandWatchdog,
    LagGuard,
    RealtimeLostError,
    TickLateness,
    WatchdogTripError,
)
from brahma.io.encoder import EncoderModel
from brahma.rt import ParamServer, TapSet
from brahma.rt.ports import Sample
from brahma.wire.schema import CommandCode, DacOut, ParamWrite, SensorsIn

M, D, W = 4, 4, 2
JOINTS = ("IV_theta3", "IV_theta4", "IV_theta5", "IV_theta6")


# ----------------------------------------------------------------------------- watchdog rule

def test_trips_w_periods_after_the_last_command_was_applied():
    wd = CommandWatchdog(W, D, first_command_ticks=100)
    for t in range(0, 20):
        if t % D == 1:  # a command for tick t-1 applied one tick later
            wd.fed(t, t - 1)
        assert wd.check(t) is None
    # commands stop: the last one (of tick 16) was applied at tick 17
    events = [(t, wd.check(t)) for t in range(20, 40)]
    trips = [(t, e) for t, e in events if e is not None]
    assert len(trips) == 1
    t, e = trips[0]
    assert t == 17 + W * D and (e.kind, e.applied_tick, e.command_tick) == ("trip", 17, 16)
    assert wd.tripped


def test_a_halt_limit_gives_a_halt_event_n_periods_after_the_trip():
    wd = CommandWatchdog(W, D, first_command_ticks=100, halt_periods=3)
    wd.fed(10, 9)
    events = [e for t in range(11, 60) if (e := wd.check(t)) is not None]
    assert [(e.kind, e.tick) for e in events] == [("trip", 10 + W * D), ("halt", 10 + 5 * D)]
    assert wd.halted
    with pytest.raises(ConfigError, match="halt_periods"):
        CommandWatchdog(W, D, first_command_ticks=100, halt_periods=0)


def test_late_ticks_are_not_counted():
    wd = CommandWatchdog(W, D, first_command_ticks=100)
    wd.fed(10, 8)
    late = {12, 13, 14}  # the target caught up over these (in no time: now_ns stays 0)
    trip = next(t for t in range(11, 40) if wd.check(t, late=t in late) is not None)
    assert trip == 10 + W * D + len(late)
    assert wd.events[-1].late_ticks == len(late)


def test_a_target_that_stays_late_still_trips_in_real_time():
    wd = CommandWatchdog(W, D, first_command_ticks=100, base_period_s=1e-3)
    wd.fed(10, 8, now_ns=0)
    ms = 1_000_000
    # every tick late (the target never catches up), real time going on at 1 ms per tick
    trip = next(t for t in range(11, 200)
                if wd.check(t, late=True, now_ns=(t - 10) * ms) is not None)
    assert trip == 10 + 4 * W * D  # the hard limit: 4 W D base periods of real time
    assert wd.events[-1].late_ticks == 4 * W * D


def test_no_first_command_and_resume():
    wd = CommandWatchdog(W, D, first_command_ticks=50)
    assert all(wd.check(t) is None for t in range(50))
    e = wd.check(50)
    assert e is not None and e.kind == "no_first_command" and e.applied_tick == -1
    assert wd.check(51) is None  # one event per trip
    r = wd.fed(60, 59)
    assert r is not None and r.kind == "resume" and not wd.tripped
    assert wd.check(60 + W * D - 1) is None and wd.check(60 + W * D).kind == "trip"


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(0, 3), min_size=1, max_size=60), st.integers(1, 3))
def test_never_trips_while_commands_come_in_time(gaps, periods):
    """Commands at most W*D - 1 ticks apart never trip it; a gap of W*D always does."""
    wd = CommandWatchdog(periods, D, first_command_ticks=10)
    t = 0
    wd.fed(0, 0)
    for g in gaps:
        step = 1 + g * (periods * D - 1) // 3  # 1 .. W*D - 1
        for k in range(t + 1, t + step):
            assert wd.check(k) is None
        t += step
        wd.fed(t, t)
        assert wd.check(t) is None
    trip = next(k for k in range(t + 1, t + 100) if wd.check(k) is not None)
    assert trip == t + periods * D


def test_bad_arguments():
    with pytest.raises(ConfigError, match="watchdog"):
        CommandWatchdog(0, D, 10)


def test_lateness_estimate():
    late = TickLateness(1e-3)
    assert late(0) is False
    # ticks that run early (faster than real time) are never late
    assert not any(late(k) for k in range(1, 50))
    time.sleep(0.01)  # ~10 base periods behind now
    assert late(50) is True and late(50) is True and late.late_ticks == 1  # one per tick
    slow = TickLateness(1e-3, realtime=False)  # lockstep, slower than real time
    slow(0)
    time.sleep(0.01)
    assert slow(1) is False


# ----------------------------------------------------------------------------- remote controller

@dataclass
class Msg:
    body: Any
    tick: int
    seq: int = 0
    stamp_ns: int = 0
    node_id: int = 2


class FakeInbox:
    def __init__(self) -> None:
        self.q: deque = deque()
        self.newest: Msg | None = None  # what `latest` shows (a polled inbox's newest)

    def poll(self):
        return self.q.popleft() if self.q else None

    def latest(self):
        return None if self.newest is None else Sample(self.newest, self.newest.tick,
                                                       self.newest.seq)

    def wait(self, timeout_s):
        return self.poll()

    def drain(self):
        out = list(self.q)
        self.q.clear()
        return out

    def stats(self, node):
        return None


class FakeLink:
    """Records what is published; `inboxes[topic]` feed the task."""

    def __init__(self) -> None:
        self.inboxes: dict[str, FakeInbox] = {}
        self.sent: list[tuple[str, Any, int]] = []

    def subscribe(self, topic, kind=None, *, callback=None, queue_size=None, polled=False):
        return self.inboxes.setdefault(topic, FakeInbox())

    def publish(self, topic, body, *, tick):
        self.sent.append((topic, body, tick))
        return Msg(body, tick, len(self.sent), 0)


def make(policy="stop", first_command_s=1.0, lateness=None, max_lag_s=0.1, clock=None):
    """A remote controller on a fake link; its ticks are the test's, not the wall clock's (the
    default lateness is not real time: a pause of this process on a loaded machine must not
    make a tick "late")."""
    lateness = lateness or TickLateness(1e-3, realtime=False)
    link = FakeLink()
    encoder = EncoderModel(500, 4, 19.0)
    boards = RigBoardSet(M, encoder)
    boards.bring_up()
    params = ParamServer()
    initial = default_values(Scenario(fingers="IV"), JOINTS, np.zeros((M, 3 * M)))
    for name, spec in param_specs(M).items():
        params.declare(name, spec, initial[name])
    taps = TapSet()

    def add_tap(name, shape, unit, doc):
        return taps.add(name, shape, capacity=4096)

    rc = RemoteController(link, boards, params, encoder, add_tap, joint_names=JOINTS,
                          initial=initial, controller_node=2,
                          divisor=D, base_period_s=1e-3, watchdog_periods=W, policy=policy,
                          first_command_s=first_command_s, lateness=lateness,
                          max_lag_s=max_lag_s, **({} if clock is None else {"clock": clock}))
    rc.harness = BlockHarness(rc, params, 1e-3)  # the target's controller task, by hand
    return rc, link, boards, taps, params


def step(rc, t):
    """The controller step as the target's diagram runs it: the counts and the reference in."""
    rc.harness.step(t, rc.boards.read_counts(),
                    reference_of(rc.param_server.snapshot(), t * 1e-3))


def tick(rc, link, t, answer, codes=3000):
    """One base tick as the executive runs it: the hook, then (controller ticks) the step;
    `answer`: the node's command for frame t-1 arrives before tick t."""
    if answer and t >= 1 and (t - 1) % D == 0:
        link.inboxes["ctl/dac"].q.append(Msg(DacOut((codes,) * M), t - 1))
    rc.hook(t)
    if t % D == 0:
        step(rc, t)


def test_commands_reach_the_pins_and_the_sensor_frames_go_out():
    rc, link, boards, taps, _ = make()
    for t in range(0, 40):
        tick(rc, link, t, answer=True)
    frames = [(b, k) for topic, b, k in link.sent if topic == SENSORS_TOPIC]
    assert [k for _, k in frames] == list(range(0, 40, D))
    assert all(isinstance(b, SensorsIn) and len(b.counts) == M for b, _ in frames)
    assert np.all(boards.dac_codes() == 3000)
    assert rc.counts["commands"] == 10 and rc.delay_ticks == {1: 10}
    ct = taps["command_tick"].read_since(0)
    assert ct.values[ct.ticks == 2][0] == 0 and ct.values[ct.ticks == 39][0] == 36
    assert taps["safe_hold"].read_since(0).values.max() == 0


def test_stop_policy_holds_0v_at_the_trip_and_ends_the_run_n_periods_later():
    rc, link, boards, taps, _ = make("stop")
    for t in range(0, 21):
        tick(rc, link, t, answer=True)
    assert np.all(boards.dac_codes() == 3000)
    applied = rc.watchdog.applied_tick  # 17: the command of tick 16
    N = rc.halt_periods
    with pytest.raises(WatchdogTripError, match="the run stops at tick") as exc:
        for t in range(21, 100):
            tick(rc, link, t, answer=False)
            if t >= applied + W * D:  # the trip: 0 V from here, the run goes on for now
                assert np.all(boards.dac_codes() == ZERO_CODE), t
    halt = int(str(exc.value).split("the run stops at tick ")[1].split(",")[0])
    assert halt == applied + (W + N) * D
    trip = applied + W * D
    hold = taps["safe_hold"].read_since(0)
    assert hold.values[hold.ticks == trip][0] == 1 and hold.values[hold.ticks < trip].max() == 0
    assert [e["event"] for e in rc.events] == ["trip", "halt"]
    assert rc.events[0]["tick"] == trip and rc.events[0]["applied_tick"] == applied
    assert f"within {N} more controller periods" in rc.events[0]["action"]
    status = [(b, k) for topic, b, k in link.sent if topic == "target/status"]
    assert [k for _, k in status] == [trip, halt] and all(b.code == 1 for b, _ in status)
    assert f"from tick {trip}" in status[0][0].text


def test_stop_policy_resumes_when_a_late_command_comes_before_the_halt():
    # a slow machine: commands 3 periods late (past W = 2, within W + N), then on time again
    rc, link, boards, _, _ = make("stop")
    for t in range(0, 21):
        tick(rc, link, t, answer=True)
    for t in range(21, 17 + 3 * D + 1):
        tick(rc, link, t, answer=False)
    assert rc.watchdog.tripped and np.all(boards.dac_codes() == ZERO_CODE)
    for t in range(17 + 3 * D + 1, 80):
        tick(rc, link, t, answer=True, codes=2500)  # no WatchdogTripError
    assert not rc.watchdog.tripped and np.all(boards.dac_codes() == 2500)
    assert [e["event"] for e in rc.events] == ["trip", "resume"]


def test_degrade_policy_holds_0v_and_resumes_with_the_commands():
    rc, link, boards, taps, _ = make("degrade")
    for t in range(0, 21):
        tick(rc, link, t, answer=True)
    for t in range(21, 41):
        tick(rc, link, t, answer=False)
        if t >= 17 + W * D:
            assert np.all(boards.dac_codes() == ZERO_CODE), t
    assert rc.watchdog.tripped
    for t in range(41, 50):
        tick(rc, link, t, answer=True, codes=2500)
    assert not rc.watchdog.tripped and np.all(boards.dac_codes() == 2500)
    kinds = [e["event"] for e in rc.events]
    assert kinds == ["trip", "resume"]
    hold = taps["safe_hold"].read_since(0)
    assert hold.values[(hold.ticks >= 25) & (hold.ticks < 41)].min() == 1
    assert hold.values[hold.ticks >= 42].max() == 0


def test_estop_hold_and_relay():
    rc, link, boards, _, _ = make()
    for t in range(0, 12):
        tick(rc, link, t, answer=True)
    rc.hold = True
    tick(rc, link, 12, answer=True)  # a controller tick: the hold takes effect here
    assert np.all(boards.dac_codes() == ZERO_CODE)
    for t in range(13, 30):
        tick(rc, link, t, answer=True)
        assert np.all(boards.dac_codes() == ZERO_CODE)
    rc.hold = False
    for t in range(30, 40):
        tick(rc, link, t, answer=True)
    assert np.all(boards.dac_codes() == 3000)
    cmds = [b.command for topic, b, _ in link.sent if topic == "command"]
    assert cmds == [CommandCode.ESTOP, CommandCode.RESET]


def test_parameter_changes_are_relayed_with_their_tick():
    rc, link, _, _, params = make()
    params.request("reference.t0", 1.25)
    params.apply_pending(7)
    for t in range(0, 12):
        tick(rc, link, t, answer=True)
    relayed = [(b, k) for topic, b, k in link.sent if topic == PARAMS_TOPIC]
    assert len(relayed) == 1
    body, k = relayed[0]
    assert isinstance(body, ParamWrite) and body.name == "reference.t0" and k == 7
    assert float(body.value) == 1.25


def test_a_command_of_the_wrong_size_is_not_applied():
    rc, link, boards, _, _ = make()
    rc.hook(0)
    step(rc, 0)
    link.inboxes["ctl/dac"].q.append(Msg(DacOut((3000,) * (M + 1)), 0))
    rc.hook(1)
    assert rc.counts["bad_commands"] == 1 and np.all(boards.dac_codes() == ZERO_CODE)


# ----------------------------------------------------------------------------- lag guard

def test_lag_guard_thresholds():
    g = LagGuard(0.1)
    assert [g.check(round(x * 1e6)) for x in (5, 99, 101, 120, 51, 50, 99, 101)] == \
        [None, None, "lag", None, None, "lag_end", None, "lag"]
    assert g.max_seen_ns == 120_000_000
    off = LagGuard(0)
    assert off.check(10**12) is None and off.max_seen_ns == 10**12
    for bad in (-1, float("nan"), float("inf")):
        with pytest.raises(ConfigError, match="max lag"):
            LagGuard(bad)


def test_lateness_reports_the_lag(monkeypatch):
    clock = [0]
    monkeypatch.setattr("brahma.hil.watchdog.now_ns", lambda: clock[0])
    late = TickLateness(1e-3)
    for k in range(10):
        clock[0] = k * 1_000_000 + 200_000 * (k % 2)  # jitter under a period: on time
        assert late(k) is False
    clock[0] = 10 * 1_000_000 + 35_000_000  # tick 10, 35 ms behind its release
    assert late(10) is True and late.lag_ns == 35_000_000


class StandInLateness:
    """The lag the target's ticks run at, as the test sets it."""

    realtime = True
    late_ticks = 0

    def __init__(self) -> None:
        self.lag_ns = 0

    def __call__(self, tick: int) -> bool:
        return self.lag_ns > 1_000_000


def test_degrade_policy_holds_0v_while_the_target_lags_and_resumes_when_caught_up():
    lag = StandInLateness()
    rc, link, boards, taps, _ = make("degrade", lateness=lag)
    for t in range(0, 20):
        tick(rc, link, t, answer=True)
    assert np.all(boards.dac_codes() == 3000)
    lag.lag_ns = 150_000_000  # catching up, commands still coming: the watchdog is fed
    for t in range(20, 40):
        tick(rc, link, t, answer=True)
        assert np.all(boards.dac_codes() == ZERO_CODE), t
        if t == 30:
            lag.lag_ns = 60_000_000  # better, not yet within half of the 100 ms
    assert not rc.watchdog.tripped
    lag.lag_ns = 20_000_000
    for t in range(40, 50):
        tick(rc, link, t, answer=True, codes=2500)
    assert np.all(boards.dac_codes() == 2500)
    assert [(e["event"], e["tick"]) for e in rc.events] == [("lag", 20), ("lag_end", 40)]
    assert rc.events[0]["lag_ms"] == 150.0 and "real time lost" in rc.events[0]["text"]
    hold = taps["safe_hold"].read_since(0)
    assert hold.values[(hold.ticks >= 20) & (hold.ticks < 40)].min() == 1
    assert hold.values[(hold.ticks < 20) | (hold.ticks > 40)].max() == 0
    codes = [b.code for topic, b, _ in link.sent if topic == "target/status"]
    assert codes == [4, 5]  # WatchdogCode.LAG, LAG_END
    summary = rc.summary()["lag"]
    assert summary == {"max_lag_ms": 100.0, "max_seen_ms": 150.0, "events": 1}


def test_stop_policy_ends_the_run_at_0v_when_the_target_lags():
    lag = StandInLateness()
    rc, link, boards, _, _ = make("stop", lateness=lag)
    for t in range(0, 20):
        tick(rc, link, t, answer=True)
    lag.lag_ns = 101_000_000
    with pytest.raises(RealtimeLostError, match=r"101\.0 ms behind its release"):
        tick(rc, link, 20, answer=True)
    assert np.all(boards.dac_codes() == ZERO_CODE)


def test_no_guard_when_not_in_real_time():
    lag = StandInLateness()
    lag.realtime = False
    rc, link, boards, _, _ = make("stop", lateness=lag)
    lag.lag_ns = 10**9
    for t in range(0, 20):
        tick(rc, link, t, answer=True)
    assert np.all(boards.dac_codes() == 3000) and rc.events == []


@pytest.mark.parametrize("policy", ["stop", "degrade"])
def test_a_lost_heartbeat_halts_under_stop_and_is_reported_under_degrade(policy):
    """Commands keep coming (a slow machine would look so), but the node's heartbeat stops:
    under "stop" the run ends at 0 V once none came for heartbeat_lost_s (the test's clock)."""
    now = [0]
    rc, link, boards, _, _ = make(policy, clock=lambda: now[0])
    beats = link.inboxes["ctl/heartbeat"]
    lost_at = None
    for t in range(0, 2000):
        now[0] = t * 1_000_000  # 1 ms per tick
        if t < 500 and t % 100 == 0:  # a beat every 0.1 s, then none
            beats.newest = Msg(None, t, seq=t // 100)
        try:
            tick(rc, link, t, answer=True)
        except WatchdogTripError as e:
            lost_at = t
            assert "no heartbeat from the controller node (node 2) for 1.00 s" in str(e)
            break
    events = [e for e in rc.events if e["event"] == "heartbeat_lost"]
    assert len(events) == 1
    # the last beat at tick 400 (0.4 s); lost at the first controller tick more than 1 s on
    assert events[0]["tick"] == 1404
    if policy == "stop":
        assert lost_at == 1404 and np.all(boards.dac_codes() == ZERO_CODE)
        assert "outputs at 0 V; the run stops" in events[0]["text"]
    else:
        assert lost_at is None and np.all(boards.dac_codes() == 3000)  # commands drive
        assert "reported" in events[0]["text"]


def test_no_heartbeat_yet_is_not_a_lost_one():
    now = [0]
    rc, link, _, _, _ = make("stop", clock=lambda: now[0])
    for t in range(0, 3000):
        now[0] = t * 1_000_000
        tick(rc, link, t, answer=True)
    assert not [e for e in rc.events if e["event"] == "heartbeat_lost"]
