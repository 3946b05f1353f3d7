"""The device node: a separate process that plays physical Maxon motors with their encoders on
the rig's network (spec §0 hybrid HIL, §7 H2/H4; thesis Fig. 5.24-5.26). The target reaches it
through `brahma.hil.device_board` (the same board ABCs as a real IP220 / IP-Quadrature); the
protocol (topics, sync frames, status codes) is described there.

A node serves one channel (one motor) or several, like a multi-axis drive: one box, one clock,
one link and one node id, with one motor model and state per channel (its own unit draw and
noise, its own load). The motors are one `brahma.blocks.bench_motor.BenchMotorBlock`, stepped
by the node's loop. Each channel K keeps its own topics (device/K/sensors, heartbeat,
status) and messages, exactly those of a single-channel node, so the target cannot tell one
4-axis node from four 1-axis nodes. Shared by every channel: the DAC frame (one subscription;
channel K drives its motor from code K), the loop and its clock, the amplifier watchdog, and
the commands.

Two modes:
- "free": the motors run on the node's own clock, a periodic loop at `period_s` with absolute
  deadlines (`brahma.rt.timing`: CLOCK_MONOTONIC on Linux), not synchronized to the target.
  Each tick k it advances every model to t0 + k*period with the voltage latched before
  (zero-order hold), publishes every channel's count, then takes the newest DAC frame. Late
  ticks are skipped and the models advance over the real elapsed time, as physical motors
  would. Its watchdog: no DAC frame for `watchdog_s` disables every amplifier (0 V at the
  armatures), as a drive's enable line would; the next frame re-enables them. Before the
  first frame the amplifiers are disabled.
- "lockstep" (H2: one controller drives the simulated and the device motor in step): each DAC
  frame advances every model by exactly one period and is answered by one SensorsIn per
  channel (a reply set) with the frame's tick: the count at the end of that period. Sync
  frames (negative tick) are answered with the current readings, without advancing.

Every message carries FLAG_SIMULATED: the node is a stand-in, and its data says so (a node
reading a real motor would not set it). Both modes publish a heartbeat per channel every
`heartbeat_s` (READY, RUNNING while that channel's amplifier is enabled, ESTOP, FAULT) and
Status reports (`DeviceCode`; a status's tick is that of the last sample sent before it); an
event of the node (watchdog, overrun, E-stop, reset) is reported on every channel's status.
Commands: STOP ends the run (exit 0; a JSON summary on stdout), ESTOP disables every amplifier
until RESET, RESET puts every motor back at rest at count 0, START is accepted and ignored.
A model fault (a channel's state no longer finite) disables every channel until RESET, as a
real drive disables all its axes on a fault, and is reported (MODEL_FAULT) on every channel's
status, naming the channel that faulted. A DAC frame without a channel's code disables that
channel only (its analog input is not driven). With `idle_timeout_s` > 0, a node that received
no DAC frame and no command for that long exits 3, so no orphan stays behind.

Run as a process from its plan (`brahma.hil.plan.DevicePlan`, one `ChannelPlan` per motor):
`python -m brahma.hil.nodes.device --plan FILE` (the launcher), or `brahma device` (its
options).
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, TextIO

import zenoh

from brahma.blocks.bench_motor import NO_CODE, BenchMotorBlock
from brahma.errors import ConfigError
from brahma.hil.device_board import (
    COMMAND_TOPIC,
    DAC_TOPIC,
    MODES,
    DeviceCode,
    heartbeat_topic,
    sensors_topic,
    status_topic,
)
from brahma.hil.plan import DevicePlan, plan_main
from brahma.io.dac import DacBoard
from brahma.io.sim import bench_motor as dm
from brahma.model.params import HandModel, load_hand
from brahma.rt.rtsetup import apply_node_rt
from brahma.rt.signals import stop_on_signals
from brahma.rt.stats import TimingRecorder
from brahma.rt.timing import now_ns, wait_until
from brahma.wire.auth import LinkAuth, RefusalReporter, auth_from
from brahma.wire.link import Link, LinkConfig
from brahma.wire.schema import (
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

EXIT_OK, EXIT_IDLE = 0, 3
_OVERRUN_REPORT_NS = 1_000_000_000  # at most one overrun status per second


@dataclass(frozen=True)
class NodeConfig:
    """`channels`: the device channels the node serves (one int, or a tuple of distinct ones):
    each channel's code in the DAC frame (0..15) and its topics."""

    node_id: int
    channels: tuple[int, ...]
    rig: str = "default"
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    mode: str = DevicePlan.mode
    period_s: float = DevicePlan.period_s
    watchdog_s: float = DevicePlan.watchdog_s
    heartbeat_s: float = DevicePlan.heartbeat_s
    idle_timeout_s: float = DevicePlan.idle_timeout_s  # 0: never
    spin_s: float = 0.0  # busy-wait before each deadline (free mode)
    auth: LinkAuth | None = None  # the run's link authentication (docs/link.md)

    def __post_init__(self) -> None:
        n = DacBoard.n_channels
        channels = self.channels
        if isinstance(channels, int) and not isinstance(channels, bool):
            channels = (channels,)
        if not isinstance(channels, tuple | list) or not channels:
            raise ConfigError(f"channels {self.channels!r}: expected a DAC channel 0..{n - 1} "
                              "or a tuple of them")
        for k in channels:
            if isinstance(k, bool) or not isinstance(k, int) or not 0 <= k < n:
                raise ConfigError(f"channel {k!r}: expected a DAC channel 0..{n - 1}")
        twice = sorted({k for k in channels if channels.count(k) > 1})
        if twice:
            raise ConfigError(f"channel(s) {twice} given twice: a node serves each channel once")
        object.__setattr__(self, "channels", tuple(channels))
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


