"""External Mode on the target (`brahma target --ext`; spec §0, §6, thesis §5): the server of
`brahma.hil.external.server` attached to a `Target`, and the target's `RunControl`.

    control = TargetControl()
    target = Target(scenario, options, task_wrapper=control.wrap)
    result = run_external(target, control, "tcp/127.0.0.1:7450", token="s3cret", duration_s=20)

The host sees the target's parameters (K 12x36, reference.*, output.enable: every change, from
the host or from the --params schedule, takes effect at a tick boundary and is logged), its taps
(the plant's at the base rate; the controller's and `output_hold` at the controller's rate), the
live timing of the plant and controller tasks (`TimedTask` wrappers), and run control of the
running loop:

  estop  latches the DAC outputs at 0 V (code 2048): every controller step after the returned
         tick writes 0 V and holds the servo in reset (the latch is read once at the start of
         each step, and the returned tick is read after setting it). The loop, the plant (it
         coasts) and the log go on. START is refused until RESET.
  reset  clears the latch and re-arms: the outputs stay at 0 V and the servo integrators at
         zero until START. On a live run it does the same (outputs to 0 V, integrators zeroed),
         so START always begins from a servo without a wound-up integrator. The reference and
         the parameters are left as they are.
  start  after a reset: the outputs are live again from the next controller step after the
         returned tick. Refused while the E-stop is latched, while live, and after the run.
  stop   ends the run: the executive stops after its tick, the safe state drives the outputs to
         0 V, the log is closed; the ack comes once `Target.run` has returned (`brahma target`
         then exits). A target runs once.
  status READY (the run not begun, or held after a reset), RUNNING (outputs live), ESTOP,
         STOPPED or FAULT (after the end); the tick; the tasks' live timing.
Every command is printed on the target's output and recorded in the run log's /timing channel
as {"kind": "event", "event": "estop" | "reset" | "start" | "stop", "tick", "t", "outputs"}; the
tap `output_hold` has the latch at each controller step (0 live, 1 E-stop, 2 held after reset).
"""

from __future__ import annotations

import enum
import json
import os
import secrets
import sys
import threading
from collections.abc import Callable, Iterable, Sequence
from typing import TextIO

from brahma.errors import ConfigError
from brahma.hil.defaults import TOKEN_ENV
from brahma.hil.external.protocol import RunReport
from brahma.hil.external.server import ExternalModeServer, RunControlError, check_loopback
from brahma.hil.external.timing import TimedTask
from brahma.hil.target import Target, TargetResult
from brahma.logs import LogError
from brahma.rt import RunStatus, Tap, Task
from brahma.wire.link import LinkConfig
from brahma.wire.schema import NodeState

HOLD_TAP = "output_hold"
_ENDED = "the run has ended (a target runs once): launch a new brahma target"


# the reasons a rig's board set holds its outputs at 0 V (`RigBoardSet.inhibit`), as shown
HOLD_TEXT = {"watchdog": "watchdog (no command from the controller node in time)",
             "lag": "real time lost (the target runs behind by more than the max lag)"}


class OutputState(enum.IntEnum):
    """The output latch, also the value of the `output_hold` tap."""

    LIVE = 0  # the servo drives the DAC (output.enable permitting)
    ESTOP = 1  # latched at 0 V until RESET
    HELD = 2  # at 0 V after RESET, until START


class OutputGate:
    """The controller task behind the latch: reads it once per step, before the step, after
    noting the step's tick (so `TargetControl` can name a tick after which every step saw it)."""

    def __init__(self, controller: Task, control: TargetControl, tap: Tap) -> None:
        self.name = getattr(controller, "name", "controller")
        self._controller, self._control, self._tap = controller, control, tap
        self.started_tick = -1

    def step(self, tick: int, t: float) -> None:
        self.started_tick = tick
        out = self._control.output
        self._controller.hold = out is not OutputState.LIVE
        self._controller.step(tick, t)
        self._tap.write(tick, t, float(out))


