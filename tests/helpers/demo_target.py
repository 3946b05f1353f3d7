"""A small real-time target with External Mode, for tests and demos (until `brahma target`).

    python -m helpers.demo_target --listen tcp/127.0.0.1:7450 --token s3cret --autostart

Plant (1 kHz): the reduced DC motor model of the Appendix C servo (Maxon RE 25 data of spec §3,
armature as a gain) with a load inertia, state [θ, ω], first order in speed, discretized exactly
(zero-order hold). Controller (250 Hz, Ts = 4 ms as in Appendix C), parameter `mode`:
  "p":     u = sat(kp (r − θ)), ±10 V
  "servo": u = sat(K [θ; ω; z]), z' = r − θ (Eq. 4.4-4.7, `brahma.control.servo`)
The reference r is `ref_shape` (sine, pulse, half_sine, zero) of `ref_amplitude` and
`ref_period_s`. E-stop latches u = 0 from the next controller step until reset.

Taps: reference, position, error, voltage (controller, 250 Hz); speed, torque (plant, 1 kHz;
torque = Km (u − Kb ω)/Ra). It prints one JSON line {"ready": true, ...} on stdout when the
External Mode server listens, and exits on SIGTERM/SIGINT, or after --idle-timeout-s without a
request.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.linalg import expm

from brahma.control.appendix_c import reduced_motor
from brahma.control.linear_model import LinearModel, make_linear_model, save_linear_model
from brahma.control.references import half_wave_sine, pulse
from brahma.control.servo import ServoController
from brahma.control.servo_design import servo_gain
from brahma.hil.defaults import BASE_RATE_HZ, CONTROLLER_DIVISOR  # 250 Hz, Ts = 4 ms
from brahma.hil.external.protocol import RunReport
from brahma.hil.external.server import DEFAULT_PORT, ExternalModeServer, RunControlError
from brahma.hil.external.timing import TimedTask
from brahma.hil.spawn import ReadyProcess
from brahma.rt import Executive, ExecutiveConfig, ParamServer, ParamSpec, RtSettings, TapSet
from brahma.rt.result import RunResult, RunStatus
from brahma.rt.threads import NamedThread
from brahma.wire.link import free_local_port
from brahma.wire.schema import NodeState
from helpers import helpers_env

U_MAX = 10.0  # V
DEFAULT_EIGS = (-8 + 8j, -8 - 8j, -20.0)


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


def declare_params(params: ParamServer, K0: np.ndarray) -> None:
    params.declare("mode", ParamSpec("enum", choices=("p", "servo"), doc="controller"), "p")
    params.declare("kp", ParamSpec("float", range=(0.0, 20.0), unit="V/rad",
                                   doc="P gain (mode p)"), 0.85)
    params.declare("K", ParamSpec("float", shape=K0.shape, range=(-1e3, 1e3),
                                  doc="servo gain u = K [theta; omega; z] (mode servo)"), K0)
    params.declare("ref_shape", ParamSpec("enum", choices=("sine", "pulse", "half_sine", "zero"),
                                          doc="reference"), "sine")
    params.declare("ref_amplitude", ParamSpec("float", range=(-50.0, 50.0), unit="rad"), 5.0)
    params.declare("ref_period_s", ParamSpec("float", range=(0.05, 60.0), unit="s"), 2.0)


def reference(shape: str, amplitude: float, period_s: float, t: float) -> float:
    if shape == "sine":
        return amplitude * float(np.sin(2 * np.pi * t / period_s))
    if shape == "pulse":
        return float(pulse(t, amplitude, period_s))
    if shape == "half_sine":
        return float(half_wave_sine(t, amplitude, 2 * np.pi / period_s).position)
    return 0.0


class MotorTask:
    """The plant: x <- Ad x + Bd u per tick (exact ZOH of the linear motor); over ticks the loop
    skipped too, so the state at tick k is the state at time k·dt."""

    name = "plant"

    def __init__(self, model: LinearModel, p: MotorParams, taps: TapSet, dt: float) -> None:
        n, m = model.n, model.m
        M = np.zeros((n + m, n + m))
        M[:n, :n], M[:n, n:] = model.A, model.B
        Phi = expm(M * dt)
        self.Ad, self.Bd = Phi[:n, :n].copy(), Phi[:n, n:].copy()
        self.p = p
        self.x = np.zeros(n)
        self.u = 0.0
        self._last_tick = -1
        self._speed = taps.add("speed", decimation=1)
        self._torque = taps.add("torque", decimation=1)

    def reset(self) -> None:
        self.x[:] = 0.0
        self.u = 0.0

    def step(self, tick: int, t: float) -> None:
        steps = 1 if self._last_tick < 0 or tick <= self._last_tick else min(
            tick - self._last_tick, 1000)
        self._last_tick = tick
        x = self.x
        for _ in range(steps):
            x = self.Ad @ x + self.Bd[:, 0] * self.u
        self.x = x
        p = self.p
        self._speed.write(tick, t, self.x[1])
        self._torque.write(tick, t, p.Km * (self.u - p.Kb * self.x[1]) / p.Ra)


class ControllerTask:
    """P or servo position control of `plant`, reading the parameters once per step."""

    name = "controller"

    def __init__(self, plant: MotorTask, params: ParamServer, model: LinearModel,
                 taps: TapSet, Ts: float) -> None:
        self.plant, self.params = plant, params
        self.servo = ServoController(params.get("K"), model.E, u_max=U_MAX, Ts=Ts)
        self.state = self.servo.create_state()
        self._k_version = params.version("K")
        self._mode = "p"
        self.estopped = False
        self._taps = [taps.add(n) for n in ("reference", "position", "error", "voltage")]
        self._r = np.zeros(1)

    def reset(self) -> None:
        self.servo.reset(self.state)
        self.estopped = False

    def step(self, tick: int, t: float) -> None:
        snap = self.params.snapshot()
        if snap.versions["K"] != self._k_version:
            self.servo.set_gains(snap["K"])
            self._k_version = snap.versions["K"]
        mode = snap["mode"]
        if mode != self._mode:
            self.servo.reset(self.state)
            self._mode = mode
        r = reference(snap["ref_shape"], snap["ref_amplitude"], snap["ref_period_s"], t)
        theta = float(self.plant.x[0])
        e = r - theta
        if self.estopped:
            u = 0.0
        elif mode == "p":
            u = min(max(snap["kp"] * e, -U_MAX), U_MAX)
        else:
            self._r[0] = r
            u = float(self.servo.step(self.state, self.plant.x, self._r)[0])
        self.plant.u = u
        for tap, v in zip(self._taps, (r, theta, e, u), strict=True):
            tap.write(tick, t, v)


class DemoTarget:
    """The executive and its tasks, and the `RunControl` that External Mode drives."""

    def __init__(self, rt: RtSettings | None = None, motor: MotorParams = MotorParams()) -> None:
        self.model = motor_model(motor)
        self.params = ParamServer()
        declare_params(self.params, default_gain(self.model))
        self.taps = TapSet()
        dt = 1.0 / BASE_RATE_HZ
        self.plant = MotorTask(self.model, motor, self.taps, dt)
        self.controller = ControllerTask(self.plant, self.params, self.model, self.taps,
                                         CONTROLLER_DIVISOR * dt)
        self.executive = Executive(ExecutiveConfig(base_rate_hz=BASE_RATE_HZ,
                                                   rt=rt or RtSettings.none()), self.params)
        self.timed = [TimedTask(self.plant, divisor=1, base_rate_hz=BASE_RATE_HZ),
                      TimedTask(self.controller, divisor=CONTROLLER_DIVISOR,
                                base_rate_hz=BASE_RATE_HZ)]
        for task in self.timed:
            self.executive.add_task(task, divisor=task.divisor)
        self.executive.add_boundary_hook(self._on_tick)
        self.executive.add_safe_state(self._safe_state)
        self.tick = -1
        self.last_result: RunResult | None = None
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()

    def _on_tick(self, tick: int) -> None:
        self.tick = tick

    def _safe_state(self, status: RunStatus) -> None:
        self.plant.u = 0.0

    def _run(self) -> None:
        self.last_result = self.executive.run()

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def signal_rates(self) -> dict[str, float]:
        """Sample rate of each tap (Hz): the rate of the task that writes it."""
        plant, control = (t.rate_hz for t in self.timed)
        return {"speed": plant, "torque": plant} | dict.fromkeys(
            ("reference", "position", "error", "voltage"), control)

    # ---- RunControl
    def start(self) -> int:
        with self._lock:
            if self.running:
                raise RunControlError("the run is already running")
            if self.controller.estopped:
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
            self.plant.reset()
            self.controller.reset()
            return tick

    def estop(self) -> int:
        self.controller.estopped = True  # first latch, then read the tick (see RunControl)
        return self.tick

    def status(self) -> RunReport:
        if self.controller.estopped:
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
