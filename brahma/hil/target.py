"""The target (spec §5.3-5.4, §6): plant and controller in real time on the executive, with
the simulated boards between them, the parameter server, taps, the run log and the trace. The
loop is a diagram of blocks (`brahma.blocks`, docs/architecture.md), in two tasks:

    plant task (every base tick, 1 kHz)            controller task (every 4th tick, 250 Hz)
      pins     volts = DAC pins (IP220)               reference   theta_ref(t)
      plant    x += one fixed step with volts held    counters    counts (IP-Quadrature)
      shafts   encoder shafts = motor angles          controller  codes = servo(counts, theta_ref)
                                                      dac         DAC = codes
The controller block may be another with the same ports (the rig's remote controller).
In synchronous mode (default) both run in one thread, the controller first at its ticks, so it
reads the counts of the state at its own tick and its voltage acts over the next steps. In
multi-task mode each is a thread with its own period (§6): which one runs first when both are
released is up to the scheduler, and the lag of the counts it reads is measured (a Mailbox
stamped with the tick of the plant state behind the counts).

At every end (completed, stopped, fault, overrun) the executive's safe-state hook drives the DAC
outputs to 0 V (boards deactivated, or faulted with the reason) and taps one last sample of the
pin voltages and codes, so the log ends with what the outputs really were.

    target = Target(Scenario(), TargetOptions(log_path="run.mcap"))
    result = target.run(duration_s=10.0)      # or until target.request_stop()
    print(result.summary())
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from brahma import __version__
from brahma.blocks.block import Block
from brahma.blocks.boards import BoardSet, CounterRead, DacPins, DacWrite, EncoderShafts
from brahma.blocks.controller import CONTROLLER_TAPS, add_controller
from brahma.blocks.diagram import DiagramBuilder
from brahma.blocks.plant import PlantBlock
from brahma.blocks.plant_node import PlantNode, PlantNodeState
from brahma.blocks.servo import ServoBlock
from brahma.blocks.servo_node import ServoNode
from brahma.blocks.sim_boards import SimBoardSet
from brahma.control.design import GainDesign, design_gain
from brahma.errors import ConfigError
from brahma.hil.defaults import STATUS_EVERY_S
from brahma.hil.logpump import LogPump
from brahma.hil.rig_blocks import BlockEntry
from brahma.hil.safety import SafetyBlock, SafetyLimits
from brahma.hil.scenario import Scenario
from brahma.hil.target_params import ParamSchedule, ParamsFile, default_values
from brahma.logs import LogError, RunLogWriter
from brahma.model.params import HandModel, load_hand
from brahma.model.plant import build_plant
from brahma.rt import (
    Applied,
    Executive,
    ExecutiveConfig,
    FunctionTask,
    LagSummary,
    OverrunPolicy,
    RtSettings,
    RunResult,
    RunStatus,
    Tap,
    Task,
)
from brahma.rt.machine import MachineWindow
from brahma.rt.rtsetup import ThreadRestore, apply_thread, restore_thread
from brahma.rt.stats import LATENCY_EDGES_S

PLANT_TAPS = ("joint_angle", "motor_angle", "voltage", "motor_torque")
__all__ = ["CONTROLLER_TAPS", "PLANT_TAPS", "Target", "TargetOptions", "TargetResult"]


@dataclass(frozen=True)
class TargetOptions:
    """How the target runs (what runs is the `Scenario`).

    mode: "synchronous" (one thread) or "multitask" (a thread per task, §6).
    overrun: after a late step, "catch_up" (default: run the missed ticks back to back, so no
        tick is lost and the outputs equal an as-fast-as-possible run's), "skip" (the missed
        ticks are lost to every task, see `PlantTask`) or "stop".
    realtime: False = as fast as possible (synchronous only; for tests and offline runs).
    rt: the real-time settings to request (RtSettings.none() for none).
    log_path, trace_path: the MCAP run log and the Perfetto/Chrome trace JSON (None: none).
    trace_steps: steps kept per task in the trace (the last ones).
    status_every_s: a one-line status on `out` this often (0: never).
    tap_capacity: samples each tap's ring holds between two drains of the log pump.
    log_drain_s: how often the log pump drains the taps in a real-time run.
    helper_fifo_priority: SCHED_FIFO priority of the log writer and pump threads when `rt`
        requests SCHED_FIFO (below the tasks'; None: leave them at the normal scheduler).
    """

    mode: str = "synchronous"
    realtime: bool = True
    rt: RtSettings = field(default_factory=RtSettings)
    overrun: OverrunPolicy = field(default_factory=lambda: OverrunPolicy("catch_up"))
    log_path: Path | None = None
    trace_path: Path | None = None
    trace_steps: int = 10_000
    status_every_s: float = STATUS_EVERY_S
    tap_capacity: int = 8192
    log_drain_s: float = 0.02
    helper_fifo_priority: int | None = 1


@dataclass
class TargetResult:
    """A run's outcome: the executive's result plus what the target adds."""

    run: RunResult
    scenario: Scenario
    substeps: int
    plant_lost: int  # ticks skipped under the "skip" policy: plant time behind the ticks
    lag: LagSummary | None
    final_reference: np.ndarray
    final_measured_error: np.ndarray  # reference - measured angle, last controller sample
    final_joint_error: np.ndarray  # reference - true joint angle, last plant sample
    log_path: Path | None
    log_samples: int
    log_lost: int
    log_dropped: int
    param_changes: int
    param_changes_lost: int  # fell out of the bounded change log before the log took them
    trace_path: Path | None
    trace_dropped: dict[str, int]
    errors: list[str]
    helper_fifo: Applied | None = None  # SCHED_FIFO of the log writer and pump threads
    certificate: dict[str, Any] = field(default_factory=dict)  # `timing_certificate`

    @property
    def ok(self) -> bool:
        return self.run.status in (RunStatus.COMPLETED, RunStatus.STOPPED) and not self.errors

    def offsets(self) -> dict[int, int]:
        """Histogram of (tick of the plant state behind the counts read) - (controller tick)."""
        if self.lag is None:
            return {}
        return {-k: v for k, v in sorted(self.lag.histogram.items(), reverse=True)}

    def timing(self) -> dict[str, Any]:
        """The timing statistics as a JSON-able dict (the log's final /timing record)."""
        r = self.run
        return {"kind": "summary", "status": r.status.value, "mode": r.mode,
                "realtime": r.realtime, "ticks": r.ticks, "wall_s": r.wall_s, "cpu_s": r.cpu_s,
                "cpu_share": r.cpu_share,
                "tasks": {t.name: asdict(t) for t in r.reports()},
                "rt": r.rt.lines() + ([] if self.helper_fifo is None else [
                    f"helper threads SCHED_FIFO: ok={self.helper_fifo.ok} "
                    f"({self.helper_fifo.detail})"]),
                "fault": None if r.fault is None else {
                    "task": r.fault.task, "tick": r.fault.tick, "message": r.fault.message},
                "safe_state_errors": list(r.safe_state_errors),
                "plant_ticks_lost": self.plant_lost,
                "counts_state_offset_ticks": {str(k): v for k, v in self.offsets().items()},
                "certificate": self.certificate}

    def summary(self) -> str:
        """The printed summary: timing per task, RT settings, lag, tracking, outputs."""
        r, sc = self.run, self.scenario
        lines = [f"brahma target: {r.status.value} after {r.ticks} ticks "
                 f"({r.ticks * r.base_period_s:.3f} s simulated, wall {r.wall_s:.3f} s); "
                 f"{r.mode}, {'real time' if r.realtime else 'as fast as possible'}; "
                 f"plant {sc.base_rate_hz:g} Hz ({sc.integrator}, {self.substeps} substep(s)), "
                 f"controller {sc.base_rate_hz / sc.controller_divisor:g} Hz",
                 r.table()]
        if self.helper_fifo is not None:
            h = self.helper_fifo
            lines.append(f"[log writer, log pump threads] SCHED_FIFO: "
                         f"{'ok' if h.ok else 'FAILED'} ({h.detail})")
        if self.certificate:
            lines.append(certificate_line(self.certificate))
        if self.plant_lost:
            lines.append(f"plant ticks lost to skipped ticks: {self.plant_lost} (the plant's "
                         "simulated time is that far behind the tick clock)")
        if self.lag is not None:
            lines.append("state behind the counts the controller read, its tick minus the "
                         "controller's (0: its own tick, 1: the plant had stepped first, < 0: "
                         f"the plant was behind; ticks: reads): {self.offsets()}")
        lines.append(f"tracking at the end: max |ref - measured| "
                     f"{_maxabs(self.final_measured_error):.3g} rad, max |ref - joint| "
                     f"{_maxabs(self.final_joint_error):.3g} rad (max |ref| "
                     f"{_maxabs(self.final_reference):.3g} rad)")
        if self.log_path is not None:
            lines.append(f"log {self.log_path}: {self.log_samples} samples, "
                         f"{self.log_lost} lost (overwritten in a tap), {self.log_dropped} "
                         f"dropped (writer behind), {self.param_changes} parameter changes "
                         f"after the initial values"
                         + (f" ({self.param_changes_lost} more not logged: they fell out of "
                            f"the change log)" if self.param_changes_lost else ""))
        if self.trace_path is not None:
            lines.append(f"trace {self.trace_path} (steps dropped from the ring: "
                         f"{self.trace_dropped})")
        if r.fault is not None and r.fault.traceback:
            lines.append(r.fault.traceback.rstrip())
        lines.extend(f"error: {e}" for e in self.errors)
        return "\n".join(lines)


def timing_certificate(run: RunResult, machine: dict[str, Any],
                       controller: dict[str, Any] | None) -> dict[str, Any]:
    """What every run's report carries (issue 12): the tick's wake-up latency (histogram over
    `LATENCY_EDGES_S`, percentiles), overruns and skipped activations per task, the remote
    loop's sensor-to-command latency and watchdog trips (`controller`, a rig with a controller
    node), and the machine's load, steal and this process's memory over the run."""
    lat = None if run.tick is None else run.tick.latency
    return {"latency_edges_s": list(LATENCY_EDGES_S), "realtime": run.realtime,
            "wake_latency": None if lat is None else asdict(lat),
            "overruns": {t.name: t.overruns for t in run.reports()},
            "skipped": {t.name: t.skipped for t in run.reports()},
            **(controller or {}), "machine": machine}


def certificate_line(c: dict[str, Any]) -> str:
    """The certificate in one line of the printed summary."""
    def ms(v: float | None) -> str:
        return "-" if v is None else f"{v * 1e3:.2f}"

    parts = []
    lat = c.get("wake_latency")
    if lat:
        parts.append(f"wake-up p50/p99/max {ms(lat['p50_s'])}/{ms(lat['p99_s'])}/"
                     f"{ms(lat['max_s'])} ms")
    s2c = c.get("sensor_to_command")
    if s2c and s2c.get("count"):
        parts.append(f"sensor-to-command p50/p99/max {ms(s2c['p50_s'])}/{ms(s2c['p99_s'])}/"
                     f"{ms(s2c['max_s'])} ms")
    if "watchdog_trips" in c:
        parts.append(f"{c['watchdog_trips']} watchdog trip(s) (deadline "
                     f"{ms(c['watchdog_deadline_s'])} ms)")
    m = c.get("machine") or {}
    if m:
        steal = m.get("steal_pct")
        mem = m.get("memory_bytes") or {}
        parts.append("load " + "/".join(f"{x:.2f}" for x in m["load_avg_start"]) + " -> "
                     + "/".join(f"{x:.2f}" for x in m["load_avg_end"])
                     + ("" if steal is None else f", steal {steal:.1f} %")
                     + "".join(f", {k.replace('_', ' ')} {v / 2**20:.0f} MiB"
                               for k, v in mem.items()))
    return "timing certificate: " + "; ".join(parts)


def _maxabs(a: np.ndarray) -> float:
    return float(np.max(np.abs(a))) if np.size(a) else 0.0


class Target:
    """Builds the rig for a scenario and runs it (module docstring). One run per object."""

    def __init__(self, scenario: Scenario | None = None, options: TargetOptions | None = None,
                 *, hand: HandModel | None = None, params_file: ParamsFile | None = None,
                 out: TextIO | None = None, boards: BoardSet | None = None,
                 controller: Callable[[Target], Block] | None = None,
                 reference: Callable[[Target], Block] | None = None,
                 task_wrapper: Callable[[Target, Task, int], Task] | None = None,
                 safety: SafetyLimits | None = None) -> None:
        """`boards` replaces the simulated board set (same `BoardSet` interface, e.g. some
        channels on device nodes); `controller(target)` builds the block that stands in for
        the local servo (the same ports: counts and theta_ref in; dac_codes, measured_angle,
        error, command out), e.g. the rig's `remote_controller.RemoteController`; a block with
        `writes_outputs` True latches the DAC itself. `reference(target)` builds the block in
        place of the tunable reference generator (its first output is theta_ref, rad; the
        reference.* parameters are then not the target's). `task_wrapper(target, task, divisor)`
        stands in for each task in the executive (keeping its name), e.g. live timing and the
        E-stop gate of `brahma.hil.external.target_control`."""
        self.scenario = sc = scenario or Scenario()
        self.options = opt = options or TargetOptions()
        self.out = out or sys.stderr
        self.hand = hand or load_hand()
        self.design: GainDesign = design_gain(self.hand, sc.fingers, sc.eigenvalues,
                                              sc.posture)
        model = build_plant(self.hand, sc.fingers, coupling=sc.coupling, armature=sc.armature,
                            posture=sc.posture)
        self.joint_names = j = model.joint_names
        self.plant = PlantNode(model, sc.base_period_s, sc.integrator, sc.substeps)
        self.servo = ServoNode(self.design.K, self.design.E, self.plant.encoder,
                               sc.controller_period_s)
        self.boards = boards if boards is not None else SimBoardSet(len(j), self.plant.encoder)
        self.initial = initial = default_values(sc, j, self.design.K)
        if params_file is not None:
            initial.update(params_file.initial)
        self.builder = b = DiagramBuilder(sc.base_rate_hz)
        self.params, self.taps = b.params, b.taps
        self._tap_info: dict[str, dict[str, str]] = {}  # taps other parts add (`add_tap`)
        D = sc.controller_divisor
        counters = b.add(CounterRead(self.boards, j, D), "controller")
        ctrl = controller(self) if controller is not None else \
            ServoBlock(self.servo, j, D, initial["K"], enable=initial["output.enable"],
                       name="controller")
        self.controller = add_controller(
            b, counters.output("counts"), ctrl, j, D, initial,
            reference=None if reference is None else reference(self))
        if not getattr(ctrl, "writes_outputs", False):
            dac = b.add(DacWrite(self.boards, j, D), "controller")
            b.connect(ctrl.output("dac_codes"), dac.input("codes"))
        pins = b.add(DacPins(self.boards, j), "plant")
        plant = self.plant_block = b.add(PlantBlock(self.plant, j), "plant")
        shafts = b.add(EncoderShafts(self.boards, j), "plant")
        b.connect(pins.output("volts"), plant.input("volts"))
        b.connect(plant.output("shaft_angle"), shafts.input("motor_angle"))
        b.connect(shafts.output("sample_tick"), counters.input("sample_tick"))
        for name in PLANT_TAPS:
            b.export_tap(plant.output(name), name)
        for i, entry in enumerate(sc.blocks):
            self._add_block(i, entry)
        self.safety = None if safety is None else self._add_safety(safety, D)
        self.diagram = b.build(tap_capacity=opt.tap_capacity)
        self._tap_info = {**self.diagram.tap_info, **self._tap_info}
        self.controller_task = self.diagram.task("controller")
        self.plant_task = self.diagram.task("plant")
        self.schedule = ParamSchedule(self.params, params_file.schedule if params_file else (),
                                      sc.base_rate_hz)
        config = ExecutiveConfig(
            base_rate_hz=sc.base_rate_hz, mode=opt.mode, realtime=opt.realtime,  # type: ignore[arg-type]
            overrun=opt.overrun, rt=opt.rt,
            trace_capacity=opt.trace_steps if opt.trace_path is not None else 0)
        self.executive = Executive(config, params=self.params)
        self.diagram.install(self.executive, None if task_wrapper is None else
                             lambda task: task_wrapper(self, task, task.divisor))
        self.executive.add_boundary_hook(self.schedule)
        self.executive.add_boundary_hook(self._check_log)
        self._pump: LogPump | None = None
        self._log_loss_seen = (0, 0)
        self._log_warned_ns = 0
        if not opt.realtime:  # as fast as possible: the executive drains the taps itself
            drain_every = max(1, min(opt.tap_capacity // 2, 256))
            self.executive.add_task(FunctionTask("log", self._drain), divisor=drain_every)
        self.executive.add_safe_state(self._safe_state)
        self._ran = False
        self._machine: dict[str, Any] = {}  # the machine over the run (`MachineWindow`)
        self._stop_requested = threading.Event()

    @property
    def log_writer(self) -> RunLogWriter | None:
        """The run log's writer while `run` is running (None before, or without a log): for
        event records on its /timing channel from other threads."""
        return None if self._pump is None else self._pump.writer

    def _add_safety(self, limits: SafetyLimits, divisor: int) -> SafetyBlock:
        """The safety monitor after the controller (`brahma.hil.safety`): its measured angles,
        commands and reference."""
        b, ctrl = self.builder, self.controller
        if limits.joint_names != tuple(self.joint_names):
            raise ConfigError(f"safety limits for joints {limits.joint_names}, the target has "
                              f"{self.joint_names}")
        mon = b.add(SafetyBlock(limits, divisor), "controller")
        b.connect(ctrl.output("measured_angle"), mon.input("theta"))
        b.connect(ctrl.output("command"), mon.input("u"))
        b.connect(b.source_of(ctrl.input("theta_ref")), mon.input("theta_ref"))
        return mon

    def _add_block(self, i: int, entry: BlockEntry) -> None:
        """A rig's extra block: in the task of the block it reads, every output tapped."""
        b = self.builder
        source, port = entry.input.split(".")
        try:
            src = b.block(source).output(port)
            block = b.add(entry.make(src.spec, src.block.divisor), b.task_of(source))
            b.connect(src, block.input(block.inputs[0].name))
        except ConfigError as e:
            raise ConfigError(f"blocks[{i}] ({entry.kind} {entry.name!r}): {e}") from None
        for out in block.outputs:
            b.export_tap(block.output(out.name), f"{block.name}.{out.name}")

    @property
    def plant_state(self) -> PlantNodeState:
        """The simulated plant's per-run state (x, the held input)."""
        return self.diagram.state(self.plant_block)

    def signal(self, tap: str) -> np.ndarray:
        """The last value of one of the diagram's tapped signals (PLANT_TAPS, CONTROLLER_TAPS)."""
        return self.diagram.tapped(tap)

    def add_tap(self, name: str, shape: tuple[int, ...], unit: str, doc: str) -> Tap:
        """Another part's tap (before `run`): logged and described like the target's own."""
        tap = self.taps.add(name, shape, capacity=self.options.tap_capacity)
        self._tap_info[name] = {"unit": unit, "doc": doc}
        return tap

    # ---- control
    def request_stop(self) -> None:
        """End the run after the current tick (safe from signal handlers and other threads)."""
        self._stop_requested.set()
        self.executive.request_stop()

    def metadata(self) -> dict[str, Any]:
        """The run log's metadata record."""
        sc, opt = self.scenario, self.options
        return {
            "program": f"brahma target {__version__}", "scenario": asdict(sc),
            "joints": list(self.joint_names), "substeps": self.plant.substeps,
            "mode": opt.mode, "realtime": opt.realtime,
            "controller": {"design": "eigenstructure assignment (Eq. 4.12-4.15) on the rigid, "
                                     "reduced-armature linear model",
                           "eigenvalues": [str(v) for v in self.design.eigenvalues.real],
                           "cond_V": self.design.cond_V, "Ts_s": sc.controller_period_s},
            "boards": self.boards.slots(), "channels": self.boards.channel_map(),
            "taps": dict(self._tap_info),
            "schedule_ticks": self.schedule.ticks,
        }

    def run(self, duration_s: float | None = None) -> TargetResult:
        """Run for `duration_s` (None: until `request_stop`, e.g. from a signal handler)."""
        if self._ran:
            raise RuntimeError("a Target runs once; build a new one")
        self._ran = True
        helper, restore = self._helper_priority()
        try:
            return self._run(duration_s, helper)
        finally:
            if restore is not None:
                restore_thread(restore)

    def _helper_priority(self) -> tuple[Applied | None, ThreadRestore | None]:
        """The log writer and log pump threads inherit the calling thread's policy: make it
        SCHED_FIFO at `helper_fifo_priority` while they are created, so that other processes
        cannot preempt a helper thread while it holds the GIL the real-time thread waits for
        (bench/bench_target.py measured it: 5x fewer skipped ticks under load)."""
        opt = self.options
        if opt.rt.fifo_priority is None or opt.helper_fifo_priority is None:
            return None, None
        thread_rt, restore = apply_thread(RtSettings.none(), opt.helper_fifo_priority)
        return thread_rt.sched_fifo, restore

    def _run(self, duration_s: float | None, helper: Applied | None) -> TargetResult:
        opt = self.options
        writer = None
        if opt.log_path is not None:
            writer = RunLogWriter(opt.log_path, self.metadata(),
                                  overflow="drop" if opt.realtime else "block")
        fields = {n: self.joint_names for n in self.taps.names()
                  if self.taps[n].shape == (len(self.joint_names),)}
        self._pump = pump = LogPump(self.taps, writer, self.params,
                                    self.executive.config.base_period_s, fields)
        errors: list[str] = []
        result: RunResult | None = None
        try:
            if writer is not None:
                for name in self.params.names():  # the initial values, as version 0 at tick 0
                    writer.write_param(name, 0, 0, self.params.get(name), t=0.0)
            self.boards.set_motor_angles(self.plant.motor_angles(self.plant_state))
            self.boards.bring_up()  # counters read 0 at the initial shafts
            self.schedule.prime()
            pump.start(opt.log_drain_s, self._status if opt.status_every_s > 0 else None,
                       opt.status_every_s, drain=opt.realtime)
            if self._stop_requested.is_set():
                self.executive.request_stop()
            window = MachineWindow.start()
            result = self.executive.run(duration_s=duration_s)
            self._machine = window.stop()
        finally:
            try:
                pump.stop()
            except Exception as exc:
                errors.append(f"log pump: {exc}")
            if pump.error is not None:
                errors.append(f"log pump: {pump.error!r}")
            self.boards.shut_down()
            target_result = None if result is None else self._result(result, pump, errors,
                                                                     helper)
            if writer is not None:
                try:
                    if target_result is not None:
                        writer.write_timing(target_result.timing())
                    writer.close()
                except Exception as exc:
                    errors.append(f"run log: {exc}")
        if opt.trace_path is not None and result.trace is not None:
            result.trace.write_json(opt.trace_path)
        return target_result

    # ---- internals
    def _check_log(self, tick: int) -> None:
        """Boundary hook: a run log that can no longer be written (a full disk, an I/O error)
        faults the run at once, into the safe state: a run does not go on unlogged."""
        pump = self._pump
        if pump is None or pump.writer is None:
            return
        error = pump.error or pump.writer.error
        if error is not None:
            raise LogError(f"run log {pump.writer.path} can no longer be written ({error}); "
                           f"the run stops")
        if tick % 100 == 0:
            self._warn_log_loss(tick)

    @property
    def log_loss(self) -> tuple[int, int]:
        """Samples the run log lost so far: (dropped by a writer that fell behind, overwritten
        in the taps' rings before the log pump took them)."""
        pump = self._pump
        return (0, 0) if pump is None else (pump.dropped, sum(pump.lost.values()))

    def _warn_log_loss(self, tick: int) -> None:
        """A log falling behind is never silent: a warning on the console and an event in the
        log when the loss grew (at most one a second)."""
        loss = self.log_loss
        now = time.monotonic_ns()
        if loss == self._log_loss_seen or now - self._log_warned_ns < 1_000_000_000:
            return
        self._log_loss_seen, self._log_warned_ns = loss, now
        dropped, lost = loss
        text = (f"run log behind at tick {tick}: {dropped} samples dropped by the writer, "
                f"{lost} overwritten before the log pump took them, so far")
        print(f"[target] WARNING {text}", file=self.out, flush=True)
        writer = self.log_writer
        if writer is not None:
            writer.write_timing({"kind": "event", "source": "log", "event": "log_behind",
                                 "tick": tick, "dropped": dropped, "lost": lost, "text": text})

    def _drain(self, tick: int, t: float) -> None:
        if self._pump is not None:
            self._pump.drain()

    def _safe_state(self, status: RunStatus) -> None:
        """Outputs to 0 V, then tap the pins, so the log ends with the real output values."""
        reason = None if status in (RunStatus.COMPLETED, RunStatus.STOPPED) else \
            f"run ended with status {status.value}"
        self.boards.safe_state(reason)
        tick = max(self.plant_task.last_tick, self.controller_task.last_tick) + 1
        t = tick * self.executive.config.base_period_s
        self.taps["voltage"].write(tick, t, self.boards.dac_volts())
        self.taps["dac_code"].write(tick, t, self.boards.dac_codes())

    def _status(self) -> None:
        """The periodic status line (and a "progress" record in the log's /timing)."""
        err, cmd = self.signal("error"), self.signal("command")
        pump = self._pump
        tick = self.plant_task.last_tick
        log = ""
        if pump is not None and pump.writer is not None:
            log = (f"  log {sum(pump.samples.values())} samples ({sum(pump.lost.values())} "
                   f"lost, {pump.dropped} dropped)")
            pump.writer.write_timing({
                "kind": "progress", "tick": tick, "plant_ticks_lost": self.plant_task.missed,
                "max_abs_error_rad": _maxabs(err), "max_abs_command_v": _maxabs(cmd),
                "log_samples": sum(pump.samples.values()),
                "log_lost": sum(pump.lost.values()), "log_dropped": pump.dropped})
        print(f"[target] t {tick * self.scenario.base_period_s:8.2f} s  tick {tick:>8}  "
              f"lost {self.plant_task.missed:>5}  |ref-meas| max "
              f"{_maxabs(err):.2e} rad  |u| max {_maxabs(cmd):5.2f} V{log}",
              file=self.out, flush=True)

    def _result(self, run: RunResult, pump: LogPump, errors: list[str],
                helper: Applied | None) -> TargetResult:
        if run.safe_state_errors:
            errors.extend(f"safe state: {e}" for e in run.safe_state_errors)
        ref = self.signal("reference").copy()
        joint = self.taps["joint_angle"]
        last_joint = joint.read_since(max(0, joint.count - 1)).values
        joint_err = ref - last_joint[-1] if len(last_joint) else np.zeros(0)
        return TargetResult(
            run=run, scenario=self.scenario, substeps=self.plant.substeps,
            plant_lost=self.plant_task.missed,
            lag=self.diagram.edge_lag(self.builder.block("counters").input("sample_tick")),
            final_reference=ref,
            final_measured_error=self.signal("error").copy(), final_joint_error=joint_err,
            log_path=self.options.log_path, log_samples=sum(pump.samples.values()),
            log_lost=sum(pump.lost.values()), log_dropped=pump.dropped,
            param_changes=pump.param_changes, param_changes_lost=pump.param_changes_lost,
            trace_path=self.options.trace_path,
            trace_dropped={} if run.trace is None else run.trace.dropped(), errors=errors,
            helper_fifo=helper, certificate=timing_certificate(
                run, self._machine, getattr(self.controller, "timing_facts", dict)()))

