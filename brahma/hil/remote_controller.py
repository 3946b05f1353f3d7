"""The target's side of a rig's controller node (spec §0, §6; thesis Fig. 5.1, 5.2, 5.24).

Classical HIL (H3): the controller runs on a controller node ("control hardware",
`brahma.hil.nodes.controller`). `RemoteController` takes the place of the target's local
controller task: at every controller tick it publishes the IP-Quadrature readings, and at every
base tick it latches the newest DAC codes received onto the simulated IP220 pins, so the node
on the other side sees exactly what the Industry Pack boards carry.

Hybrid HIL (H4): `RigBoardSet` is the target's board set with the physical joints' channels on
device nodes (`brahma.hil.device_board`: the same driver interface), and `HybridCoupling` feeds
each device's measured motor angle into the simulated finger (docs/rig.md, "hybrid coupling").

Protocol with the controller node (keys `brahma/<rig>/<topic>`, bodies of `brahma.wire.schema`):
    SENSORS_TOPIC  "ctl/sensors"   target -> controller  SensorsIn(counts of the m channels);
                                   tick k: the base tick whose plant state the counts show
    COMMANDS_TOPIC "ctl/dac"       controller -> target  DacOut(m codes); tick: the tick k of the
                                   sensor frame it answers
    PARAMS_TOPIC   "ctl/param"     target -> controller  ParamWrite of every change of the
                                   controller's parameters; tick: the tick it took effect at
    ACKS_TOPIC     "ctl/ack"       controller -> target  ParamAck per ParamWrite
    STATUS_TOPIC   "ctl/status"    controller -> target  Status (code `ControllerCode`); the
                                   LINK_REPORT text is the node's receive statistics as JSON
    HEARTBEAT_TOPIC "ctl/heartbeat"
    COMMAND_TOPIC  "command"       START / STOP / RESET / ESTOP (shared with the devices)
    TARGET_STATUS_TOPIC "target/status"  target -> anyone: Status of each watchdog event
                                   (`WatchdogCode`; tick: the tick it happened at)

Watchdog (`CommandWatchdog`, rule in docs/rig.md): with W = rig.watchdog_periods and D the
controller divisor, the outputs go to 0 V at the W D-th on-time base tick after the tick a the
newest command was applied at: at a + W D, W controller periods after the last command took
effect, unless the target itself ran late in between (those ticks are not the controller's).
Policies: "stop" (the default) holds 0 V from the trip until commands return, and halts the
run as a fault if none came for `halt_periods` N more periods (at a + (W + N) D: a dead
controller, not a slow machine); "degrade" holds until commands return, never halting (for
experiments, reported as such). No first command within `first_command_s`, or the target more
than `max_lag_s` behind real time, halts at once under "stop". So does the node's heartbeat
lost: none for `heartbeat_lost_s` of wall time after the first (the node beats every 0.1 s);
under "degrade" that is an event, reported, and the run goes on.
"""

from __future__ import annotations

import enum
import json
import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from brahma.blocks.block import Block, Context
from brahma.blocks.reference import reference_param_specs
from brahma.blocks.servo import declare_servo_ports
from brahma.errors import ConfigError
from brahma.hil.defaults import FIRST_COMMAND_S, HALT_PERIODS, MAX_LAG_S
from brahma.hil.device_board import COMMAND_TOPIC
from brahma.hil.rig_boards import ZERO_CODE, RigBoardSet
from brahma.hil.watchdog import (
    POLICIES,
    CommandWatchdog,
    LagGuard,
    RealtimeLostError,
    TickLateness,
    WatchdogCode,
    WatchdogEvent,
    WatchdogTripError,
)
from brahma.io.counter import CountsUnwrapper
from brahma.io.dac import DacBoard
from brahma.io.encoder import EncoderModel
from brahma.rt.params import ParamServer
from brahma.rt.taps import Tap
from brahma.rt.timing import now_ns
from brahma.wire.link import Link
from brahma.wire.schema import (
    Command,
    CommandCode,
    DacOut,
    Heartbeat,
    NodeState,
    ParamAck,
    ParamWrite,
    SensorsIn,
    Severity,
    Status,
)
from brahma.wire.stats import LatencyRecorder

