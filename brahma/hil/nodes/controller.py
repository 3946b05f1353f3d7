"""The controller node: the servo controller as its own process, the rig's "control hardware"
(classical HIL, spec §0, §7 H3; thesis Fig. 5.1). The target reaches it through
`brahma.hil.remote_controller` (protocol there): each controller period the target sends the
IP-Quadrature readings (SENSORS_IN) and the node answers with the IP220 codes (DAC_OUT) for
the same tick, so on the link it cannot be told from dedicated control hardware.

The controller is the target's own controller blocks (`brahma.blocks.controller.
controller_diagram`: the reference and the servo block over `ServoNode`, the counts of each
frame through an inlet), the diagram the target runs in process. The node steps once per
frame, in the link's receive thread (no thread hand-off on the path from counts to codes),
with the parameters (K, reference.*, output.enable) the target
relays: a change the target made at tick k is applied at the first frame of tick >= k processed
after it arrived (`late` counts those that came after that frame). The reference is computed
here, from those parameters, at the frame's time t = tick / base rate.

Run as a process from its plan (`brahma.hil.plan.ControllerPlan`): `python -m
brahma.hil.nodes.controller --plan FILE` (the launcher), or `brahma controller` (its options).

Lifecycle: READY once the link is open and a peer is connected (a JSON line {"ready": true,
...} on stdout from `serve`); it runs while frames come. STOP (command topic) or SIGTERM/SIGINT
ends it (exit 0); ESTOP holds the servo in reset and sends 0 V until RESET; no sensor frame for
`target_timeout_s` after the first one means the target is gone: the node sends one 0 V frame,
reports TARGET_LOST and exits 4; no frame and no command at all for `idle_timeout_s` exits 3.
At the end `serve` prints a JSON summary on stdout (frames, response time, the target ->
controller stream's loss and latency, parameter changes).
"""

from __future__ import annotations

import json
import os
import sys
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from brahma.blocks.controller import controller_diagram
from brahma.blocks.servo_node import ServoNode, ServoNodeState
from brahma.errors import ConfigError
from brahma.hil.defaults import BASE_RATE_HZ
from brahma.hil.device_board import COMMAND_TOPIC
from brahma.hil.logpump import LogPump
from brahma.hil.plan import ControllerPlan, plan_main
from brahma.hil.remote_controller import (
    ACKS_TOPIC,
    COMMANDS_TOPIC,
    HEARTBEAT_TOPIC,
    PARAMS_TOPIC,
    SENSORS_TOPIC,
    STATUS_TOPIC,
    ControllerCode,
)
from brahma.hil.rig import Rig, load_rig
from brahma.hil.rig_boards import ZERO_CODE
from brahma.hil.scenario import scenario_for
from brahma.hil.target_params import default_values
from brahma.io.encoder import EncoderModel
from brahma.logs import RunLogWriter
from brahma.model.params import HandModel, load_hand
from brahma.rt.params import ParameterError, validate
from brahma.rt.rtsetup import apply_node_rt, restore_thread
from brahma.rt.signals import stop_on_signals
from brahma.rt.timing import now_ns
from brahma.wire.auth import RefusalReporter, auth_from
from brahma.wire.faults import open_link
from brahma.wire.link import Link
from brahma.wire.schema import (
    AckStatus,
    Command,
    CommandCode,
    DacOut,
    Heartbeat,
    Message,
    NodeState,
    ParamAck,
    ParamWrite,
    SensorsIn,
    Severity,
    Status,
    commands_for,
)
from brahma.wire.stats import LatencyRecorder

EXIT_OK, EXIT_IDLE, EXIT_TARGET_LOST = 0, 3, 4
NODE_TAPS = ("reference", "measured_angle", "error", "command", "dac_code", "counts",
             "response_us")