@dataclass(frozen=True)
class DriveLinkConfig(LinkConfig):
    """The link of a node serving `channels` channels: it sends their messages back to back
    (every tick, one SensorsIn per channel on the real-time priority; every heartbeat period,
    one Heartbeat per channel). Zenoh's send queue holds 2 batches per priority by default and
    an express message is a batch of its own; with drop-on-congestion a message that finds the
    queue full for 1 ms is dropped, so the 3rd and 4th of a burst were lost now and then
    (measured: 1-2 % of channels 2 and 3's counts in a 4-channel lockstep run, each costing the
    target a sync timeout). Queues of 2 batches per channel (Zenoh allows at most 16) hold a
    burst; one channel keeps Zenoh's defaults."""

    channels: int = 1

    def zenoh_config(self) -> zenoh.Config:
        cfg = super().zenoh_config()
        if self.channels > 1:
            size = str(min(16, 2 * self.channels))
            for priority in ("real_time", "data"):
                cfg.insert_json5(f"transport/link/tx/queue/size/{priority}", size)
        return cfg


@dataclass(eq=False)
class Axis:
    """One channel of a node: its code in the DAC frame and its topics, its motor model and
    state (those of the node's motor block, motor `index`). Compared by identity."""

    channel: int
    index: int
    model: dm.DeviceModel
    state: dm.DeviceState
    bad_frame_reported: bool = False
    sensors_topic: str = field(init=False)
    status_topic: str = field(init=False)
    heartbeat_topic: str = field(init=False)

    def __post_init__(self) -> None:
        k = self.channel
        self.sensors_topic, self.status_topic = sensors_topic(k), status_topic(k)
        self.heartbeat_topic = heartbeat_topic(k)

    def describe(self) -> str:
        return f"channel {self.channel}: unit {self.model.unit}, load {self.model.load.name}"


def _per_channel(value: Any, kind: type, what: str, n: int) -> list[Any]:
    """`value` as a list of n items of `kind`: itself if it is one (n must be 1)."""
    items = [value] if isinstance(value, kind) else value
    if not isinstance(items, Sequence) or len(items) != n \
            or not all(isinstance(v, kind) for v in items):
        got = f"{len(items)} item(s)" if isinstance(items, Sequence) else repr(value)
        raise ConfigError(f"{what}: expected one {kind.__name__} per channel ({n}), got {got}")
    return list(items)