SENSORS_TOPIC = "ctl/sensors"
COMMANDS_TOPIC = "ctl/dac"
PARAMS_TOPIC = "ctl/param"
ACKS_TOPIC = "ctl/ack"
STATUS_TOPIC = "ctl/status"
HEARTBEAT_TOPIC = "ctl/heartbeat"
TARGET_STATUS_TOPIC = "target/status"  # the target's own reports (watchdog), for any host
HEARTBEAT_LOST_S = 1.0  # no heartbeat from the node for this long: it is lost (10 beats)
REMOTE_TAPS = ("command_tick", "safe_hold")
REMOTE_TAP_UNITS = {"command_tick": "tick", "safe_hold": "flag"}
REMOTE_TAP_DOC = {
    "command_tick": "tick of the sensor frame whose command is on the DAC pins (-1: none yet)",
    "safe_hold": "1 while the outputs are held at 0 V (watchdog or E-stop), else 0",
}



class ControllerCode(enum.IntEnum):
    """Status codes of a controller node."""

    STARTED = 1
    LINK_REPORT = 2  # text: JSON of the node's receive statistics (target -> controller)
    TARGET_LOST = 3  # no sensor frame for the node's timeout: it sent 0 V and stops
    ESTOP = 4
    RESET = 5
    STEP_FAULT = 6  # a sensor frame could not be processed (text says why); 0 V sent
    STOPPED = 7



