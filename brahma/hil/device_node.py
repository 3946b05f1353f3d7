"""The device node: a separate process that plays one physical Maxon motor with its encoder on
the rig's network (spec §0 hybrid HIL, §7 H2/H4; thesis Fig. 5.24-5.26). The target reaches it
through `brahma.io.device_board` (the same board ABCs as a real IP220 / IP-Quadrature); the
protocol (topics, sync frames, status codes) is described there.

Two modes:
- "free": the motor runs on the node's own clock, a periodic loop at `period_s` with absolute
  deadlines (`brahma.rt.timing`: CLOCK_MONOTONIC on Linux), not synchronized to the target.
  Each tick k it advances the model to t0 + k*period with the voltage latched before (zero-order
  hold), publishes the count, then takes the newest DAC frame. Late ticks are skipped and the
  model advances over the real elapsed time, as a physical motor would. Its watchdog: no DAC
  frame for `watchdog_s` disables the amplifier (0 V at the armature), as an amplifier's enable
  line would; the next frame re-enables it. Before the first frame the amplifier is disabled.
- "lockstep" (H2: one controller drives the simulated and the device motor in step): each DAC
  frame advances the model by exactly one period and is answered by one SensorsIn with the
  frame's tick: the count at the end of that period. Sync frames (negative tick) are answered
  with the current reading, without advancing.

Every message carries FLAG_SIMULATED: the node is a stand-in, and its data says so (a node
reading a real motor would not set it). Both modes publish a heartbeat every `heartbeat_s`
(READY, RUNNING while the amplifier is enabled, ESTOP, FAULT) and Status reports
(`DeviceCode`; a status's tick is that of the last sample sent before it). Commands: STOP ends
the run (exit 0; a JSON summary on stdout), ESTOP disables the amplifier until RESET, RESET puts
the motor back at rest at count 0, START is accepted and ignored. With `idle_timeout_s` > 0, a
node that received no DAC frame and no command for that long exits 3, so no orphan stays behind.
"""

from __future__ import annotations

import dataclasses
import json
import math
import signal
import sys
import threading
import time
from dataclasses import dataclass
from typing import Any, TextIO

from brahma.errors import ConfigError
from brahma.hil import device_model as dm
from brahma.hil.link import Link
from brahma.hil.schema import (
    Command,
    CommandCode,
    DacOut,
    Heartbeat,
    Message,
    NodeState,
    SensorsIn,
    Severity,
    Status,
    commands_for,
)
from brahma.io.counter import to_signed
from brahma.io.dac import DacBoard
from brahma.io.device_board import (
    COMMAND_TOPIC,
    DAC_TOPIC,
    MODES,
    DeviceCode,
    heartbeat_topic,
    sensors_topic,
    status_topic,
)
from brahma.rt.stats import TimingRecorder
from brahma.rt.timing import now_ns, wait_until

EXIT_OK, EXIT_IDLE = 0, 3
_OVERRUN_REPORT_NS = 1_000_000_000  # at most one overrun status per second