class TargetControl:
    """The `RunControl` of a `Target` (module docstring). Pass `wrap` as the Target's
    `task_wrapper`, then run the target through `run` (or `run_external`)."""

    def __init__(self, stop_timeout_s: float = 10.0,
                 holds: Callable[[], Iterable[str]] | None = None) -> None:
        self.output = OutputState.LIVE
        self.holds = holds  # the 0 V holds besides the latch (a rig's watchdog and lag guard)
        self.target: Target | None = None
        self.timed: list[TimedTask] = []
        self.tick = -1  # the last tick boundary
        self.result: TargetResult | None = None
        self.stop_timeout_s = stop_timeout_s
        self._gate: OutputGate | None = None
        self._since = -1  # tick of the last latch change
        self._started, self._ended = threading.Event(), threading.Event()
        self._lock = threading.Lock()

    # ---- building (the Target calls wrap for its controller and plant tasks)
    def wrap(self, target: Target, task: Task, divisor: int) -> Task:
        """The task as the executive runs it: with live timing; the controller behind the
        latch."""
        if self.target is None:
            self.target = target
            target.executive.add_boundary_hook(self._on_tick)
        elif target is not self.target:
            raise ConfigError("a TargetControl serves one Target")
        if task is target.controller_task:
            if not hasattr(task, "hold"):
                raise ConfigError(f"External Mode E-stop needs a controller task with an output "
                                  f"hold; {type(task).__name__} has none")
            tap = target.add_tap(HOLD_TAP, (), "state", "output latch at each controller step: "
                                 "0 outputs live, 1 E-stop (0 V), 2 held at 0 V after reset")
            task = self._gate = OutputGate(task, self, tap)
        timed = TimedTask(task, divisor=divisor, base_rate_hz=target.scenario.base_rate_hz)
        self.timed.append(timed)
        return timed

    def _on_tick(self, tick: int) -> None:
        self.tick = tick

    def _target(self) -> Target:
        if self.target is None or self._gate is None:
            raise ConfigError("build the Target with task_wrapper=TargetControl.wrap")
        return self.target

    def signal_rates(self) -> dict[str, float]:
        """Sample rate (Hz) of every tap, for the signal listing."""
        target = self._target()
        sc = target.scenario
        return target.diagram.tap_rates() | {HOLD_TAP: sc.base_rate_hz / sc.controller_divisor}

    def run(self, duration_s: float | None = None) -> TargetResult:
        """`Target.run`; marks the run begun and ended for the run control."""
        target = self._target()
        self._started.set()
        try:
            self.result = target.run(duration_s=duration_s)
            return self.result
        finally:
            self._ended.set()

    # ---- RunControl (server threads; estop from the link's receive thread)
    def _now(self) -> int:
        """A tick after which every controller step reads the latch as it is now."""
        gate = self._gate
        return max(self.tick, -1 if gate is None else gate.started_tick)

    def _latch(self, out: OutputState, event: str) -> int:
        self.output = out  # first set, then read the tick
        tick = self._since = self._now()
        self._event(event, tick)
        return tick

    def estop(self) -> int:
        with self._lock:
            return self._latch(OutputState.ESTOP, "estop")

    def reset(self) -> int:
        with self._lock:
            if self._ended.is_set():
                raise RunControlError(_ENDED)
            return self._latch(OutputState.HELD, "reset")

    def start(self) -> int:
        with self._lock:
            if self._ended.is_set():
                raise RunControlError(_ENDED)
            if self.output is OutputState.ESTOP:
                raise RunControlError("E-stop is latched: reset first")
            if self.output is OutputState.LIVE:
                raise RunControlError("the run is running with its outputs live (reset, then "
                                      "start, re-arms the servo)")
            return self._latch(OutputState.LIVE, "start")

    def stop(self) -> int:
        target = self._target()
        if not self._ended.is_set():
            target.request_stop()
            self._event("stop", self._now())
            if not self._ended.wait(self.stop_timeout_s):
                raise RunControlError(f"stop requested; the run has not ended within "
                                      f"{self.stop_timeout_s:g} s")
        return self._now()

    def status(self) -> RunReport:
        out = self.output
        if out is OutputState.ESTOP:
            state = NodeState.ESTOP
        elif self._ended.is_set():
            r = self.result
            state = NodeState.STOPPED if r is not None and r.run.status in (
                RunStatus.COMPLETED, RunStatus.STOPPED) else NodeState.FAULT
        elif not self._started.is_set() or out is OutputState.HELD:
            state = NodeState.READY
        else:
            state = NodeState.RUNNING
        return RunReport(state, self._now(), self._text(),
                         tuple(t.timing() for t in self.timed))

    # ---- reporting
    def _text(self) -> str:
        out, since = self.output, self._since
        # after the run the safe state holds every output at 0 V, whatever the latch says
        live = "outputs at 0 V (the run ended)" if self._ended.is_set() else self._live_text()
        text = {OutputState.LIVE: live,
                OutputState.ESTOP: f"E-stop latched at tick {since}: outputs at 0 V until reset",
                OutputState.HELD: f"held at 0 V since reset at tick {since}: start re-enables "
                                  "the outputs"}[out]
        target = self.target
        if target is not None and not target.params.get("output.enable"):
            text += "; output.enable is off"
        if target is not None and any(target.log_loss):
            dropped, lost = target.log_loss
            text += f"; run log behind: {dropped} samples dropped, {lost} lost"
        r = self.result
        if r is not None:
            text += f"; run {r.run.status.value} after {r.run.ticks} ticks"
        elif self._ended.is_set():
            text += "; the run failed to start"
        return text

    def _live_text(self) -> str:
        """The latch is open: live, unless a guard holds the outputs at 0 V."""
        held = sorted(h for h in (self.holds() if self.holds else ()) if h in HOLD_TEXT)
        if not held:
            return "outputs live"
        return "outputs at 0 V: " + ", ".join(HOLD_TEXT[h] for h in held)

    def _event(self, event: str, tick: int) -> None:
        """The command on the target's output and in the run log's /timing."""
        target = self._target()
        t = tick * target.executive.config.base_period_s
        print(f"[target] {event} at tick {tick}: {self._text()}", file=target.out, flush=True)
        writer = target.log_writer
        if writer is not None:
            try:
                writer.write_timing({"kind": "event", "event": event, "tick": tick, "t": t,
                                     "outputs": self.output.name.lower()})
            except LogError:  # the log closed meanwhile: the run has ended
                pass


