"""The target process of a rig (spec §0, §6; docs/rig.md): `brahma.hil.target.Target` wired to
the rig's other nodes over the link, with External Mode on the same link.

    rt = RigTarget(TargetPlan(rig="classical", listen="tcp/127.0.0.1:7447", token="s3cret",
                              log=Path("target.mcap")))
    rt.connect()            # the controller node and every device answered (or NodeMissingError)
    rt.start(duration_s=10)
    result = rt.wait()
    rt.close()              # STOP to every node, External Mode and the link closed

What the rig changes in the target:
- controller on a controller node: `remote_controller.RemoteController` replaces the in-process
  controller task (counts out, DAC codes in, the watchdog, the parameter relay);
- physical joints: `rig_boards.RigBoardSet` sends their DAC codes to the device nodes and reads
  their counters, and `rig_boards.HybridCoupling` moves the simulated finger with them;
- External Mode's run control is `external.target_control.TargetControl` (E-stop: 0 V from
  the next controller step, relayed to the controller node as ESTOP; RESET then START re-arm
  it, the node's servo reset). A target runs once.

Run as a process (what the launcher starts), from its plan (`brahma.hil.plan.TargetPlan`):
    python -m brahma.hil.nodes.target --plan target.plan.json
It prints {"ready": true, ...} on stdout once every node answered ({"ready": false, "error",
"missing": [nodes]} and exit 2 if not), runs at once (plan.wait_start: once a line "start"
comes on stdin, the launcher's start gate), sends STOP to the nodes at the end,
prints its summary as one JSON line and exits 0 (completed or stopped) or 1 (fault: the
watchdog, a stale device stream, ...). SIGINT/SIGTERM, or the launcher's death, stop it.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import replace
from typing import Any, TextIO

from brahma.errors import BrahmaError, ConfigError
from brahma.hil.defaults import OFFLINE_SYNC_TIMEOUT_S, SYNC_TIMEOUT_S, TARGET_ID
from brahma.hil.device_board import COMMAND_TOPIC, DeviceLinkError
from brahma.hil.external.server import ExternalModeServer, RunControlError
from brahma.hil.external.target_control import TargetControl
from brahma.hil.plan import TargetPlan, plan_main
from brahma.hil.remote_controller import (
    PARAMS_TOPIC,
    REMOTE_TAPS,
    SENSORS_TOPIC,
    ControllerCode,
    RemoteController,
    controller_link_report,
)
from brahma.hil.rig import Rig, device_channels, device_process_name, load_rig, node_ids
from brahma.hil.rig_boards import HybridCoupling, RigBoardSet
from brahma.hil.safety import SafetyLimits
from brahma.hil.scenario import Scenario, scenario_for
from brahma.hil.target import Target, TargetOptions, TargetResult
from brahma.hil.target_params import ParamsFile, load_params_file, param_specs
from brahma.hil.watchdog import TickLateness
from brahma.io.encoder import EncoderModel
from brahma.io.quadrature import QuadratureBoard
from brahma.model.params import HandModel, load_hand
from brahma.rt import OverrunPolicy, RtSettings, RunStatus
from brahma.rt.rtsetup import apply_thread, restore_thread
from brahma.rt.threads import NamedThread
from brahma.wire.auth import RefusalReporter, auth_from
from brahma.wire.faults import open_link
from brahma.wire.schema import BROADCAST, AckStatus, Command, CommandCode, ParamWrite, SensorsIn


class NodeMissingError(BrahmaError):
    """A node of the rig did not answer; `missing` names it (them)."""

    def __init__(self, missing: Sequence[str], message: str) -> None:
        super().__init__(message)
        self.missing = list(missing)


# as fast as possible with a controller node: a controller tick waits this long for its command
AFAP_SYNC_WAIT_S = 0.5


def target_options(plan: TargetPlan) -> TargetOptions:
    """The in-process target's options of a rig target's plan."""
    return TargetOptions(realtime=plan.realtime,
                         rt=RtSettings() if plan.rt else RtSettings.none(),
                         overrun=OverrunPolicy("catch_up"), log_path=plan.log,
                         trace_path=plan.trace, status_every_s=plan.status_every_s)


class RigTarget:
    """The target of a rig, its link and External Mode (module docstring). `rig`, `hand`,
    `params_file`: the plan's, loaded here unless given."""

    def __init__(self, plan: TargetPlan, *, rig: Rig | None = None,
                 hand: HandModel | None = None, params_file: ParamsFile | None = None,
                 scenario: Scenario | None = None, out: TextIO | None = None) -> None:
        rig = rig or load_rig(plan.rig)
        self.rig = rig
        self.out = out or sys.stderr
        self.ids = node_ids(rig)
        self.remote = rig.controller != rig.nodes_of("target")[0].name
        if not plan.realtime and self.remote and plan.sync_wait_s <= 0:
            plan = replace(plan, sync_wait_s=AFAP_SYNC_WAIT_S)  # lockstep: as fast as answers
        self.plan = plan
        opt = target_options(plan)
        hand = hand or load_hand(plan.hand)
        if params_file is None and plan.params is not None:
            params_file = load_params_file(plan.params, param_specs(len(rig.joint_names)))
        scenario = scenario or scenario_for(rig)
        # the link's threads (Zenoh's, and one per subscription) are made below: at SCHED_FIFO
        # link_priority they are not kept waiting by the log threads (at 1) on a busy machine
        self.link_fifo, restore = None, None
        if opt.rt.fifo_priority is not None and plan.link_priority is not None:
            thread_rt, restore = apply_thread(RtSettings.none(), plan.link_priority)
            self.link_fifo = thread_rt.sched_fifo
        try:
            self.link = open_link(TARGET_ID, inject=plan.inject,
                                  node_name=rig.nodes_of("target")[0].name, rig=rig.name,
                                  listen=[plan.listen],
                                  auth=auth_from(plan.link_key, plan.link_senders))
        except BaseException:
            if restore is not None:
                restore_thread(restore)
            raise
        try:
            joints = rig.joint_names
            self.devices = device_channels(rig)  # physical joint -> device channel
            encoder = EncoderModel.from_actuator(hand.actuator)
            self.boards = RigBoardSet(len(joints), encoder, link=self.link,
                                      devices={joints.index(j): c
                                               for j, c in self.devices.items()},
                                      device_mode=plan.device_mode,
                                      stale_after=plan.stale_after,
                                      stale_after_s=plan.stale_after * scenario.base_period_s
                                      if plan.device_mode == "free" else 0.0,
                                      activate_timeout_s=plan.ready_timeout_s,
                                      sync_timeout_s=SYNC_TIMEOUT_S if opt.realtime
                                      else OFFLINE_SYNC_TIMEOUT_S)
            self.rc: RemoteController | None = None
            self.lateness = TickLateness(scenario.base_period_s, opt.realtime)  # the hooks
            factory = self._remote_controller if self.remote else None
            self.control = TargetControl(holds=lambda: self.boards.inhibited)
            self.target = Target(scenario, opt, hand=hand, params_file=params_file,
                                 out=self.out, boards=self.boards, controller=factory,
                                 task_wrapper=self.control.wrap,
                                 safety=SafetyLimits.from_hand(
                                     hand, joints, period_s=scenario.controller_period_s,
                                     **rig.safety))
            if list(self.target.joint_names) != joints:
                raise ConfigError(f"rig {rig.name}: joints {joints} but the plant has "
                                  f"{list(self.target.joint_names)}")
            ex = self.target.executive
            if self.devices:
                self.coupling = HybridCoupling(self.boards, self.target.plant,
                                               self.target.plant_state,
                                               scenario.base_period_s,
                                               window=rig.controller_divisor)
                ex.add_boundary_hook(self.coupling)
            if self.rc is not None:
                ex.add_boundary_hook(self.rc.hook)
            ex.add_safe_state(self._final_records)
            self.controller_report: dict[str, Any] | None = None
            self._refusals = RefusalReporter(self.link.refusals, "[target]", self.out,
                                             self._log_event_record)
            self.controller_statuses: list[str] = []
            self.device_statuses: list[str] = []
            self._thread: threading.Thread | None = None
            self._result: TargetResult | None = None
            self._error: BaseException | None = None
            self._lock = threading.Lock()
            if restore is not None:  # the External Mode threads at the normal priority
                restore_thread(restore)
                restore = None
            rates = self.control.signal_rates() | dict.fromkeys(REMOTE_TAPS,
                                                                scenario.base_rate_hz)
            self.server = ExternalModeServer(self.link, self.target.params, self.target.taps,
                                             self.control, plan.token,
                                             base_rate_hz=scenario.base_rate_hz, rig=rig.name,
                                             signal_rates=rates)
            self.server.start()
        except BaseException:
            self.link.close()
            raise
        finally:
            if restore is not None:
                restore_thread(restore)

    # ---- construction pieces
    def _remote_controller(self, target: Target) -> RemoteController:
        plan = self.plan
        self.rc = RemoteController(
            self.link, self.boards, target.params, target.plant.encoder,
            target.add_tap, joint_names=target.joint_names, initial=target.initial,
            controller_node=self.ids[self.rig.controller],
            divisor=self.rig.controller_divisor, base_period_s=target.scenario.base_period_s,
            watchdog_periods=self.rig.watchdog_periods, halt_periods=self.rig.halt_periods,
            policy="degrade" if plan.degrade else "stop",
            sync_wait_s=plan.sync_wait_s, first_command_s=plan.first_command_s,
            lateness=self.lateness, max_lag_s=plan.max_lag_s)
        self.rc.log_event = self._log_event
        return self.rc

    def _log_event(self, event: dict[str, Any]) -> None:
        print(f"[target] {event.get('text') or event}", file=self.out, flush=True)
        self._log_event_record(event)

    def _log_event_record(self, event: dict[str, Any]) -> None:
        writer = self.target.log_writer
        if writer is not None and not writer.closed:
            writer.write_timing(event)

    def _final_records(self, status: RunStatus) -> None:
        """Safe-state hook, after the outputs went to 0 V: STOP to every node at once (so none
        takes the end for a lost target), then the link's figures into the log."""
        self._stop_nodes()
        writer = self.target.log_writer
        if writer is not None:
            writer.write_timing({"kind": "link", **self.link_summary()})

    def _stop_nodes(self) -> None:
        try:
            self.link.publish(COMMAND_TOPIC, Command(CommandCode.STOP, BROADCAST),
                              tick=self._tick())
        except Exception as e:  # the link may be gone; the nodes' timeouts take over
            print(f"[target] STOP to the nodes not sent: {e}", file=self.out, flush=True)

    # ---- bringing the rig up
    def connect(self) -> None:
        """Wait for the controller node (parameters synced) and every device's first sample;
        NodeMissingError names whoever did not answer within `ready_timeout_s`."""
        deadline = time.monotonic() + self.plan.ready_timeout_s
        if self.remote:
            self._connect_controller(deadline)
        try:
            self.boards.activate_devices()
            if self.boards.device_dac is not None:
                self.boards.device_dac.publish_sync()  # declares the publisher before the run
        except DeviceLinkError as e:
            joints = self.rig.joint_names
            missing = [device_process_name(self.rig, joints[j])
                       for j in self.boards.silent_joints()]
            raise NodeMissingError(missing, str(e)) from None

    def _connect_controller(self, deadline: float) -> None:
        name = self.rig.controller
        node = self.ids[name]

        def left() -> float:
            return max(0.0, deadline - time.monotonic())

        if not self.link.wait_for_node(node, left()):
            raise NodeMissingError([name], f"controller node {name!r} (node {node}) did not "
                                   f"answer a ping within {self.plan.ready_timeout_s} s")
        for topic in (SENSORS_TOPIC, PARAMS_TOPIC):
            if not self.link.wait_for_subscribers(topic, left()):
                raise NodeMissingError([name], f"controller node {name!r} has no subscriber "
                                       f"on {topic!r}")
        params, rc = self.target.params, self.rc
        assert rc is not None
        waiting = set(rc.relayed)  # sent again every 0.3 s until acked (a lossy link)
        while waiting and left() > 0:
            sent = {self.link.publish(PARAMS_TOPIC, ParamWrite(n, params.get(n)),
                                      tick=0).seq: n for n in sorted(waiting)}
            resend = time.monotonic() + 0.3
            while waiting and (wait := min(resend, deadline) - time.monotonic()) > 0:
                msg = rc.acks.wait(wait)
                if msg is None or msg.body.acked_seq not in sent:
                    continue
                if msg.body.status != AckStatus.OK:
                    raise NodeMissingError([name], f"controller node {name!r} refused "
                                           f"parameter {msg.body.name!r}: {msg.body.text}")
                waiting.discard(sent[msg.body.acked_seq])
        if waiting:
            raise NodeMissingError([name], f"controller node {name!r} did not acknowledge "
                                   f"parameters {sorted(waiting)}")
        rc.skip_relayed()
        # declare the sensor publisher now, not in the first tick (the node ignores tick -1)
        self.link.publish(SENSORS_TOPIC, SensorsIn((0,) * len(self.rig.joint_names)), tick=-1)

    # ---- running
    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    @property
    def started(self) -> bool:
        return self._thread is not None

    def start(self, duration_s: float | None = None) -> None:
        """Start the run in a thread (once; `connect` first)."""
        with self._lock:
            if self._thread is not None:
                raise RunControlError("this target has run already (a rig target runs once)")
            self._thread = NamedThread(target=self._run, args=(duration_s,),
                                            name="rig target", daemon=True)
            self._thread.start()

    def _run(self, duration_s: float | None) -> None:
        try:
            self._result = self.control.run(duration_s)
        except BaseException as e:
            self._error = e

    def stop(self) -> None:
        self.target.request_stop()

    def _tick(self) -> int:
        return self.rc.tick if self.rc is not None else self.control.tick

    # ---- while running
    def poll_statuses(self) -> None:
        """Collect the controller node's and the devices' status reports (print the others
        than link reports on `out`), and report the messages the link refused."""
        self._refusals.poll()
        if self.rc is not None:
            for msg in self.rc.status.drain():
                report = controller_link_report(msg)
                if report is not None:
                    self.controller_report = report
                    continue
                line = (f"controller node: {ControllerCode(msg.body.code).name}: "
                        f"{msg.body.text}")
                self.controller_statuses.append(line)
                print(f"[target] {line}", file=self.out, flush=True)
        per = QuadratureBoard.n_channels
        for j, c in self.devices.items():
            k = self.rig.joint_names.index(j)
            for msg in self.boards.device_quads[k // per].statuses(k % per):
                line = f"device channel {c}: {msg.body.text}"
                self.device_statuses.append(line)
                print(f"[target] {line}", file=self.out, flush=True)

    def wait(self, timeout_s: float | None = None) -> TargetResult | None:
        if self._thread is not None:
            self._thread.join(timeout_s)
        if self._error is not None:
            raise self._error
        return self._result

    # ---- reports
    def link_summary(self) -> dict[str, Any]:
        self.poll_statuses()
        out: dict[str, Any] = {"target": self.link.snapshot(),
                               "controller": self.controller_report,
                               "controller_statuses": self.controller_statuses[-50:],
                               "device_statuses": self.device_statuses[-50:]}
        if self.rc is not None:
            out["remote"] = self.rc.summary()
        return out

    def summary(self) -> dict[str, Any]:
        r = self._result
        out: dict[str, Any] = {"rig": self.rig.name, "started": self.started}
        if r is not None:
            out |= {"status": r.run.status.value, "ok": r.ok, "ticks": r.run.ticks,
                    "fault": None if r.run.fault is None else r.run.fault.message,
                    "errors": r.errors, "log": str(r.log_path) if r.log_path else None,
                    "log_samples": r.log_samples, "log_dropped": r.log_dropped,
                    "final_max_abs_joint_error_rad":
                        float(abs(r.final_joint_error).max()) if r.final_joint_error.size else 0,
                    "certificate": r.certificate}
        if self._error is not None:
            out["error"] = f"{type(self._error).__name__}: {self._error}"
        out["link"] = self.link_summary()
        if self.link_fifo is not None:
            out["link_threads_sched_fifo"] = {"ok": self.link_fifo.ok,
                                              "detail": self.link_fifo.detail}
        return out

    def close(self) -> None:
        """STOP to every node, then External Mode and the link closed; idempotent."""
        if self.link.closed:
            return
        self._stop_nodes()  # again: a run that never started, or a STOP lost at the end
        time.sleep(0.05)  # let it leave before the session closes
        self.server.close()
        self.link.close()


# ----------------------------------------------------------------------------- process

def _start_gate(stop: threading.Event) -> bool:
    """Wait for a line "start" on stdin; False on EOF or when `stop` is set."""
    got = threading.Event()

    def read() -> None:
        for line in sys.stdin:
            if line.strip() == "start":
                got.set()
                return
        stop.set()

    threading.Thread(target=read, name="start gate", daemon=True).start()
    while not (got.is_set() or stop.wait(0.05)):
        pass
    return got.is_set()


def run(plan: TargetPlan) -> int:
    """The target process (module docstring); its exit code."""
    sys.setswitchinterval(0.0005)  # the loop thread gets the GIL back quickly
    stop = threading.Event()
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, lambda *_: stop.set())
    parent = os.getppid()
    try:
        rt = RigTarget(plan)
    except (BrahmaError, OSError) as e:
        print(json.dumps({"ready": False, "error": str(e)}), flush=True)
        print(f"rig target: {e}", file=sys.stderr, flush=True)
        return 2
    try:
        try:
            rt.connect()
        except NodeMissingError as e:
            print(json.dumps({"ready": False, "error": str(e), "missing": e.missing}),
                  flush=True)
            print(f"rig target: {e}", file=sys.stderr, flush=True)
            return 2
        print(json.dumps({"ready": True, "rig": rt.rig.name, "listen": plan.listen,
                          "pid": os.getpid(), "joints": rt.rig.joint_names,
                          "physical": sorted(rt.devices)}), flush=True)
        if plan.wait_start and not _start_gate(stop):
            print("rig target: no start line (stdin closed or a signal); not run",
                  file=sys.stderr, flush=True)
            print(json.dumps(rt.summary(), default=str), flush=True)
            return 0
        rt.start(plan.duration_s)
        while not stop.wait(0.05):
            rt.poll_statuses()
            if not rt.running:
                break
            if os.getppid() != parent:
                print("rig target: the launcher is gone; stopping", file=sys.stderr)
                break
        if rt.running:
            rt.stop()
        result = rt.wait()
        if result is not None:
            print(result.summary(), file=sys.stderr, flush=True)
        summary = rt.summary()
        print(json.dumps(summary, default=str), flush=True)
        return 0 if result is None or result.ok else 1
    finally:
        rt.close()


def main(argv: Sequence[str] | None = None) -> int:
    return plan_main(TargetPlan, run, argv, "brahma.hil.nodes.target")


if __name__ == "__main__":
    sys.exit(main())