class RemoteController(Block):
    """The controller block of a target whose controller is a separate node (module doc): the
    ports of the local servo (`brahma.blocks.servo.ServoBlock`), the servo across the link.

    `step` (controller ticks) relays parameter changes, publishes the counts, and outputs the
    target's view of the loop: the angle the counts mean, the error, and the codes and command
    on the pins. `hook(tick)` (a boundary hook, every base tick) latches the newest command
    received onto the DAC pins, runs the watchdog and taps REMOTE_TAPS. `sync_wait_s` > 0:
    after publishing, wait up to that long for the answer, so that the plant's step of the
    same tick uses it (lockstep with the controller node, as the in-process controller; 0: the
    command acts from the first tick after it arrived, as a separate board would)."""

    writes_outputs = True  # the hook latches each command on the pins as it arrives

    def __init__(self, link: Link, boards: RigBoardSet, params: ParamServer,
                 encoder: EncoderModel, add_tap: Callable[[str, tuple[int, ...], str, str], Tap],
                 *, joint_names: tuple[str, ...], initial: Mapping[str, Any],
                 controller_node: int, divisor: int,
                 base_period_s: float, watchdog_periods: int, policy: str = "stop",
                 sync_wait_s: float = 0.0, first_command_s: float = FIRST_COMMAND_S,
                 lateness: TickLateness | None = None, max_lag_s: float = MAX_LAG_S,
                 halt_periods: int = HALT_PERIODS, heartbeat_lost_s: float = HEARTBEAT_LOST_S,
                 clock: Callable[[], int] = now_ns, name: str = "controller") -> None:
        super().__init__(name, divisor)
        declare_servo_ports(  # the servo's parameters (relayed to the node's) and ports
            self, joint_names, initial,
            dac_codes="IP220 codes on the DAC pins (the node's last command applied)",
            measured_angle="joint angles the counts sent to the node mean (theta_m / eta)",
            command="the voltages on the DAC pins")
        # the node's own parameters (its servo's and its reference's): the ones it is sent
        self.relayed = frozenset((*(p.name for p in self.params),
                                  *reference_param_specs(len(joint_names))))
        if policy not in POLICIES:
            raise ConfigError(f"watchdog policy: expected one of {POLICIES}, got {policy!r}")
        if not (0 <= sync_wait_s < 1.0):
            raise ConfigError(f"sync_wait_s: expected 0 <= s < 1, got {sync_wait_s!r}")
        self.link, self.boards, self.param_server = link, boards, params
        self.controller_node = controller_node
        self.policy, self.sync_wait_s = policy, sync_wait_s
        self.divisor, self.base_period_s = divisor, base_period_s
        m = boards.n_joints
        self.m = m
        self.lateness = lateness or TickLateness(base_period_s)
        self.watchdog = CommandWatchdog(  # no real-time limit in a run that is not real time
            watchdog_periods, divisor, max(1, round(first_command_s / base_period_s)),
            base_period_s, None if self.lateness.realtime else float("inf"),
            halt_periods=halt_periods if policy == "stop" else None)
        self.halt_periods = halt_periods
        self.lag = LagGuard(max_lag_s)
        self.rad_per_count = encoder.rad_per_count / encoder.gear_ratio  # joint side
        self._unwrap = CountsUnwrapper(m)
        self._first = True
        self.reference = np.zeros(m)
        self.measured = np.zeros(m)
        self.error = np.zeros(m)
        self.command = np.zeros(m)
        self.codes = np.full(m, ZERO_CODE, dtype=np.int64)  # the codes of the last command
        self.last_tick = -1  # last controller step
        self.tick = -1  # last base tick seen by the hook
        # polled by the hook at every tick (no callback thread competing for the GIL); a
        # synchronous wait (`sync_wait_s`) is woken by the message instead
        self._commands = link.subscribe(COMMANDS_TOPIC, DacOut, queue_size=64,
                                        polled=sync_wait_s <= 0)
        self.acks = link.subscribe(ACKS_TOPIC, ParamAck, queue_size=1024)
        self.status = link.subscribe(STATUS_TOPIC, Status, queue_size=64)
        self._beats = link.subscribe(HEARTBEAT_TOPIC, Heartbeat, queue_size=4, polled=True)
        if not heartbeat_lost_s > 0:
            raise ConfigError(f"heartbeat_lost_s: expected a positive time, got "
                              f"{heartbeat_lost_s!r}")
        self.heartbeat_lost_ns = round(heartbeat_lost_s * 1e9)
        self._beat_seq: int | None = None
        self._beat_ns = 0  # when the newest heartbeat was taken in (wall clock)
        self._beat_lost = False
        self._clock = clock  # wall clock of the heartbeat check (a test's own)
        self._remote_taps = [add_tap(n, (), REMOTE_TAP_UNITS[n], REMOTE_TAP_DOC[n])
                             for n in REMOTE_TAPS]
        # E-stop (`external.target_control`): True holds the outputs at 0 V from this step
        # and the node's servo in reset; set before each step by the task's gate
        self.hold = False
        self._held = False
        self._param_cursor = 0
        # the send stamps of the last sensor frames, for round trips: tick -> stamp_ns
        self._sent: dict[int, int] = {}
        self.rtt = LatencyRecorder()  # sensor frame sent -> its command received (ns)
        self.delay_ticks: dict[int, int] = {}  # applied tick - command tick: count
        self.counts = {"frames_sent": 0, "commands": 0, "commands_late": 0, "bad_commands": 0,
                       "params_relayed": 0, "params_not_relayed": 0, "sync_timeouts": 0}
        self.events: list[dict[str, Any]] = []  # watchdog and E-stop events, as logged
        self.log_event = None  # callable(dict) that records an event in the run log

    # ---- per base tick
    def hook(self, tick: int) -> None:
        self.tick = tick
        newest = None
        while (msg := self._commands.poll()) is not None:
            if newest is None or msg.tick > newest.tick:
                newest = msg
        if newest is not None and newest.tick > self.watchdog.command_tick:
            self._apply(newest, tick)
        event = self.watchdog.check(tick, self.lateness(tick), now_ns())
        if event is not None:
            self._trip(event)
        halt = event is not None and (event.kind == "halt" or (
            event.kind == "no_first_command" and self.policy == "stop"))
        lag = self.lag.check(self.lateness.lag_ns) if self.lateness.realtime else None
        if lag is not None:
            self._lag_event(lag, tick)
        lost = tick % self.divisor == 0 and self._heartbeat_lost(tick)
        self.boards.enforce()
        held = 1.0 if self.boards.inhibited else 0.0
        t = tick * self.base_period_s
        self._remote_taps[0].write(tick, t, float(self.watchdog.command_tick))
        self._remote_taps[1].write(tick, t, held)
        if halt:
            raise WatchdogTripError(self._describe(event))
        if lost and self.policy == "stop":
            raise WatchdogTripError(self.events[-1]["text"])
        if lag == "lag" and self.policy == "stop":
            raise RealtimeLostError(self.events[-1]["text"])

    def _heartbeat_lost(self, tick: int) -> bool:
        """Whether the node's heartbeat was just found lost (module docstring): an event,
        under "stop" 0 V and the run's end."""
        beat, now = self._beats.latest(), self._clock()
        if beat is not None and beat.value.seq != self._beat_seq:
            self._beat_seq, self._beat_ns, self._beat_lost = beat.value.seq, now, False
            return False
        if self._beat_seq is None or self._beat_lost or now - self._beat_ns <= \
                self.heartbeat_lost_ns:
            return False
        self._beat_lost = True
        silent_s = (now - self._beat_ns) * 1e-9
        if self.policy == "stop":
            self.boards.inhibit("heartbeat")
            self.boards.enforce()
        action = ("outputs at 0 V; the run stops" if self.policy == "stop" else
                  "reported; the commands still drive the outputs (degrade)")
        self._record({"kind": "heartbeat_lost", "tick": tick, "policy": self.policy,
                      "action": action,
                      "text": f"watchdog: no heartbeat from the controller node (node "
                              f"{self.controller_node}) for {silent_s:.2f} s (limit "
                              f"{self.heartbeat_lost_ns * 1e-9:g} s) at tick {tick}: {action}"})
        return True

    def _apply(self, msg: Any, tick: int) -> None:
        codes = msg.body.codes
        if len(codes) != self.m:
            self.counts["bad_commands"] += 1
            return
        if self.watchdog.halted:
            return
        arrival = now_ns()
        sent = self._sent.pop(msg.tick, None)
        if sent is not None:
            self.rtt.add(arrival - sent)
        d = tick - msg.tick
        self.delay_ticks[d] = self.delay_ticks.get(d, 0) + 1
        self.counts["commands"] += 1
        if d > self.divisor:
            self.counts["commands_late"] += 1
        event = self.watchdog.fed(tick, msg.tick, arrival)
        if event is not None:
            self.boards.release("watchdog")
            self._record(event.as_dict() | {"policy": self.policy,
                                            "action": "commands again: outputs follow them"})
        self.codes[:] = codes
        self.boards.write_codes(self.codes)

    def _trip(self, event: WatchdogEvent) -> None:
        self.boards.inhibit("watchdog")
        self.boards.enforce()
        if event.kind == "halt" or (event.kind == "no_first_command" and self.policy == "stop"):
            action = "outputs at 0 V; the run stops"
        elif self.policy == "stop":
            action = (f"outputs at 0 V until commands return; the run stops if none comes "
                      f"within {self.halt_periods} more controller periods")
        else:
            action = "outputs at 0 V until commands return"
        self._record(event.as_dict() | {"policy": self.policy, "action": action,
                                        "text": self._describe(event)})

    def _lag_event(self, kind: str, tick: int) -> None:
        lag_ms, limit_ms = self.lateness.lag_ns * 1e-6, self.lag.max_lag_ns * 1e-6
        if kind == "lag":
            self.boards.inhibit("lag")
            self.boards.enforce()
            action = ("outputs at 0 V; the run stops" if self.policy == "stop" else
                      "outputs at 0 V until the target is back within half of it")
            text = (f"real time lost: tick {tick} ran {lag_ms:.1f} ms behind its release "
                    f"(max lag {limit_ms:g} ms); {action}")
        else:
            self.boards.release("lag")
            action = "caught up: outputs follow the commands again"
            text = f"real time back: tick {tick} {lag_ms:.1f} ms behind; {action}"
        self._record({"kind": kind, "tick": tick, "lag_ms": round(lag_ms, 3),
                      "max_lag_ms": limit_ms, "policy": self.policy, "action": action,
                      "text": text})

    def _describe(self, e: WatchdogEvent) -> str:
        W = self.watchdog.limit_ticks // self.divisor
        if e.kind == "no_first_command":
            return (f"watchdog: no command from the controller node (node "
                    f"{self.controller_node}) within {self.watchdog.first_command_ticks} ticks "
                    f"of the start; outputs at 0 V from tick {e.tick}")
        if e.kind == "halt":
            return (f"watchdog: no command from the controller node (node "
                    f"{self.controller_node}) for {W + self.halt_periods} controller periods "
                    f"(W {W} + halt {self.halt_periods}): the last one (tick {e.command_tick}) "
                    f"was applied at tick {e.applied_tick}; the run stops at tick {e.tick}, "
                    f"outputs at 0 V")
        return (f"watchdog: no command from the controller node (node {self.controller_node}) "
                f"for {W} controller periods: the last one (tick {e.command_tick}) was applied "
                f"at tick {e.applied_tick}; outputs at 0 V from tick {e.tick}")

    def _record(self, event: dict[str, Any]) -> None:
        """A watchdog event: in `events`, the run log (`log_event`) and a Status on the link."""
        event = {"kind": "event", "source": "watchdog", **{
            ("event" if k == "kind" else k): v for k, v in event.items()}}
        self.events.append(event)
        if self.log_event is not None:
            self.log_event(event)
        code = {"resume": WatchdogCode.RESUME, "no_first_command": WatchdogCode.NO_FIRST_COMMAND,
                "lag": WatchdogCode.LAG, "lag_end": WatchdogCode.LAG_END}.get(
                    event["event"], WatchdogCode.TRIP)
        trip = code not in (WatchdogCode.RESUME, WatchdogCode.LAG_END)
        self.link.publish(TARGET_STATUS_TOPIC, Status(
            Severity.FAULT if trip else Severity.INFO,
            NodeState.FAULT if trip else NodeState.RUNNING, int(code),
            event.get("text") or event.get("action", "")), tick=event["tick"])

    # ---- per controller tick
    def step(self, ctx: Context, state: None) -> None:
        tick = ctx.tick
        if self.hold != self._held:  # the E-stop latch changed: 0 V now, the servo in reset
            self._held = self.hold
            if self.hold:
                self.boards.inhibit("estop")
                self.boards.enforce()
            else:
                self.boards.release("estop")
            self.send_command(CommandCode.ESTOP if self.hold else CommandCode.RESET)
        self._relay_params(tick)
        counts, ref = ctx.u
        msg = self.link.publish(SENSORS_TOPIC, SensorsIn(tuple(counts.tolist())), tick=tick)
        self._sent[tick] = msg.stamp_ns
        if len(self._sent) > 64:  # commands that never came
            for k in [k for k in self._sent if k < tick - 64 * self.divisor]:
                del self._sent[k]
        self.counts["frames_sent"] += 1
        if self.sync_wait_s > 0:
            self._wait_for(tick)
        # the target's view of the loop
        if self._first:
            self._unwrap.reset(counts)
            self._first = False
        self.reference[:] = ref
        np.multiply(self._unwrap.update(counts), self.rad_per_count, out=self.measured)
        np.subtract(ref, self.measured, out=self.error)
        pins = self.boards.dac_codes()
        self.command[:] = DacBoard.converter.code_to_volts(pins)
        y = ctx.y
        y[0][:] = pins
        y[1][:] = self.measured
        y[2][:] = self.error
        y[3][:] = self.command
        self.last_tick = tick

    def _wait_for(self, tick: int) -> None:
        deadline = time.monotonic() + self.sync_wait_s
        while True:
            msg = self._commands.wait(max(0.0, deadline - time.monotonic()))
            if msg is None:
                self.counts["sync_timeouts"] += 1
                return
            if msg.tick >= tick:
                # newer ones may have queued meanwhile: the hook takes them next tick
                self._apply(msg, tick)
                return

    def _relay_params(self, tick: int) -> None:
        log = self.param_server.change_log
        end = len(log)
        if self._param_cursor < log.first:  # more changes in one period than the log keeps
            self.counts["params_not_relayed"] += log.first - self._param_cursor
        for rec in log[self._param_cursor:end]:
            if rec.name in self.relayed:
                self.link.publish(PARAMS_TOPIC, ParamWrite(rec.name, rec.value), tick=rec.tick)
                self.counts["params_relayed"] += 1
        self._param_cursor = end

    def skip_relayed(self) -> None:
        """Do not relay the changes logged so far (the node got them in the initial sync)."""
        self._param_cursor = len(self.param_server.change_log)

    # ---- run control from other threads
    def send_command(self, code: CommandCode) -> None:
        self.link.publish(COMMAND_TOPIC, Command(code, self.controller_node), tick=self.tick)

    def timing_facts(self) -> dict[str, Any]:
        """The remote loop's part of the run's timing certificate: sensor frame sent -> its
        command received (summary and histogram), the watchdog's deadline and its trips."""
        events = self.watchdog.events
        return {"sensor_to_command": self.rtt.summary() | {"histogram": self.rtt.histogram()},
                "watchdog_deadline_s": self.watchdog.limit_ticks * self.base_period_s,
                "watchdog_trips": sum(e.kind == "trip" for e in events),
                "watchdog_halts": sum(e.kind == "halt" for e in events),
                "lag_holds": sum(e["event"] == "lag" for e in self.events)}

    def summary(self) -> dict[str, Any]:
        """Commands, delays, round trips and the controller -> target stream, JSON-ready."""
        stats = self._commands.stats(self.controller_node)
        return {"counts": dict(self.counts), "rtt": self.rtt.summary(),
                "command_delay_ticks": {str(k): v for k, v in sorted(self.delay_ticks.items())},
                "late_ticks": self.lateness.late_ticks,
                "lag": {"max_lag_ms": self.lag.max_lag_ns * 1e-6,
                        "max_seen_ms": self.lag.max_seen_ns * 1e-6,
                        "events": sum(e["event"] == "lag" for e in self.events)},
                "watchdog": {"limit_ticks": self.watchdog.limit_ticks, "policy": self.policy,
                             "events": [e.as_dict() for e in self.watchdog.events]},
                "controller_to_target": None if stats is None else stats.snapshot()}


def controller_link_report(msg: Any) -> dict[str, Any] | None:
    """The JSON of a controller node's LINK_REPORT status, or None for other statuses."""
    body = msg.body
    if body.code != ControllerCode.LINK_REPORT:
        return None
    try:
        return json.loads(body.text)
    except json.JSONDecodeError:
        return None