@dataclass(frozen=True)
class ControllerConfig:
    """How the node joins the rig and when it gives up."""

    node_id: int
    target_node: int
    rig: str = "default"
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    base_rate_hz: float = BASE_RATE_HZ
    target_timeout_s: float = ControllerPlan.target_timeout_s  # no frame since: target lost
    idle_timeout_s: float = ControllerPlan.idle_timeout_s  # no frame, no command: exit (0: no)
    heartbeat_s: float = 0.1
    report_s: float = 1.0  # LINK_REPORT status period

    def __post_init__(self) -> None:
        for name in ("target_timeout_s", "heartbeat_s", "report_s", "base_rate_hz"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ConfigError(f"controller node: {name} must be > 0, got {v!r}")
        if not self.idle_timeout_s >= 0:
            raise ConfigError(f"controller node: idle_timeout_s must be >= 0, got "
                              f"{self.idle_timeout_s!r}")


class ControllerNode:
    """One controller node on the link (module docstring). `run` blocks until it ends."""

    def __init__(self, servo: ServoNode, initial: dict[str, Any], config: ControllerConfig, *,
                 link: Link | None = None, log_path: Path | None = None,
                 joint_names: tuple[str, ...] | None = None) -> None:
        self.servo, self.config = servo, config
        m = servo.m
        names = joint_names or tuple(f"joint{i}" for i in range(m))
        divisor = round(servo.Ts * config.base_rate_hz)
        # the target's own controller blocks (reference + servo), the counts from each frame
        self.diagram, self._inlet, self._ctrl = controller_diagram(
            servo, names, divisor, config.base_rate_hz, initial)
        self._task = self.diagram.task("controller")
        self._codes = self.diagram.value(self._ctrl.output("dac_codes"))
        self.params = self.diagram.params
        self.taps = self.diagram.taps
        self.taps.add("response_us", (), capacity=8192)
        self._tap = {n: self.taps[n] for n in NODE_TAPS}
        self._owns_link = link is None
        self.link = link or Link.open(config.node_id, rig=config.rig, listen=config.listen,
                                      connect=config.connect)
        self._pending: list[tuple[int, str, Any]] = []  # (tick, name, value) relayed changes
        self._lock = threading.Lock()  # guards _pending and the step against itself
        self._estop = False
        self._zero = np.full(m, ZERO_CODE, dtype=np.int64)
        self.last_tick = -1
        self._first_frame_ns: int | None = None
        self._last_frame_ns = 0
        self._last_activity = now_ns()
        self.response = LatencyRecorder()  # frame arrival -> command sent (ns)
        self.counts = {"frames": 0, "commands": 0, "old_frames": 0, "bad_frames": 0,
                       "missed_frames": 0, "params": 0, "params_late": 0, "params_rejected": 0,
                       "step_faults": 0, "commands_received": 0, "foreign_params": 0,
                       "foreign_frames": 0, "foreign_commands": 0}
        self._refusals = RefusalReporter(self.link.refusals, "[controller]", sys.stderr,
                                         self._log_event)
        self.exit_reason = ""
        self.divisor: int | None = None  # frames' tick spacing, learnt from the first two
        self._log_path, self._joint_names = log_path, tuple(joint_names or ())
        self.pump: LogPump | None = None  # the log's pump, created by `run` (its threads)
        self._commands = self.link.subscribe(COMMAND_TOPIC, Command)
        self.link.subscribe(PARAMS_TOPIC, ParamWrite, callback=self._on_param, queue_size=1)
        self._sensors = self.link.subscribe(SENSORS_TOPIC, SensorsIn, callback=self._on_sensors,
                                            queue_size=1)
        # declare the command publisher now, not on the first frame (tick -1: never applied)
        self.link.publish(COMMANDS_TOPIC, DacOut(tuple(self._zero.tolist())), tick=-1)

    # ---- the link's receive thread
    def _from_target(self, msg: Message, what: str) -> bool:
        """Only the target drives the node (one writer path: parameters relayed by it, its
        frames, its commands); anything else is counted and refused."""
        if msg.node_id == self.config.target_node:
            return True
        self.counts[f"foreign_{what}"] += 1
        return False

    def _on_param(self, msg: Message) -> None:
        if not self._from_target(msg, "params"):
            return
        body = msg.body
        value = body.value
        try:
            spec = self.params.spec(body.name)
            if spec.kind != "enum" and not isinstance(value, str) and value.shape == ():
                value = value.item()
            value = validate(body.name, spec, value)
        except ParameterError as e:
            self.counts["params_rejected"] += 1
            status = AckStatus.UNKNOWN_NAME if "no parameter named" in str(e) else \
                AckStatus.BAD_VALUE
            self.link.publish(ACKS_TOPIC, ParamAck(msg.seq, status, body.name, str(e)),
                              tick=msg.tick)
            return
        with self._lock:
            late = msg.tick <= self.last_tick
            self._pending.append((max(msg.tick, self.last_tick + 1), body.name, value))
            self.counts["params"] += 1
            self.counts["params_late"] += late
        text = "late: applies at the next frame" if late else f"applies at tick {msg.tick}"
        self.link.publish(ACKS_TOPIC, ParamAck(msg.seq, AckStatus.OK, body.name, text),
                          tick=msg.tick)

    def _on_sensors(self, msg: Message) -> None:
        arrival = now_ns()
        if not self._from_target(msg, "frames"):
            return
        k = msg.tick
        if k < 0:  # the target's warm-up frame (declares its publisher): not a sample
            return
        with self._lock:
            self._last_frame_ns = self._last_activity = arrival
            if self._first_frame_ns is None:
                self._first_frame_ns = arrival
            if k <= self.last_tick:
                self.counts["old_frames"] += 1
                return
            try:
                codes = self._step(k, np.asarray(msg.body.counts, dtype=np.int64))
            except Exception as e:  # a bad frame never leaves the outputs driven
                self.counts["step_faults"] += 1
                self.link.publish(COMMANDS_TOPIC, DacOut(tuple(self._zero.tolist())), tick=k)
                self._report(Severity.WARNING, ControllerCode.STEP_FAULT,
                             f"frame of tick {k}: {type(e).__name__}: {e}; sent 0 V")
                return
            self.link.publish(COMMANDS_TOPIC, DacOut(tuple(codes.tolist())), tick=k)
            self.counts["commands"] += 1
            sent = now_ns()
            self.response.add(sent - arrival)
            if self.last_tick >= 0:
                gap = k - self.last_tick
                if self.divisor is None:
                    self.divisor = gap
                elif gap > self.divisor:
                    self.counts["missed_frames"] += gap // self.divisor - 1
            self.last_tick = k
            self.counts["frames"] += 1
            self._tap["response_us"].write(k, k / self.config.base_rate_hz,
                                           (sent - arrival) * 1e-3)

    def _step(self, k: int, counts: np.ndarray) -> np.ndarray:
        if counts.shape != (self.servo.m,):
            self.counts["bad_frames"] += 1
            raise ConfigError(f"expected {self.servo.m} counter readings, got {counts.size}")
        due = [p for p in self._pending if p[0] <= k]
        if due:
            self._pending = [p for p in self._pending if p[0] > k]
            self.params.request_all({name: value for _, name, value in due})
        self.params.apply_pending(k)
        self._ctrl.hold = self._estop
        self._inlet.put(counts)
        self._task.step(k, k / self.config.base_rate_hz)
        return self._codes

    # ---- the node's own thread
    def _report(self, severity: Severity, code: ControllerCode, text: str) -> None:
        self.link.publish(STATUS_TOPIC, Status(severity, self._node_state(), int(code), text),
                          tick=self.last_tick)

    def _node_state(self) -> NodeState:
        if self._estop:
            return NodeState.ESTOP
        return NodeState.RUNNING if self._first_frame_ns is not None else NodeState.READY

    def _handle_commands(self) -> bool:
        """Apply pending commands; False when the node must stop."""
        for cmd in commands_for(self._commands, self.link.node_id, self.config.target_node,
                                self.counts, "foreign_commands"):
            self.counts["commands_received"] += 1
            self._last_activity = now_ns()
            if cmd == CommandCode.STOP:
                self.exit_reason = "STOP command"
                return False
            with self._lock:
                if cmd == CommandCode.ESTOP:
                    self._estop = True
                    self._report(Severity.FAULT, ControllerCode.ESTOP,
                                 "emergency stop: servo held in reset, 0 V until RESET")
                elif cmd == CommandCode.RESET:
                    self._estop = False
                    self.servo.reset(self.state)  # the integrators cleared
                    self._report(Severity.INFO, ControllerCode.RESET,
                                 "reset: integrators cleared, following the commands again")
        return True

    @property
    def state(self) -> ServoNodeState:
        """The servo's per-run state (integrators, the last sample's signals)."""
        return self.diagram.state(self._ctrl).node

    def wait_ready(self, timeout_s: float) -> bool:
        """Whether a peer (the target) connected within `timeout_s`."""
        return self.link.wait_for_peers(1, timeout_s)

    def run(self, stop: threading.Event | None = None) -> int:
        """Until STOP or `stop`: EXIT_OK; target lost: EXIT_TARGET_LOST; idle: EXIT_IDLE."""
        stop = stop or threading.Event()
        cfg = self.config
        self.pump = self._open_log()
        self.pump.start(0.05)
        self._report(Severity.INFO, ControllerCode.STARTED,
                     f"controller node {self.link.node_id}: {self.servo.m} channels, "
                     f"Ts {self.servo.Ts * 1e3:g} ms")
        next_beat = next_report = now_ns()
        try:
            while not stop.wait(min(cfg.heartbeat_s, 0.02)):
                if not self._handle_commands():
                    return EXIT_OK
                self._refusals.poll()
                now = now_ns()
                if now >= next_beat:
                    self.link.publish(HEARTBEAT_TOPIC, Heartbeat(self._node_state()),
                                      tick=self.last_tick)
                    next_beat = now + round(cfg.heartbeat_s * 1e9)
                if now >= next_report:
                    self._report(Severity.INFO, ControllerCode.LINK_REPORT,
                                 json.dumps(self.link_report()))
                    next_report = now + round(cfg.report_s * 1e9)
                if (self._first_frame_ns is not None
                        and now - self._last_frame_ns > cfg.target_timeout_s * 1e9):
                    return self._target_lost()
                if (cfg.idle_timeout_s > 0 and self._first_frame_ns is None
                        and now - self._last_activity > cfg.idle_timeout_s * 1e9):
                    self.exit_reason = f"no frame and no command for {cfg.idle_timeout_s} s"
                    return EXIT_IDLE
            self.exit_reason = "signal"
            return EXIT_OK
        finally:
            self._close_log()

    def _target_lost(self) -> int:
        with self._lock:
            k = self.last_tick + (self.divisor or 1)
            self.link.publish(COMMANDS_TOPIC, DacOut(tuple(self._zero.tolist())), tick=k)
            self._tap["dac_code"].write(k, k / self.config.base_rate_hz, self._zero)
            self._tap["command"].write(k, k / self.config.base_rate_hz,
                                       np.zeros(self.servo.m))
            self.last_tick = k  # frames from a target that comes back are new ones
        self.exit_reason = (f"target lost: no sensor frame for {self.config.target_timeout_s} s "
                            f"after tick {k - (self.divisor or 1)}; sent 0 V")
        self._report(Severity.FAULT, ControllerCode.TARGET_LOST, self.exit_reason)
        return EXIT_TARGET_LOST

    def _log_event(self, event: dict[str, Any]) -> None:
        writer = None if self.pump is None else self.pump.writer
        if writer is not None and not writer.closed:
            writer.write_timing(event)

    def _open_log(self) -> LogPump:
        """The log writer and its pump (their threads start here, at this thread's policy)."""
        writer = None
        names = self._joint_names
        if self._log_path is not None:
            writer = RunLogWriter(self._log_path, {
                "program": "brahma controller node", "node_id": self.config.node_id,
                "rig": self.config.rig, "joints": list(names), "taps": list(NODE_TAPS)})
            for name in self.params.names():
                writer.write_param(name, 0, 0, self.params.get(name), t=0.0)
        fields = {n: names for n in NODE_TAPS if names and n != "response_us"}
        return LogPump(self.taps, writer, self.params, 1.0 / self.config.base_rate_hz, fields)

    def _close_log(self) -> None:
        if self.pump is None:
            return
        try:
            self.pump.stop()
        finally:
            if self.pump.writer is not None:
                self.pump.writer.write_timing({"kind": "summary", **self.summary(link=False)})
                self.pump.writer.close()

    # ---- reports
    def link_report(self) -> dict[str, Any]:
        """What this node received from the target: the sensor stream's statistics."""
        stats = self._sensors.stats(self.config.target_node)
        return {"node_id": self.link.node_id,
                "target_to_controller": None if stats is None else stats.snapshot(),
                "response": self.response.summary(), "counts": dict(self.counts),
                "refused": self.link.refusals.snapshot()}

    def summary(self, link: bool = True) -> dict[str, Any]:
        out = {"node_id": self.link.node_id, "exit_reason": self.exit_reason,
               "last_tick": self.last_tick, **self.link_report()}
        if link:
            out["link"] = self.link.snapshot()
        return out

    def close(self) -> None:
        if self._owns_link:
            self.link.close()


def serve(node: ControllerNode, ready_timeout_s: float = ControllerPlan.ready_timeout_s,
          out: TextIO = sys.stdout) -> int:
    """Run `node` in this process: READY line, run until it ends, summary line; exit code."""
    try:
        with stop_on_signals() as stop:
            if not node.wait_ready(ready_timeout_s):
                print(json.dumps({"ready": False, "error": f"no peer connected within "
                                  f"{ready_timeout_s} s (is the target at "
                                  f"{list(node.config.connect)}?)"}), file=out, flush=True)
                return 2
            print(json.dumps({"ready": True, "node_id": node.link.node_id,
                              "listen": list(node.config.listen), "pid": os.getpid()}),
                  file=out, flush=True)
            code = node.run(stop)
            print(json.dumps(node.summary()), file=out, flush=True)
            return code
    finally:
        node.close()


# ----------------------------------------------------------------------------- process

def build(plan: ControllerPlan, rig: Rig, hand: HandModel, link: Link) -> ControllerNode:
    """The node of `plan` (its rig and hand loaded) on `link`: the servo of the rig's joints,
    state [angles; rates], tracked outputs the angles (Eq. 4.4); K arrives from the target
    before the first frame (the node designs nothing itself)."""
    sc = scenario_for(rig)
    joints = tuple(rig.joint_names)
    m = len(joints)
    K = np.zeros((m, 3 * m))
    E = np.hstack([np.eye(m), np.zeros((m, m))])
    servo = ServoNode(K, E, EncoderModel.from_actuator(hand.actuator), sc.controller_period_s)
    config = ControllerConfig(node_id=plan.node_id, target_node=plan.target_node, rig=rig.name,
                              listen=plan.listen, connect=plan.connect,
                              base_rate_hz=sc.base_rate_hz,
                              target_timeout_s=plan.target_timeout_s,
                              idle_timeout_s=plan.idle_timeout_s)
    return ControllerNode(servo, default_values(sc, joints, K), config, link=link,
                          log_path=plan.log, joint_names=joints)


def run(plan: ControllerPlan) -> int:
    """The controller node process of `plan` (module docstring); its exit code."""
    rig, hand = load_rig(plan.rig), load_hand(plan.hand)  # refused before any RT setting
    restore = None
    if plan.rt:  # the link's threads, made while this one is SCHED_FIFO, inherit it
        restore = apply_node_rt(plan.fifo_priority, "brahma controller")
    sys.setswitchinterval(0.0005)
    link = open_link(plan.node_id, inject=plan.inject, node_name=plan.node_name, rig=rig.name,
                     listen=list(plan.listen), connect=list(plan.connect),
                     auth=auth_from(plan.link_key, plan.link_senders))
    try:
        node = build(plan, rig, hand, link)
        if restore is not None:  # the log's threads (started by the node's run): normal
            restore_thread(restore)
        print(f"brahma controller: node {plan.node_id} for rig {rig.name} ({node.servo.m} "
              f"channels, Ts {node.servo.Ts * 1e3:g} ms); listen {list(plan.listen)}, connect "
              f"{list(plan.connect)}", file=sys.stderr, flush=True)
        return serve(node, plan.ready_timeout_s)
    finally:
        link.close()


def main(argv: Sequence[str] | None = None) -> int:
    return plan_main(ControllerPlan, run, argv, "brahma.hil.nodes.controller")


if __name__ == "__main__":
    sys.exit(main())