class DeviceNode:
    """The device(s) of one node on the link. `run` blocks until STOP, `stop` or the idle
    timeout. `model` and `state`: one per channel of `config.channels`, in that order (for a
    single channel, the model and the state themselves)."""

    def __init__(self, model: dm.DeviceModel | Sequence[dm.DeviceModel],
                 state: dm.DeviceState | Sequence[dm.DeviceState], config: NodeConfig,
                 link: Link | None = None) -> None:
        n = len(config.channels)
        models = _per_channel(model, dm.DeviceModel, "model", n)
        states = _per_channel(state, dm.DeviceState, "state", n)
        self.axes = tuple(Axis(k, i, m, s) for i, (k, m, s) in
                          enumerate(zip(config.channels, models, states, strict=True)))
        self.config = config
        # the motors: one block; the loops run its step's parts (latch a frame's codes as
        # it comes, advance and read every period); its state: the channels' states
        self.motor = BenchMotorBlock(models, tuple(f"channel_{k}" for k in config.channels))
        self._states = states
        self._ctx = self.motor.context(config.period_s)
        self._owns_link = link is None
        self.link = link or Link(DriveLinkConfig(config.node_id, config.rig, config.listen,
                                                 config.connect, simulated=True,
                                                 channels=n, auth=config.auth))
        self._refusals = RefusalReporter(self.link.refusals, f"[device {config.node_id}]",
                                         sys.stderr)
        self._dac = self.link.subscribe(DAC_TOPIC, DacOut, queue_size=1024)
        self._commands = self.link.subscribe(COMMAND_TOPIC, Command)
        self.recorder = TimingRecorder(1 << 16)
        self.counts = {"ticks": 0, "frames": 0, "sync_frames": 0, "replies": 0, "bad_frames": 0,
                       "watchdog_trips": 0, "commands": 0}
        self._estop = False
        self._fault: int | None = None  # the channel whose model faulted (all are disabled)
        self._tripped = False
        self._beat = 0
        self._last_activity = now_ns()
        self._tick = -1  # tick of the last sample published: a status follows that sample
        self._sample()

    # --- a single-channel node's motor (the hybrid rig's, the tests')
    def _only(self) -> Axis:
        if len(self.axes) != 1:
            raise AttributeError(f"the node serves {len(self.axes)} channels "
                                 f"{list(self.config.channels)}: use node.axes[i]")
        return self.axes[0]

    @property
    def model(self) -> dm.DeviceModel:
        return self._only().model

    @property
    def state(self) -> dm.DeviceState:
        return self._only().state

    # --- pieces shared by both modes
    def _sample(self) -> None:
        """Read every channel's sensors once per state time (sync replies repeat them: no extra
        noise). A channel whose state is not finite keeps its last reading and faults the
        node."""
        bad = self.motor.read(self._ctx, self._states)
        if bad is not None and self._fault is None:
            self._model_fault(self.axes[bad])

    def _reading(self, a: Axis) -> tuple[int, int]:
        """Channel a's last sensor reading: (signed count, ADC code)."""
        counts, current, _ = self._ctx.y
        return int(counts[a.index]), int(current[a.index])

    def _model_fault(self, bad: Axis) -> None:
        """Every amplifier off until RESET (a drive disables all its axes on a fault)."""
        self._fault = bad.channel
        self._disable_all()
        if len(self.axes) == 1:
            self._report_all(Severity.FAULT, DeviceCode.MODEL_FAULT,
                             "device model state is not finite; amplifier disabled until RESET")
            return
        for a in self.axes:
            whose = "this channel's" if a is bad else f"channel {bad.channel}'s"
            self._report(a, Severity.FAULT, DeviceCode.MODEL_FAULT,
                         f"{whose} device model state is not finite; every channel of node "
                         f"{self.link.node_id} disabled until RESET")

    def _publish_sensors(self, tick: int) -> None:
        counts, current, _ = self._ctx.y
        cs, adc = counts.tolist(), current.tolist()
        for a in self.axes:
            i = a.index
            self.link.publish(a.sensors_topic, SensorsIn((cs[i],), (adc[i],)), tick=tick)

    def _report(self, axis: Axis, severity: Severity, code: DeviceCode, text: str) -> None:
        self.link.publish(axis.status_topic, Status(severity, self._node_state(axis), int(code),
                                                    text), tick=self._tick)

    def _report_all(self, severity: Severity, code: DeviceCode, text: str) -> None:
        """An event of the node, on every channel's status topic."""
        for a in self.axes:
            self._report(a, severity, code, text)

    def _node_state(self, axis: Axis) -> NodeState:
        if self._estop:
            return NodeState.ESTOP
        if self._fault is not None:
            return NodeState.FAULT
        return NodeState.RUNNING if axis.state.enabled else NodeState.READY

    def _heartbeat(self) -> None:
        self._refusals.poll()
        for a in self.axes:
            self.link.publish(a.heartbeat_topic, Heartbeat(self._node_state(a)), tick=self._beat)
        self._beat += 1

    def _disable_all(self) -> None:
        self.motor.disable(self._states)

    def _latch(self, msg: Message) -> bool:
        """Latch every channel's code from a DAC frame (the motor block's `latch_codes`);
        False (amplifiers off) when no channel latched: a frame without any of the channels,
        ESTOP or a model fault. A channel the frame has no code for is disabled (a bad
        frame)."""
        codes = msg.body.codes
        present = [a for a in self.axes if a.channel < len(codes)]
        if len(present) < len(self.axes):
            self.counts["bad_frames"] += 1
        for a in self.axes:
            if a in present:
                continue
            self.motor.disable(self._states, (a.index,))
            if not a.bad_frame_reported:
                a.bad_frame_reported = True
                self._report(a, Severity.WARNING, DeviceCode.BAD_FRAME,
                             f"DAC frame from node {msg.node_id} has {len(codes)} codes; "
                             f"channel {a.channel} needs at least {a.channel + 1}; amplifier "
                             "disabled")
        if self._estop or self._fault is not None or not present:
            return False
        n = len(codes)
        self.motor.latch_codes(self._states, [codes[a.channel] if a.channel < n else NO_CODE
                                              for a in self.axes])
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
                self._disable_all()
                self._report_all(Severity.FAULT, DeviceCode.ESTOP, "emergency stop: amplifier "
                                 "disabled until RESET")
            elif cmd == CommandCode.RESET:
                self.motor.reset(self._states)  # the noise stream continues
                self._estop = self._tripped = False
                self._fault = None
                self._sample()
                self._report_all(Severity.INFO, DeviceCode.RESET, "reset: motor at rest, "
                                 "count 0")
        return True

    def _idle(self, now: int) -> bool:
        limit = self.config.idle_timeout_s
        return limit > 0 and now - self._last_activity > limit * 1e9

    def _advance(self, duration_s: float) -> None:
        """The motor block over `duration_s` with the codes latched (as its step after the
        latch, which came with the frame), then its sensors read."""
        self._ctx.dt = duration_s
        self.motor.advance(self._ctx, self._states)
        self._sample()

    # --- the two loops
    def run(self, stop: threading.Event | None = None) -> int:
        """Run until STOP (or `stop` set): EXIT_OK; or the idle timeout: EXIT_IDLE."""
        stop = stop or threading.Event()
        cfg = self.config
        for a in self.axes:
            self._report(a, Severity.INFO, DeviceCode.STARTED,
                         f"device node {self.link.node_id} on channel {a.channel}: {cfg.mode} "
                         f"mode, unit {a.model.unit}, load {a.model.load.name}"
                         + (f" (one of its channels {list(cfg.channels)})"
                            if len(self.axes) > 1 else ""))
        loop = self._run_free if cfg.mode == "free" else self._run_lockstep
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
                self._advance((k - k_prev) * cfg.period_s)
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
                        self._report_all(Severity.INFO, DeviceCode.RESUMED,
                                         "DAC frames again: amplifier enabled")
            elif (last_frame_ns is not None and start - last_frame_ns > watchdog
                  and any(a.state.enabled for a in self.axes)):
                self._disable_all()
                self._tripped = True
                self.counts["watchdog_trips"] += 1
                self._report_all(Severity.WARNING, DeviceCode.WATCHDOG,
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
                    self._report_all(Severity.WARNING, DeviceCode.OVERRUN,
                                     f"own loop late: {rec.overruns} overruns, {rec.skipped} "
                                     "periods skipped so far (the model follows real time)")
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
                    self._advance(cfg.period_s)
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
    def _axis_summary(self, a: Axis) -> dict[str, Any]:
        s, (counts, adc) = a.state, self._reading(a)
        return {"channel": a.channel, "unit": a.model.unit, "load": a.model.load.name,
                "reading": {"counts": counts, "adc_code": adc},
                "state": {"time_s": s.time_s, "theta_m": s.theta_m, "omega_m": s.omega_m,
                          "enabled": s.enabled},
                "model_fault": not s.finite}

    def summary(self) -> dict[str, Any]:
        """Counters, the loop's timing and the link's statistics, JSON-ready; `channels`: per
        channel its unit, load, last reading and state (a single-channel node also has its
        channel's keys at the top level, as before channels were several). Counters are the
        node's: `replies` counts reply sets (one SensorsIn per channel each), `bad_frames`
        frames without the code of at least one channel. Latency: free mode, wake-up minus
        release; lockstep, frame arrival minus its send stamp (same host clock)."""
        rec = self.recorder
        ex, lat = rec.exec_summary(), rec.latency_summary()
        axes = [self._axis_summary(a) for a in self.axes]
        one = {k: v for k, v in axes[0].items() if k != "model_fault"} if len(axes) == 1 else {}
        return {
            "node_id": self.link.node_id, **one, "mode": self.config.mode,
            "period_s": self.config.period_s, **self.counts,
            "loop": {"exec": None if ex is None else dataclasses.asdict(ex),
                     "latency": None if lat is None else dataclasses.asdict(lat),
                     "overruns": rec.overruns, "skipped": rec.skipped,
                     "max_consecutive_overruns": rec.max_consecutive_overruns},
            "channels": axes, "fault_channel": self._fault,
            "link": self.link.snapshot(),
        }

    def close(self) -> None:
        if self._owns_link:
            self.link.close()


def serve(model: dm.DeviceModel | Sequence[dm.DeviceModel],
          state: dm.DeviceState | Sequence[dm.DeviceState], config: NodeConfig,
          out: TextIO = sys.stdout) -> int:
    """Run a device node in this process until STOP, SIGTERM/SIGINT or the idle timeout, then
    print its summary as one JSON line on `out`; returns the exit code. `model`, `state`: as
    for `DeviceNode`."""
    node = DeviceNode(model, state, config)
    try:
        with stop_on_signals() as stop:
            axes = "; ".join(a.describe() for a in node.axes)
            print(f"brahma device: node {config.node_id}, {config.mode} mode, period "
                  f"{config.period_s * 1e3:g} ms, {axes}; listen {list(config.listen)}, "
                  f"connect {list(config.connect)}", file=sys.stderr, flush=True)
            code = node.run(stop)
            print(json.dumps(node.summary()), file=out, flush=True)
            return code
    finally:
        node.close()


# ----------------------------------------------------------------------------- process

def build_axes(plan: DevicePlan, hand: HandModel | None = None
               ) -> tuple[list[dm.DeviceModel], list[dm.DeviceState]]:
    """Each channel's motor model and initial state, as `plan` describes them (the unit drawn
    from the channel's seed, its load the finger joint it carries); the node builds them so,
    and so can an offline replica of it. `hand`: plan.hand's, loaded unless given."""
    sensing = dm.Sensing(encoder_jitter_counts=plan.encoder_jitter_counts,
                         current_noise_v=plan.current_noise_v)
    hand = hand or load_hand(plan.hand)
    models, states = [], []
    for c in plan.channels:
        try:
            model, noise_seed = dm.build_named(
                plan.unit, seed=c.seed, tolerance=not plan.exact_unit, load=plan.load,
                finger=c.finger, joint=c.joint, load_inertia=plan.load_inertia,
                sensing=sensing, substep_s=c.substep_s, hand=hand)
        except ConfigError as e:
            raise ConfigError(f"channel {c.channel}: {e}" if len(plan.channels) > 1
                              else str(e)) from None
        models.append(model)
        states.append(dm.initial_state(model, noise_seed))
    return models, states


def node_config(plan: DevicePlan) -> NodeConfig:
    return NodeConfig(node_id=plan.node_id, channels=tuple(c.channel for c in plan.channels),
                      rig=plan.rig, listen=plan.listen, connect=plan.connect, mode=plan.mode,
                      period_s=plan.period_s, watchdog_s=plan.watchdog_s,
                      heartbeat_s=plan.heartbeat_s, idle_timeout_s=plan.idle_timeout_s,
                      auth=auth_from(plan.link_key, plan.link_senders))


def run(plan: DevicePlan) -> int:
    """The device node process of `plan` (module docstring); its exit code."""
    models, states = build_axes(plan)
    config = node_config(plan)
    if plan.rt:  # the link's threads, opened by serve from this thread, inherit it
        apply_node_rt(plan.fifo_priority, "brahma device")
    return serve(models, states, config)


def main(argv: Sequence[str] | None = None) -> int:
    return plan_main(DevicePlan, run, argv, "brahma.hil.nodes.device")


if __name__ == "__main__":
    sys.exit(main())