@dataclass(frozen=True)
class NodeConfig:
    node_id: int
    channel: int  # the device channel: its code in the DAC frame (0..15) and its topics
    rig: str = "default"
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    mode: str = "free"
    period_s: float = 1e-3
    watchdog_s: float = 0.1
    heartbeat_s: float = 0.05
    idle_timeout_s: float = 0.0  # 0: never
    spin_s: float = 0.0  # busy-wait before each deadline (free mode)

    def __post_init__(self) -> None:
        n = DacBoard.n_channels
        if not isinstance(self.channel, int) or not 0 <= self.channel < n:
            raise ConfigError(f"channel {self.channel!r}: expected a DAC channel 0..{n - 1}")
        if self.mode not in MODES:
            raise ConfigError(f"mode {self.mode!r}: expected one of {MODES}")
        if not (math.isfinite(self.period_s) and 1e-4 <= self.period_s <= 0.1):
            raise ConfigError(f"period_s {self.period_s!r}: expected 0.0001..0.1 s")
        for name in ("watchdog_s", "heartbeat_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"{name} {v!r}: expected a positive number of seconds")
        if not (self.idle_timeout_s >= 0 and 0 <= self.spin_s < self.period_s):
            raise ConfigError(f"idle_timeout_s {self.idle_timeout_s!r} must be >= 0 and spin_s "
                              f"{self.spin_s!r} in 0..period_s")


class DeviceNode:
    """One device on the link. `run` blocks until STOP, `stop` or the idle timeout."""

    def __init__(self, model: dm.DeviceModel, state: dm.DeviceState, config: NodeConfig,
                 link: Link | None = None) -> None:
        self.model, self.state, self.config = model, state, config
        self._owns_link = link is None
        self.link = link or Link.open(config.node_id, rig=config.rig, listen=config.listen,
                                      connect=config.connect, simulated=True)
        k = config.channel
        self._dac = self.link.subscribe(DAC_TOPIC, DacOut, queue_size=1024)
        self._commands = self.link.subscribe(COMMAND_TOPIC, Command)
        self._sensors_topic, self._status_topic = sensors_topic(k), status_topic(k)
        self._heartbeat_topic = heartbeat_topic(k)
        self.recorder = TimingRecorder(1 << 16)
        self.counts = {"ticks": 0, "frames": 0, "sync_frames": 0, "replies": 0, "bad_frames": 0,
                       "watchdog_trips": 0, "commands": 0}
        self._estop = False
        self._fault = False
        self._tripped = False
        self._beat = 0
        self._last_activity = now_ns()
        self._reading = (0, 0)
        self._tick = -1  # tick of the last sample published: a status follows that sample
        self._sample()

    # --- pieces shared by both modes
    def _sample(self) -> None:
        """Read the sensors once per state time (sync replies repeat it: no extra noise)."""
        if not self.state.finite:
            if not self._fault:
                self._fault = True
                dm.set_enabled(self.state, False)
                self._report(Severity.FAULT, DeviceCode.MODEL_FAULT,
                             "device model state is not finite; amplifier disabled until RESET")
            return
        count = int(to_signed(dm.read_counts(self.model, self.state)))
        self._reading = (count, dm.read_current_code(self.model, self.state))

    def _publish_sensors(self, tick: int) -> None:
        c, a = self._reading
        self.link.publish(self._sensors_topic, SensorsIn((c,), (a,)), tick=tick)

    def _report(self, severity: Severity, code: DeviceCode, text: str) -> None:
        self.link.publish(self._status_topic, Status(severity, self._node_state(), int(code),
                                                     text), tick=self._tick)

    def _node_state(self) -> NodeState:
        if self._estop:
            return NodeState.ESTOP
        if self._fault:
            return NodeState.FAULT
        return NodeState.RUNNING if self.state.enabled else NodeState.READY

    def _heartbeat(self) -> None:
        self.link.publish(self._heartbeat_topic, Heartbeat(self._node_state()), tick=self._beat)
        self._beat += 1

    def _latch(self, msg: Message) -> bool:
        """Latch this channel's code from a DAC frame; False (amplifier off) for a bad frame,
        during ESTOP or after a model fault."""
        codes = msg.body.codes
        k = self.config.channel
        if len(codes) <= k:
            self.counts["bad_frames"] += 1
            dm.set_enabled(self.state, False)
            if self.counts["bad_frames"] == 1:
                self._report(Severity.WARNING, DeviceCode.BAD_FRAME,
                             f"DAC frame from node {msg.node_id} has {len(codes)} codes; "
                             f"channel {k} needs at least {k + 1}; amplifier disabled")
            return False
        if self._estop or self._fault:
            return False
        dm.set_dac_code(self.model, self.state, codes[k])
        return True

    def _handle_commands(self) -> bool:
        """Apply pending commands; False when the node must stop."""
        for cmd in commands_for(self._commands, self.link.node_id):
            self.counts["commands"] += 1
            self._last_activity = now_ns()
            if cmd == CommandCode.STOP:
                return False
            if cmd == CommandCode.ESTOP:
                self._estop = True
                dm.set_enabled(self.state, False)
                self._report(Severity.FAULT, DeviceCode.ESTOP, "emergency stop: amplifier "
                             "disabled until RESET")
            elif cmd == CommandCode.RESET:
                fresh = dm.initial_state(self.model)
                fresh.rng = self.state.rng  # the noise stream continues
                self.state = fresh
                self._estop = self._fault = self._tripped = False
                self._sample()
                self._report(Severity.INFO, DeviceCode.RESET, "reset: motor at rest, count 0")
        return True

    def _idle(self, now: int) -> bool:
        limit = self.config.idle_timeout_s
        return limit > 0 and now - self._last_activity > limit * 1e9

    # --- the two loops
    def run(self, stop: threading.Event | None = None) -> int:
        """Run until STOP (or `stop` set): EXIT_OK; or the idle timeout: EXIT_IDLE."""
        stop = stop or threading.Event()
        self._report(Severity.INFO, DeviceCode.STARTED,
                     f"device node {self.link.node_id} on channel {self.config.channel}: "
                     f"{self.config.mode} mode, unit {self.model.unit}, load "
                     f"{self.model.load.name}")
        loop = self._run_free if self.config.mode == "free" else self._run_lockstep
        return loop(stop)

    def _run_free(self, stop: threading.Event) -> int:
        cfg = self.config
        P = round(cfg.period_s * 1e9)
        spin = round(cfg.spin_s * 1e9)
        watchdog = round(cfg.watchdog_s * 1e9)
        beat_ns = round(cfg.heartbeat_s * 1e9)
        next_beat = 0
        rec = self.recorder
        last_frame_ns: int | None = None
        next_overrun_report = 0
        t0 = now_ns()
        k = k_prev = 0
        while not stop.is_set():
            release = t0 + k * P
            if wait_until(release, spin, stop) < release:
                break
            start = now_ns()
            if k > k_prev:
                dm.advance(self.model, self.state, (k - k_prev) * cfg.period_s)
                self._sample()
            self._publish_sensors(k)
            self._tick = k
            self.counts["ticks"] += 1
            frame = None
            while (m := self._dac.poll()) is not None:
                if m.tick >= 0:
                    frame = m if frame is None or m.seq > frame.seq else frame  # the newest
                else:
                    self.counts["sync_frames"] += 1
            if frame is not None:
                self.counts["frames"] += 1
                self._last_activity = start
                if self._latch(frame):
                    last_frame_ns = start
                    if self._tripped:
                        self._tripped = False
                        self._report(Severity.INFO, DeviceCode.RESUMED,
                                     "DAC frames again: amplifier enabled")
            elif (self.state.enabled and last_frame_ns is not None
                  and start - last_frame_ns > watchdog):
                dm.set_enabled(self.state, False)
                self._tripped = True
                self.counts["watchdog_trips"] += 1
                self._report(Severity.WARNING, DeviceCode.WATCHDOG,
                             f"no DAC frame for {cfg.watchdog_s} s: amplifier disabled (0 V)")
            if not self._handle_commands():
                return EXIT_OK
            if start >= next_beat:
                self._heartbeat()
                next_beat = start + beat_ns
            if self._idle(start):
                return self._idle_exit()
            end = now_ns()
            rec.add(end - start, start - release)
            rec.deadline(end > release + P)
            k_prev, k = k, k + 1
            due = (now_ns() - t0) // P  # the latest tick whose release has passed
            if due >= k:
                rec.skipped += due + 1 - k
                k = due + 1
                if end >= next_overrun_report:
                    next_overrun_report = end + _OVERRUN_REPORT_NS
                    self._report(Severity.WARNING, DeviceCode.OVERRUN,
                                 f"own loop late: {rec.overruns} overruns, {rec.skipped} "
                                 f"periods skipped so far (the model follows real time)")
        return EXIT_OK

    def _run_lockstep(self, stop: threading.Event) -> int:
        cfg = self.config
        rec = self.recorder
        beat_ns = round(cfg.heartbeat_s * 1e9)
        next_beat = now_ns()
        while not stop.is_set():
            m = self._dac.wait(max(0.0, (next_beat - now_ns()) * 1e-9))
            while m is not None:
                start = time.monotonic_ns()  # the link's clock, as the frame's stamp
                self._last_activity = start
                if m.tick < 0:
                    self.counts["sync_frames"] += 1
                else:
                    self.counts["frames"] += 1
                    self._latch(m)
                    dm.advance(self.model, self.state, cfg.period_s)
                    self._sample()
                    self.counts["ticks"] += 1
                self._publish_sensors(m.tick)
                self._tick = m.tick
                self.counts["replies"] += 1
                rec.add(time.monotonic_ns() - start, start - m.stamp_ns)
                m = self._dac.poll()
            if not self._handle_commands():
                return EXIT_OK
            now = now_ns()
            if now >= next_beat:
                self._heartbeat()
                next_beat = now + beat_ns
            if self._idle(now):
                return self._idle_exit()
        return EXIT_OK

    def _idle_exit(self) -> int:
        print(f"brahma device: node {self.link.node_id}: no DAC frame and no command for "
              f"{self.config.idle_timeout_s} s, exiting", file=sys.stderr)
        return EXIT_IDLE

    # --- report
    def summary(self) -> dict[str, Any]:
        """Counters, the loop's timing and the link's statistics, JSON-ready. Latency: free mode,
        wake-up minus release; lockstep, frame arrival minus its send stamp (same host clock)."""
        rec = self.recorder
        ex, lat = rec.exec_summary(), rec.latency_summary()
        return {
            "node_id": self.link.node_id, "channel": self.config.channel,
            "mode": self.config.mode, "period_s": self.config.period_s, "unit": self.model.unit,
            "load": self.model.load.name, **self.counts,
            "loop": {"exec": None if ex is None else dataclasses.asdict(ex),
                     "latency": None if lat is None else dataclasses.asdict(lat),
                     "overruns": rec.overruns, "skipped": rec.skipped,
                     "max_consecutive_overruns": rec.max_consecutive_overruns},
            "reading": {"counts": self._reading[0], "adc_code": self._reading[1]},
            "state": {"time_s": self.state.time_s, "theta_m": self.state.theta_m,
                      "omega_m": self.state.omega_m, "enabled": self.state.enabled},
            "link": self.link.snapshot(),
        }

    def close(self) -> None:
        if self._owns_link:
            self.link.close()


def serve(model: dm.DeviceModel, state: dm.DeviceState, config: NodeConfig,
          out: TextIO = sys.stdout) -> int:
    """Run a device node in this process until STOP, SIGTERM/SIGINT or the idle timeout, then
    print its summary as one JSON line on `out`; returns the exit code."""
    stop = threading.Event()
    node = DeviceNode(model, state, config)
    previous = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGTERM,
                                                                     signal.SIGINT)}
    try:
        print(f"brahma device: node {config.node_id}, channel {config.channel}, {config.mode} "
              f"mode, period {config.period_s * 1e3:g} ms, unit {model.unit}, load "
              f"{model.load.name}; listen {list(config.listen)}, connect "
              f"{list(config.connect)}", file=sys.stderr, flush=True)
        code = node.run(stop)
        print(json.dumps(node.summary()), file=out, flush=True)
        return code
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
        node.close()
