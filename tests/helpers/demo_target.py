"""A small real-time target with External Mode, for tests and demos (until `brahma target`).

    python -m helpers.demo_target --listen tcp/127.0.0.1:7450 --token s3cret --autostart

Plant (1 kHz): the reduced DC motor model of the Appendix C servo (Maxon RE 25 data of spec §3,
armature as a gain) with a load inertia, state [θ, ω], first order in speed, discretized exactly
(zero-order hold). Controller (250 Hz, Ts = 4 ms as in Appendix C), parameter `mode`:
  "p":     u = sat(kp (r − θ)), ±10 V
  "servo": u = sat(K [θ; ω; z]), z' = r − θ (Eq. 4.4-4.7, `brahma.control.servo`)
The reference r is `ref_shape` (sine, pulse, half_sine, zero) of `ref_amplitude` and
`ref_period_s`. E-stop latches u = 0 from the next controller step until reset.

Both are blocks of a diagram (`brahma.blocks`, docs/architecture.md), in two tasks, the plant's
first at a tick both run at:

    task "plant" (every base tick, 1 kHz)           task "controller" (every 4th tick, 250 Hz)
      plant       [θ, ω] += one ZOH step, u held      reference        r(t)
      plant_taps  speed, torque                       controller       u = P or servo (r, [θ, ω])
                                                      controller_taps  reference, position, error,
                                                                       voltage
    plant.state (at_end) -> controller.state,   controller.voltage -> plant.voltage

Taps: reference, position, error, voltage (controller, 250 Hz); speed, torque (plant, 1 kHz;
torque = Km (u − Kb ω)/Ra), all scalars. It prints one JSON line {"ready": true, ...} on stdout
when the External Mode server listens, and exits on SIGTERM/SIGINT, or after --idle-timeout-s
without a request.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from brahma.blocks.block import Block, Context
from brahma.blocks.diagram import Diagram, DiagramBuilder, DiagramTask
from brahma.control.appendix_c import reduced_motor
from brahma.control.linear_model import LinearModel, make_linear_model, save_linear_model
from brahma.control.references import half_wave_sine, pulse
from brahma.control.servo import ServoController, ServoState
from brahma.control.servo_design import servo_gain
from brahma.hil.defaults import BASE_RATE_HZ, CONTROLLER_DIVISOR  # 250 Hz, Ts = 4 ms
from brahma.hil.external.protocol import RunReport
from brahma.hil.external.server import DEFAULT_PORT, ExternalModeServer, RunControlError
from brahma.hil.external.timing import TimedTask
from brahma.hil.spawn import ReadyProcess
from brahma.rt import Executive, ExecutiveConfig, ParamSpec, RtSettings, TapSet
from brahma.rt.result import RunResult, RunStatus
from brahma.rt.threads import NamedThread
from brahma.sim.integrators import zoh_matrices
from brahma.wire.link import free_local_port
from brahma.wire.schema import NodeState
from helpers import helpers_env

U_MAX = 10.0  # V
DEFAULT_EIGS = (-8 + 8j, -8 - 8j, -20.0)
STATE_UNIT = "rad, rad/s"  # the plant's state [theta, omega]


@dataclass(frozen=True)
class MotorParams:
    """RE 25 (spec §3) with a load inertia on the shaft (the demo's choice, for a slow loop)."""

    Ra: float = 5.29  # ohm
    Km: float = 35.6e-3  # N m / A
    Kb: float = 35.6e-3  # V s / rad
    J_rotor: float = 10.6e-7  # kg m^2
    b_viscous: float = 7.7e-7  # N m s / rad
    J_load: float = 2e-5  # kg m^2


def motor_model(p: MotorParams = MotorParams()) -> LinearModel:
    """x = [θ, ω], u = [V], y = x, tracked w = θ."""
    A, B = reduced_motor(p.Ra, p.Km, p.Kb, p.J_rotor, p.b_viscous, p.J_load)
    return make_linear_model(A, B, E=[[1.0, 0.0]], state_names=["theta", "omega"],
                             input_names=["voltage"], output_names=["theta", "omega"],
                             source="demo motor")


def default_gain(model: LinearModel) -> np.ndarray:
    return np.array(servo_gain(model, np.array(DEFAULT_EIGS))[1].K)


def reference(shape: str, amplitude: float, period_s: float, t: float) -> float:
    if shape == "sine":
        return amplitude * float(np.sin(2 * np.pi * t / period_s))
    if shape == "pulse":
        return float(pulse(t, amplitude, period_s))
    if shape == "half_sine":
        return float(half_wave_sine(t, amplitude, 2 * np.pi / period_s).position)
    return 0.0


@dataclass
class MotorState:
    x: np.ndarray  # [θ, ω] after the last step
    last_tick: int = -1


class DemoMotorBlock(Block):
    """The plant: x <- Ad x + Bd u per tick (exact ZOH of the linear motor); over ticks the loop
    skipped too, so the state at tick k is the state at time k·dt. Outputs the state after the
    step (`at_end`, to the controller), the speed and torque Km (u − Kb ω)/Ra after it."""

    def __init__(self, model: LinearModel, p: MotorParams, dt: float,
                 name: str = "plant") -> None:
        super().__init__(name, 1)
        Ad, Bd = zoh_matrices(model.A, model.B, dt)
        self.Ad, self.Bd = Ad, Bd[:, 0].copy()
        self.p = p
        self.declare_input("voltage", 1, "V", ("voltage",), doc="armature voltage, held")
        self.declare_output("state", 2, STATE_UNIT, ("theta", "omega"), at_end=True,
                            doc="[θ, ω] at the end of the step")
        self.declare_output("speed", 1, "rad/s", ("omega",), doc="ω after the step")
        self.declare_output("torque", 1, "N*m", ("torque",),
                            doc="Km (u − Kb ω)/Ra after the step")

    def create_state(self) -> MotorState:
        return MotorState(np.zeros(2))

    def reset(self, state: MotorState) -> None:
        state.x[:] = 0.0

    def step(self, ctx: Context, state: MotorState) -> None:
        tick, last = ctx.tick, state.last_tick
        steps = 1 if last < 0 or tick <= last else min(tick - last, 1000)
        state.last_tick = tick
        u = ctx.u[0][0]
        x = state.x
        for _ in range(steps):
            x = self.Ad @ x + self.Bd * u
        state.x = x
        p, (y_state, y_speed, y_torque) = self.p, ctx.y
        y_state[:] = x
        y_speed[0] = x[1]
        y_torque[0] = p.Km * (u - p.Kb * x[1]) / p.Ra


class DemoReferenceBlock(Block):
    """r(t) = `reference(ref_shape, ref_amplitude, ref_period_s, t)`."""

    def __init__(self, divisor: int, name: str = "reference") -> None:
        super().__init__(name, divisor)
        self.declare_param("ref_shape", ParamSpec(
            "enum", choices=("sine", "pulse", "half_sine", "zero"), doc="reference"), "sine")
        self.declare_param("ref_amplitude", ParamSpec("float", range=(-50.0, 50.0), unit="rad"),
                           5.0)
        self.declare_param("ref_period_s", ParamSpec("float", range=(0.05, 60.0), unit="s"),
                           2.0)
        self.declare_output("reference", 1, "rad", ("theta_ref",), doc="reference r")

    def step(self, ctx: Context, state: None) -> None:
        p = ctx.params
        ctx.y[0][0] = reference(p["ref_shape"], p["ref_amplitude"], p["ref_period_s"], ctx.t)


@dataclass
class ControllerState:
    servo: ServoState
    k_version: int = -1  # the version of K the servo runs (-1: K at the first step)
    mode: str = "p"  # the mode of the last step


class DemoControllerBlock(Block):
    """P or servo position control of the plant's state (module docstring). `hold` (the E-stop
    latch, set between steps) gives u = 0."""

    def __init__(self, model: LinearModel, K0: np.ndarray, divisor: int, Ts: float,
                 name: str = "controller") -> None:
        super().__init__(name, divisor)
        self.servo = ServoController(K0, model.E, u_max=U_MAX, Ts=Ts)
        self.declare_param("mode", ParamSpec("enum", choices=("p", "servo"), doc="controller"),
                           "p")
        self.declare_param("kp", ParamSpec("float", range=(0.0, 20.0), unit="V/rad",
                                           doc="P gain (mode p)"), 0.85)
        self.declare_param("K", ParamSpec(
            "float", shape=K0.shape, range=(-1e3, 1e3),
            doc="servo gain u = K [theta; omega; z] (mode servo)"), K0)
        self.declare_input("reference", 1, "rad", ("theta_ref",))
        self.declare_input("state", 2, STATE_UNIT, ("theta", "omega"))
        self.declare_output("position", 1, "rad", ("theta",), doc="θ")
        self.declare_output("error", 1, "rad", ("error",), doc="r − θ")
        self.declare_output("voltage", 1, "V", ("voltage",), doc="u")
        self.hold = False

    def create_state(self) -> ControllerState:
        return ControllerState(self.servo.create_state())

    def reset(self, state: ControllerState) -> None:
        self.servo.reset(state.servo)

    def step(self, ctx: Context, s: ControllerState) -> None:
        p = ctx.params
        if p.versions["K"] != s.k_version:
            self.servo.set_gains(p["K"])
            s.k_version = p.versions["K"]
        mode = p["mode"]
        if mode != s.mode:
            self.servo.reset(s.servo)
            s.mode = mode
        r_vec, x = ctx.u
        r, theta = float(r_vec[0]), float(x[0])
        e = r - theta
        if self.hold:
            u = 0.0
        elif mode == "p":
            u = min(max(p["kp"] * e, -U_MAX), U_MAX)
        else:
            u = float(self.servo.step(s.servo, x, r_vec)[0])
        for y, v in zip(ctx.y, (theta, e, u), strict=True):
            y[0] = v


class ScalarTaps(Block):
    """Each input (one value) written to a scalar tap (shape ()) of its name in `taps`, after the
    blocks that feed it (`DiagramBuilder.export_tap` taps a port as a vector, shape (size,))."""

    def __init__(self, name: str, taps: TapSet, units: Mapping[str, str], divisor: int) -> None:
        super().__init__(name, divisor)
        for signal_name, unit in units.items():
            self.declare_input(signal_name, 1, unit, (signal_name,))
        self.tap_names = tuple(units)
        self._taps = [taps.add(n) for n in self.tap_names]

    def step(self, ctx: Context, state: None) -> None:
        for tap, u in zip(self._taps, ctx.u, strict=True):
            tap.write(ctx.tick, ctx.t, u[0])


@dataclass(frozen=True)
class DemoDiagram:
    """The built diagram and its blocks."""

    diagram: Diagram
    plant: DemoMotorBlock
    controller: DemoControllerBlock
    taps: tuple[ScalarTaps, ...]


def demo_diagram(model: LinearModel, motor: MotorParams) -> DemoDiagram:
    """The plant and controller tasks (module docstring); the plant's task is added first."""
    b = DiagramBuilder(BASE_RATE_HZ)
    d = CONTROLLER_DIVISOR
    plant = b.add(DemoMotorBlock(model, motor, 1.0 / BASE_RATE_HZ), task="plant")
    plant_taps = b.add(ScalarTaps("plant_taps", b.taps, {"speed": "rad/s", "torque": "N*m"}, 1),
                       task="plant")
    control = b.add(DemoControllerBlock(model, default_gain(model), d, d / BASE_RATE_HZ),
                    task="controller")
    ref = b.add(DemoReferenceBlock(d), task="controller")
    control_taps = b.add(ScalarTaps("controller_taps", b.taps, {
        "reference": "rad", "position": "rad", "error": "rad", "voltage": "V"}, d),
        task="controller")
    for src, dst in ((plant.output("speed"), plant_taps.input("speed")),
                     (plant.output("torque"), plant_taps.input("torque")),
                     (plant.output("state"), control.input("state")),
                     (control.output("voltage"), plant.input("voltage")),
                     (ref.output("reference"), control.input("reference")),
                     *((blk.output(n), control_taps.input(n)) for blk, n in (
                         (ref, "reference"), (control, "position"), (control, "error"),
                         (control, "voltage")))):
        b.connect(src, dst)
    return DemoDiagram(b.build(), plant, control, (plant_taps, control_taps))


class DemoTarget:
    """The executive running the diagram's tasks, and the `RunControl` that External Mode
    drives."""

    def __init__(self, rt: RtSettings | None = None, motor: MotorParams = MotorParams()) -> None:
        self.model = motor_model(motor)
        self.demo = demo_diagram(self.model, motor)
        self.diagram = diagram = self.demo.diagram
        self.params, self.taps = diagram.params, diagram.taps
        self._control: DiagramTask = diagram.task("controller")
        self._voltage_in = diagram.mailboxes["plant.voltage"]  # the plant's held voltage
        self.executive = Executive(ExecutiveConfig(base_rate_hz=BASE_RATE_HZ,
                                                   rt=rt or RtSettings.none()), self.params)
        self.timed: list[TimedTask] = []
        diagram.install(self.executive, wrap=self._timed)
        self.executive.add_boundary_hook(self._on_tick)
        self.executive.add_safe_state(self._safe_state)
        self.tick = -1
        self.last_result: RunResult | None = None
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()

    def _timed(self, task: DiagramTask) -> TimedTask:
        timed = TimedTask(task, divisor=task.divisor, base_rate_hz=BASE_RATE_HZ)
        self.timed.append(timed)
        return timed

    def _on_tick(self, tick: int) -> None:
        self.tick = tick

    def _zero_voltage(self) -> None:
        self._voltage_in.write(np.zeros(1), max(self.tick, 0))

    def _safe_state(self, status: RunStatus) -> None:
        self._zero_voltage()

    def _run(self) -> None:
        self.last_result = self.executive.run()

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    @property
    def estopped(self) -> bool:
        return self._control.hold

    def signal_rates(self) -> dict[str, float]:
        """Sample rate of each tap (Hz): the rate of the task that writes it."""
        return {n: BASE_RATE_HZ / s.divisor for s in self.demo.taps for n in s.tap_names}

    # ---- RunControl
    def start(self) -> int:
        with self._lock:
            if self.running:
                raise RunControlError("the run is already running")
            if self.estopped:
                raise RunControlError("E-stop is latched: reset first")
            for task in self.timed:
                task.reset()
            self.tick = -1
            self._thread = NamedThread(target=self._run, name="demo:executive",
                                            daemon=True)
            self._thread.start()
            return 0

    def stop(self) -> int:
        with self._lock:
            if self.running:  # a stop request with no run would end the next run at once
                self.executive.request_stop()
                self._thread.join(5.0)
            return self.tick

    def reset(self) -> int:
        tick = self.stop()
        with self._lock:
            demo = self.demo
            demo.plant.reset(self.diagram.state(demo.plant))
            self._zero_voltage()
            demo.controller.reset(self.diagram.state(demo.controller))
            self._control.hold = False
            return tick

    def estop(self) -> int:
        self._control.hold = True  # first latch, then read the tick (see RunControl)
        return self.tick

    def status(self) -> RunReport:
        if self.estopped:
            state = NodeState.ESTOP
        elif self.running:
            state = NodeState.RUNNING
        elif self.last_result is not None and self.last_result.status == RunStatus.FAULT:
            state = NodeState.FAULT
        else:
            state = NodeState.STOPPED if self.last_result is not None else NodeState.READY
        text = f"mode {self.params.get('mode')}"
        if self.last_result is not None and not self.running:
            r = self.last_result
            text += f"; last run {r.status.value} after {r.ticks} ticks"
            if r.fault is not None:
                text += f": {r.fault.message}"
        return RunReport(state, self.tick, text, tuple(t.timing() for t in self.timed))


class DemoTargetProcess(ReadyProcess):
    """The demo target in a child process, for tests and benchmarks:

        with DemoTargetProcess("s3cret", "--autostart") as target:
            client = ExternalModeClient.connect(target.endpoint, token="s3cret")
    """

    def __init__(self, token: str, *args: str, port: int | None = None,
                 idle_timeout_s: float = 300.0) -> None:
        self.endpoint = f"tcp/127.0.0.1:{port or free_local_port()}"
        self.token = token
        super().__init__([sys.executable, "-m", "helpers.demo_target", "--listen",
                          self.endpoint, f"--token={token}", "--idle-timeout-s",
                          str(idle_timeout_s), *args], env=helpers_env())


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m helpers.demo_target", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--listen", action="append", default=None,
                   help=f"endpoint (default tcp/127.0.0.1:{DEFAULT_PORT})")
    p.add_argument("--rig", default="default")
    p.add_argument("--token", default=os.environ.get("BRAHMA_TOKEN"),
                   help="token for writes and commands (default: env BRAHMA_TOKEN)")
    p.add_argument("--autostart", action="store_true", help="start the run at once")
    p.add_argument("--rt", action="store_true",
                   help="SCHED_FIFO, mlockall, gc freeze for the loop (default: none)")
    p.add_argument("--stream-hz", type=float, default=25.0)
    p.add_argument("--idle-timeout-s", type=float, default=0.0,
                   help="exit after this long without a request (0: never)")
    p.add_argument("--model-out", type=Path, help="write the motor's linear model .npz here")
    args = p.parse_args(argv)
    if not args.token:
        p.error("--token (or env BRAHMA_TOKEN) is required")
    sys.setswitchinterval(0.0005)  # the loop thread gets the GIL back quickly
    target = DemoTarget(RtSettings() if args.rt else None)
    if args.model_out:
        save_linear_model(args.model_out, target.model)
    listen = args.listen or [f"tcp/127.0.0.1:{DEFAULT_PORT}"]
    done = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: done.set())
    with ExternalModeServer(listen, target.params, target.taps, target, args.token,
                            stream_hz=args.stream_hz, base_rate_hz=BASE_RATE_HZ,
                            rig=args.rig, signal_rates=target.signal_rates()) as server:
        if args.autostart:
            target.start()
        print(json.dumps({"ready": True, "listen": listen, "pid": os.getpid()}), flush=True)
        while not done.wait(0.1):
            idle = time.monotonic() - server.last_request_s
            if args.idle_timeout_s and idle > args.idle_timeout_s:
                print(f"demo_target: no request for {args.idle_timeout_s} s, exiting",
                      file=sys.stderr)
                break
        target.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
