"""The target's guards on a rig's remote controller (docs/rig.md, "watchdog"): the command
watchdog, the lateness of a tick, and the lag guard, with their status codes and errors.

Watchdog (`CommandWatchdog`): with W = rig.watchdog_periods and D the controller divisor, the
outputs go to 0 V at the W D-th on-time base tick after the tick a the newest command was
applied at: at a + W D, W controller periods after the last command took effect, unless the
target itself ran late in between (those ticks are not the controller's). The trip holds 0 V
until commands return. With a halt limit of N periods (the stop policy: `halt_periods`), the
run halts as a fault at the (W + N) D-th: a slow machine's late command costs a 0 V hold, a
dead controller ends the run.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Any

from brahma.errors import BrahmaError, ConfigError
from brahma.rates import BASE_PERIOD_S
from brahma.rt.timing import now_ns

POLICIES = ("stop", "degrade")


class WatchdogCode(enum.IntEnum):
    """Status codes of the target's watchdog (on TARGET_STATUS_TOPIC)."""

    TRIP = 1  # outputs at 0 V: no command for W controller periods (halt: W + N, the run ends)
    RESUME = 2  # commands again (degrade policy): the outputs follow them
    NO_FIRST_COMMAND = 3  # no command at all within the start allowance
    LAG = 4  # outputs at 0 V: the target runs more than the max lag behind real time
    LAG_END = 5  # caught up (degrade policy): the outputs follow the commands again


class WatchdogTripError(BrahmaError):
    """The controller node's commands stopped: the outputs are at 0 V and the run ends."""


class RealtimeLostError(WatchdogTripError):
    """The target fell more than the max lag behind real time: 0 V and the run ends."""



@dataclass
class WatchdogEvent:
    kind: str  # "trip" | "halt" | "resume" | "no_first_command"
    tick: int  # base tick it happened at
    applied_tick: int  # tick the newest command was applied at before it (-1: none)
    command_tick: int  # that command's own tick (-1: none)
    late_ticks: int = 0  # ticks since then that ran late (catch-up) and were not counted

    def as_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "tick": self.tick, "applied_tick": self.applied_tick,
                "command_tick": self.command_tick, "late_ticks": self.late_ticks}


class CommandWatchdog:
    """The target's command watchdog (docs/rig.md). `fed(tick, command_tick)` at each command
    applied; `check(tick, late)` at every base tick returns the event of that tick (a trip, or
    the start timeout) or None. It trips at the W*D-th tick after the newest command's that ran
    on time: a tick run late (the executive catching up after an overrun, faster than real time)
    is not counted, since no command could have arrived for it; with no late tick between, that
    is the tick applied_tick + W*D. A target that stays late cannot put it off for ever: it
    also trips once `hard_limit_s` of real time (default 4 W D base periods) passed since the
    command was applied. After a trip only `fed` re-arms it. `halt_periods` N: a trip not
    re-armed within N more controller periods (counted the same way; real-time limit scaled
    alike) gives a "halt" event: the run ends (None: never, the degrade policy)."""

    def __init__(self, periods: int, divisor: int, first_command_ticks: int,
                 base_period_s: float = BASE_PERIOD_S, hard_limit_s: float | None = None,
                 halt_periods: int | None = None) -> None:
        if periods < 1 or divisor < 1 or first_command_ticks < 1:
            raise ConfigError(f"watchdog: periods, divisor and first_command_ticks must be "
                              f">= 1, got {periods}, {divisor}, {first_command_ticks}")
        if halt_periods is not None and (isinstance(halt_periods, bool) or halt_periods < 1):
            raise ConfigError(f"watchdog: halt_periods must be >= 1 (or None), "
                              f"got {halt_periods!r}")
        self.limit_ticks = periods * divisor
        self.halt_ticks = None if halt_periods is None else (periods + halt_periods) * divisor
        self.first_command_ticks = first_command_ticks
        limit_s = 4 * self.limit_ticks * base_period_s if hard_limit_s is None else hard_limit_s
        self.hard_limit_ns = limit_s * 1e9
        self.halt_limit_ns = None if self.halt_ticks is None else \
            self.hard_limit_ns * self.halt_ticks / self.limit_ticks
        self.halted = False
        self._applied_ns = 0
        self.applied_tick = -1
        self.command_tick = -1
        self.tripped = False
        self.events: list[WatchdogEvent] = []
        self._counted = 0  # on-time ticks since the newest command was applied
        self._late = 0  # late ticks since then
        self._last = -1  # the last tick checked

    def fed(self, tick: int, command_tick: int, now_ns: int = 0) -> WatchdogEvent | None:
        """A command (of `command_tick`) was applied at `tick` (at clock `now_ns`); a "resume"
        event after a trip."""
        event = None
        if self.tripped:
            self.tripped = False
            event = WatchdogEvent("resume", tick, self.applied_tick, self.command_tick,
                                  self._late)
            self.events.append(event)
        self.applied_tick, self.command_tick = tick, command_tick
        self._applied_ns = now_ns
        self._counted = self._late = 0
        return event

    def check(self, tick: int, late: bool = False, now_ns: int = 0) -> WatchdogEvent | None:
        """`late`: this tick runs late; the ticks since the previous check count with it (ticks
        the executive skipped have passed in real time). `now_ns`: the clock of `fed`'s."""
        gap = tick - max(self._last, self.applied_tick)
        self._last = max(self._last, tick)
        if self.halted or (self.tripped and (self.halt_ticks is None or self.applied_tick < 0)):
            return None
        if self.applied_tick < 0:
            if tick < self.first_command_ticks:
                return None
            kind = "no_first_command"
        else:
            if gap > 0:
                if late:
                    self._late += gap
                else:
                    self._counted += gap
            if not self.tripped:
                if (self._counted < self.limit_ticks
                        and now_ns - self._applied_ns < self.hard_limit_ns):
                    return None
                kind = "trip"
            else:  # tripped, with a halt limit
                if (self._counted < self.halt_ticks
                        and now_ns - self._applied_ns < self.halt_limit_ns):
                    return None
                kind = "halt"
                self.halted = True
        self.tripped = True
        event = WatchdogEvent(kind, tick, self.applied_tick, self.command_tick, self._late)
        self.events.append(event)
        return event