def check_endpoint(endpoint: str, allow_remote: bool = False) -> None:
    """ConfigError unless `endpoint` is a link endpoint ('tcp/<host>:<port>') on loopback
    (any host with `allow_remote`)."""
    LinkConfig(node_id=0, listen=(endpoint,))
    if not allow_remote:
        check_loopback([endpoint], "listen")


def serve_external(target: Target, control: TargetControl, endpoints: str | Sequence[str],
                   token: str, *, allow_remote: bool = False, stream_hz: float = 25.0,
                   rig: str = "default") -> ExternalModeServer:
    """The External Mode server of `target` (not started: start it, or use it in `with`)."""
    if control.target is not target:
        raise ConfigError("build the Target with task_wrapper=control.wrap first")
    return ExternalModeServer(endpoints, target.params, target.taps, control, token,
                              stream_hz=stream_hz, base_rate_hz=target.scenario.base_rate_hz,
                              rig=rig, signal_rates=control.signal_rates(),
                              allow_remote=allow_remote)


def run_external(target: Target, control: TargetControl, endpoint: str, token: str | None, *,
                 duration_s: float | None = None, allow_remote: bool = False,
                 ready_out: TextIO | None = None) -> TargetResult:
    """Serve External Mode at `endpoint` while the target runs. Token None: a generated one,
    printed. Once the server listens, one JSON line {"ready": true, "ext": endpoint, "pid"[,
    "token" if generated]} goes to `ready_out` (default stdout)."""
    generated = not token
    token = token or secrets.token_urlsafe(18)
    with serve_external(target, control, endpoint, token, allow_remote=allow_remote):
        note = (f"; generated token {token} (give --token or env {TOKEN_ENV} to choose one)"
                if generated else "")
        print(f"brahma target: External Mode on {endpoint}{note}", file=target.out, flush=True)
        ready = {"ready": True, "ext": endpoint, "pid": os.getpid()}
        if generated:
            ready["token"] = token
        out = ready_out or sys.stdout
        out.write(json.dumps(ready) + "\n")
        out.flush()
        return control.run(duration_s)