class TickLateness:
    """Whether a base tick runs late: more than one base period after its release (the
    executive catching up after an overrun, running ticks faster than real time). Releases are
    estimated as origin + tick P with origin = min(now - tick P) over the run, never after the
    true one. Not real time (`realtime` False: as fast as possible, or slower, in lockstep
    with other nodes) no tick is late. One answer per tick (cached), so the hooks that ask
    agree."""

    def __init__(self, base_period_s: float, realtime: bool = True) -> None:
        self.period_ns = round(base_period_s * 1e9)
        self.realtime = realtime
        self._origin: int | None = None
        self._tick, self._late = -1, False
        self.lag_ns = 0  # how far the last tick asked about ran behind its release
        self.late_ticks = 0

    def __call__(self, tick: int) -> bool:
        if tick == self._tick or not self.realtime:
            return self._late
        origin = now_ns() - tick * self.period_ns
        if self._origin is None or origin < self._origin:
            self._origin = origin
        self.lag_ns = origin - self._origin
        self._tick, self._late = tick, self.lag_ns > self.period_ns
        self.late_ticks += self._late
        return self._late


class LagGuard:
    """Real time lost: the target running more than `max_lag_s` behind its schedule.

    Catching up after an overrun, the executive runs ticks faster than real time while the
    controller node answers in real time, so each command acts on more plant ticks than the
    design assumed: a sustained lag is a longer loop delay, and the loop can go unstable (the
    prototyping rig on two overloaded cores did, at lags of 140 to 250 ms). Past `max_lag_s`
    the outputs go to 0 V ("lag" event); with the degrade policy they follow the commands again
    once the lag is back under half of it ("lag_end"). `max_lag_s` 0: no guard."""

    def __init__(self, max_lag_s: float) -> None:
        if not (math.isfinite(max_lag_s) and max_lag_s >= 0):
            raise ConfigError(f"max lag: expected a number of seconds >= 0, got {max_lag_s!r}")
        self.max_lag_ns = round(max_lag_s * 1e9)
        self.lost = False
        self.max_seen_ns = 0

    def check(self, lag_ns: int) -> str | None:
        """The event of this tick, "lag" or "lag_end", or None."""
        self.max_seen_ns = max(self.max_seen_ns, lag_ns)
        if self.max_lag_ns == 0:
            return None
        if not self.lost and lag_ns > self.max_lag_ns:
            self.lost = True
            return "lag"
        if self.lost and lag_ns <= self.max_lag_ns // 2:
            self.lost = False
            return "lag_end"
        return None


