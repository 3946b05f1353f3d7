"""The rig launcher: every node of a rig as a separate process on loopback (spec §0, §8;
docs/rig.md).

    plan = plan_rig(load_rig("classical"), run_dir, LaunchOptions(token="s3cret"))
    with Launcher(plan) as rig:          # starts, waits for READY, stops everything at the end
        rig.start_run()                  # the target's run begins (its start gate)
        outcome = rig.supervise()        # until the target ends, a node dies or Ctrl-C
    outcome.exit_codes                   # per process: exit code (negative: killed by signal)

Processes (one per rig node, named as the node; a device node serving several joints is one
process serving all their channels, like a multi-axis drive):
    target      python -m brahma.hil.nodes.target     listens on its endpoint; External Mode on it
    controller  brahma controller                   connects to the target
    device      brahma device --channel K ...       connects to the target (one --channel per
                                                    joint it serves: the joint's DAC channel)
    host        brahma dashboard                    HTTP on the host node's endpoint port
                                                    (not started when headless)
(the `brahma X` ones run as `python -m brahma.host.node_command X`: only that command's module
is imported). `Launcher(plan, connect=ExternalModeClient.connect)` gives `connect_client`, the
launcher's client of the target (the factory comes from the host layer, above this one).
Endpoints "tcp/127.0.0.1:auto" get a free port at launch (`resolve_endpoints`). Node ids:
target 1, controller 2, device node 16 + its lowest channel (`node_ids`; distinct, since a
channel belongs to one node).

Start: every process but the host at once; READY is a JSON line {"ready": true, ...} on the
process's stdout (the target's comes once the controller node and every device answered, so
it names a node that did not come up; a device prints none); then the dashboard. The target
waits at its start gate (a line on its stdin) until `start_run`, so the run begins with every
node, the dashboard included, up. A node that exits or misses the
deadline fails the start with its name, exit status and stderr tail (`LaunchError`).
Stop (end of run, a dead target, Ctrl-C, an error): SIGINT to the target, then to the other
nodes (they get a grace period to end by themselves first when the target is gone), then
SIGTERM, then SIGKILL. Children run in their own sessions, so a Ctrl-C reaches the launcher
only and the order holds. Every process's stdout and stderr are in the run directory
(`<name>.out`, `<name>.err`).
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from brahma.errors import BrahmaError, ConfigError
from brahma.hil.rig import (
    TARGET_ID,
    Rig,
    device_nodes,
    node_ids,
    target_name,
)

# runs one `brahma` command with only its module imported (a process, not an import: the
# host layer is above this one)
NODE_COMMAND = "brahma.host.node_command"
# (endpoint, token, *, rig, timeout_s) -> a client with close(): ExternalModeClient.connect
ClientFactory = Callable[..., Any]


class LaunchError(BrahmaError):
    """A node did not come up, or the rig could not be started."""


@dataclass(frozen=True)
class LaunchOptions:
    """What the processes are asked to do (`brahma run`'s options)."""

    token: str
    duration_s: float | None = 10.0
    headless: bool = True
    degrade: bool = False
    realtime: bool = True  # False: as fast as possible (rigs without device nodes only)
    rt: bool = True  # real-time settings (SCHED_FIFO, mlockall) for every node
    sync_wait_s: float = 0.0
    status_every_s: float = 2.0
    ready_timeout_s: float = 60.0
    grace_s: float = 5.0
    device_mode: str = "free"
    stale_after: int = 50  # on-time target ticks without a device sample: stale stream
    max_lag_ms: float = 100.0  # the target's lag guard (watchdog.LagGuard; 0: none)
    device_idle_timeout_s: float = 5.0  # after the start-up allowance (ready_timeout_s)
    params: Path | None = None
    hand: Path | None = None
    trace: bool = False
    inject: str | None = None  # link faults (brahma.wire.faults spec) for target and controller
    extra: dict[str, tuple[str, ...]] = field(default_factory=dict)  # name -> extra args


@dataclass(frozen=True)
class ProcessSpec:
    """One process of the rig: its name (files, messages), rig node, role, node id, the
    endpoint it listens on and the command line."""

    name: str
    node: str
    role: str
    node_id: int | None
    endpoint: str
    argv: tuple[str, ...]
    channels: tuple[int, ...] = ()  # a device node's: the DAC channels it serves
    joints: tuple[str, ...] = ()  # ...and their joints, in the same order


@dataclass(frozen=True)
class RigPlan:
    rig: Rig
    run_dir: Path
    options: LaunchOptions
    endpoints: dict[str, str]  # node -> resolved endpoint
    processes: tuple[ProcessSpec, ...]

    def process(self, name: str) -> ProcessSpec:
        for p in self.processes:
            if p.name == name:
                return p
        raise KeyError(f"no process {name!r}; processes: {[p.name for p in self.processes]}")

    @property
    def target(self) -> ProcessSpec:
        return next(p for p in self.processes if p.role == "target")

    @property
    def dashboard_url(self) -> str | None:
        host = [p for p in self.processes if p.role == "host"]
        if not host:
            return None
        return f"http://127.0.0.1:{port_of(host[0].endpoint)}/?token={self.options.token}"


# ----------------------------------------------------------------------------- wiring

def device_substep_s(joint: str, hand: Path | None = None) -> float:
    """The largest of 100, 50, 25, 12.5 us that the device model accepts for the finger load of
    `joint` (a light distal link makes the coupling mode fast: `brahma.hil.device_model`)."""
    from brahma.hil import device_model as dm
    from brahma.model.params import load_hand

    finger, _, theta = joint.partition("_")
    model_hand = load_hand(hand)
    for h in (1e-4, 5e-5, 2.5e-5, 1.25e-5):
        try:
            dm.build_named(finger=finger, joint=theta, substep_s=h, hand=model_hand)
            return h
        except ConfigError:
            continue
    raise ConfigError(f"joint {joint}: the device model resolves its finger load at no substep "
                      "down to 12.5 us")


def port_of(endpoint: str) -> int:
    return int(endpoint.rsplit(":", 1)[1])


def free_port(host: str = "127.0.0.1") -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def resolve_endpoints(rig: Rig, extra: int = 0) -> tuple[dict[str, str], list[str]]:
    """Each node's endpoint with "auto" replaced by a free port (distinct from each other and
    from the fixed ones), and `extra` more free endpoints on the target's host."""
    taken = {port_of(n.endpoint) for n in rig.nodes.values() if not n.endpoint.endswith(":auto")}
    out: dict[str, str] = {}

    def fresh(host: str) -> str:
        while True:
            p = free_port(host if host[0].isdigit() else "127.0.0.1")
            if p not in taken:
                taken.add(p)
                return f"tcp/{host}:{p}"

    for node in rig.nodes.values():
        host = node.endpoint[len("tcp/"):].rsplit(":", 1)[0]
        out[node.name] = fresh(host) if node.endpoint.endswith(":auto") else node.endpoint
    host = out[target_name(rig)][len("tcp/"):].rsplit(":", 1)[0]
    return out, [fresh(host) for _ in range(extra)]


def plan_rig(rig: Rig, run_dir: Path, options: LaunchOptions) -> RigPlan:
    """The processes of `rig` with their command lines (module docstring)."""
    if not options.realtime and rig.physical_joints() and options.device_mode != "lockstep":
        raise ConfigError(f"rig {rig.name}: as fast as possible needs the device nodes in "
                          "lockstep (device_mode 'lockstep'); a free device runs on its own "
                          "clock")
    endpoints, _ = resolve_endpoints(rig)
    ids = node_ids(rig)
    rig_arg = str(rig.path) if rig.path is not None else rig.name
    py = (sys.executable, "-m")
    tname = target_name(rig)
    target_ep = endpoints[tname]
    o = options
    procs: list[ProcessSpec] = []
    targs = [*py, "brahma.hil.nodes.target", "--rig", rig_arg, f"--token={o.token}",
             "--listen", target_ep, "--log", str(run_dir / "target.mcap"),
             "--status-every", f"{o.status_every_s:g}", "--ready-timeout-s",
             f"{o.ready_timeout_s:g}", "--sync-wait-s", f"{o.sync_wait_s:g}",
             "--device-mode", o.device_mode, "--stale-after", str(o.stale_after),
             "--max-lag-ms", f"{o.max_lag_ms:g}",
             "--wait-start"]
    targs += ["--duration", f"{o.duration_s:g}"] if o.duration_s else []
    targs += ["--degrade"] if o.degrade else []
    targs += [] if o.rt else ["--no-rt"]
    targs += [] if o.realtime else ["--afap"]
    targs += ["--trace", str(run_dir / "trace.json")] if o.trace else []
    targs += ["--params", str(o.params)] if o.params else []
    targs += ["--hand", str(o.hand)] if o.hand else []
    targs += ["--inject", o.inject] if o.inject else []
    procs.append(ProcessSpec(tname, tname, "target", TARGET_ID, target_ep,
                             (*targs, *o.extra.get(tname, ()))))
    cli = (*py, NODE_COMMAND)
    if rig.controller != tname:
        c = rig.controller
        cargs = [*cli, "controller", "--rig", rig_arg, "--node-id", str(ids[c]),
                 "--target-node", str(TARGET_ID), "--listen", endpoints[c], "--connect",
                 target_ep, "--log", str(run_dir / "controller.mcap")]
        cargs += ["--hand", str(o.hand)] if o.hand else []
        cargs += [] if o.rt else ["--no-rt"]
        cargs += ["--inject", o.inject, "--node-name", c] if o.inject else []
        procs.append(ProcessSpec(c, c, "controller", ids[c], endpoints[c],
                                 (*cargs, *o.extra.get(c, ()))))
    for node, served in device_nodes(rig).items():
        ep = endpoints[node]
        dargs = [*cli, "device", "--node-id", str(ids[node]), "--rig", rig.name, "--listen",
                 ep, "--connect", target_ep, "--mode", o.device_mode,
                 "--period-s", f"{1.0 / rig.base_hz:g}",
                 "--idle-timeout-s", f"{o.device_idle_timeout_s + o.ready_timeout_s:g}"]
        for joint, channel in served.items():  # one motor per channel; seed = its channel
            finger, _, theta = joint.partition("_")
            dargs += ["--channel", str(channel), "--finger", finger, "--joint", theta,
                      "--seed", str(channel),
                      "--substep-s", f"{device_substep_s(joint, o.hand):g}"]
        dargs += ["--params", str(o.hand)] if o.hand else []
        dargs += [] if o.rt else ["--no-rt"]
        procs.append(ProcessSpec(node, node, "device", ids[node], ep,
                                 (*dargs, *o.extra.get(node, ())), tuple(served.values()),
                                 tuple(served)))
    if not o.headless:
        for host in rig.nodes_of("host"):
            hargs = [*cli, "dashboard", "--connect", target_ep, "--rig", rig.name,
                     f"--token={o.token}", "--port", str(port_of(endpoints[host.name]))]
            procs.append(ProcessSpec(host.name, host.name, "host", None,
                                     endpoints[host.name], (*hargs,
                                                            *o.extra.get(host.name, ()))))
    return RigPlan(rig, Path(run_dir), options, endpoints, tuple(procs))


# ----------------------------------------------------------------------------- processes

def describe_exit(code: int | None) -> str:
    if code is None:
        return "running"
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code}"


class NodeProcess:
    """One child process: stdout teed to `<name>.out` (its JSON lines collected), stderr in
    `<name>.err`, in its own session."""

    def __init__(self, spec: ProcessSpec, run_dir: Path, env: dict[str, str] | None = None,
                 stdin: bool = False) -> None:
        self.spec = spec
        self.out_path = run_dir / f"{spec.name}.out"
        self.err_path = run_dir / f"{spec.name}.err"
        self._err = self.err_path.open("w")
        self.proc = subprocess.Popen(spec.argv,
                                     stdin=subprocess.PIPE if stdin else subprocess.DEVNULL,
                                     stdout=subprocess.PIPE, stderr=self._err, text=True,
                                     start_new_session=True, env=env)
        self.pid = self.proc.pid
        self.sent_signals: list[int] = []  # what the launcher sent it, in order
        self.messages: list[dict[str, Any]] = []  # JSON objects printed on stdout
        self._ready = threading.Event()
        self._reader = threading.Thread(target=self._read, name=f"read:{spec.name}",
                                        daemon=True)
        self._reader.start()

    def _read(self) -> None:
        with self.out_path.open("w") as out:
            for line in self.proc.stdout:
                out.write(line)
                out.flush()
                try:
                    obj = json.loads(line)
                except json.JSONDecodeError:
                    continue
                if isinstance(obj, dict):
                    self.messages.append(obj)
                    if "ready" in obj:
                        self._ready.set()
        self._ready.set()

    @property
    def ready_message(self) -> dict[str, Any] | None:
        return next((m for m in self.messages if "ready" in m), None)

    @property
    def last_message(self) -> dict[str, Any] | None:
        """The last JSON object it printed (a node's summary at its end)."""
        return self.messages[-1] if self.messages else None

    def wait_ready(self, deadline: float) -> dict[str, Any]:
        """Its READY message; LaunchError (name, status, stderr tail) if it fails or is late."""
        while not self._ready.wait(0.05):
            if time.monotonic() > deadline:
                raise LaunchError(self.failure("did not report READY in time"))
        msg = self.ready_message
        if msg is None or msg.get("ready") is not True:
            if msg is None:
                self.proc.wait(5.0)
            why = (msg or {}).get("error") or "exited before READY"
            raise LaunchError(self.failure(why))
        return msg

    def failure(self, why: str) -> str:
        return (f"node {self.spec.name!r} ({self.spec.role}, pid {self.pid}) {why}; "
                f"{describe_exit(self.proc.poll())}; stderr tail:\n{self.stderr_tail()}")

    def stderr_tail(self, lines: int = 15) -> str:
        self._err.flush()
        try:
            text = self.err_path.read_text(errors="replace")
        except OSError:
            return ""
        return "\n".join(text.splitlines()[-lines:])

    @property
    def returncode(self) -> int | None:
        return self.proc.poll()

    def signal(self, sig: int) -> None:
        if self.proc.poll() is None:
            try:
                os.kill(self.pid, sig)
                self.sent_signals.append(sig)
            except ProcessLookupError:
                pass

    def send_line(self, text: str) -> None:
        """A line on its standard input (the target's start gate)."""
        if self.proc.stdin is None:
            raise LaunchError(f"node {self.spec.name!r} has no input pipe")
        try:
            self.proc.stdin.write(text + "\n")
            self.proc.stdin.flush()
        except (BrokenPipeError, OSError) as e:
            raise LaunchError(self.failure(f"did not take its start line ({e})")) from None

    @property
    def ended_cleanly(self) -> bool:
        """Exit code 0, or ended by a signal the launcher sent it (the dashboard's way)."""
        code = self.proc.poll()
        return code == 0 or (code is not None and code < 0 and -code in self.sent_signals)

    def wait(self, timeout_s: float) -> int | None:
        try:
            return self.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            return None

    def stop(self, grace_s: float) -> int:
        """SIGINT (the dashboard: SIGTERM), then SIGTERM, then SIGKILL, `grace_s` apart; the
        exit code."""
        if self.proc.stdin is not None:
            try:
                self.proc.stdin.close()  # EOF: a target still waiting for its start gives up
            except OSError:
                pass
        first = (signal.SIGTERM,) if self.spec.role == "host" else (signal.SIGINT,
                                                                     signal.SIGTERM)
        for sig in (*first, signal.SIGKILL):
            if self.proc.poll() is not None:
                break
            self.signal(sig)
            if self.wait(grace_s) is not None:
                break
        code = self.proc.wait()
        self._reader.join(5.0)
        self._err.close()
        return code


@dataclass
class Outcome:
    """How the run ended: per process its exit code, whether it ended cleanly (exit 0, or by
    the launcher's signal) and its last JSON message, and what the supervisor saw (dead nodes,
    the reason the run ended)."""

    exit_codes: dict[str, int]
    clean: dict[str, bool]
    messages: dict[str, dict[str, Any] | None]
    events: list[str]
    reason: str
    interrupted: bool = False

    @property
    def target_summary(self) -> dict[str, Any] | None:
        return self.messages.get("target")


class Launcher:
    """Starts, supervises and stops the processes of a `RigPlan` (module docstring)."""

    def __init__(self, plan: RigPlan, out: TextIO | None = None,
                 progress: Callable[[Launcher], None] | None = None,
                 progress_every_s: float = 1.0,
                 connect: ClientFactory | None = None) -> None:
        self.plan = plan
        self.connect = connect  # for `connect_client`
        self.out = out or sys.stderr
        self.progress, self.progress_every_s = progress, progress_every_s
        self.nodes: dict[str, NodeProcess] = {}
        self.events: list[str] = []
        self._stopped = False
        self.client: Any = None  # the client of `connect_client` once connected

    # ---- start
    def start(self) -> None:
        """Start every node and wait for READY (LaunchError with the culprit otherwise)."""
        plan = self.plan
        plan.run_dir.mkdir(parents=True, exist_ok=True)
        (plan.run_dir / "plan.json").write_text(json.dumps(self.describe(), indent=2))
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        try:
            deadline = time.monotonic() + plan.options.ready_timeout_s
            rest = [p for p in plan.processes if p.role not in ("target", "host")]
            for spec in [plan.target, *rest]:
                self.nodes[spec.name] = NodeProcess(spec, plan.run_dir, env,
                                                    stdin=spec.role == "target")
            # the others first: the target's READY says that it reached every one of them
            # (a device node prints no READY: its first counts, which the target waits for,
            # are its sign of life)
            for spec in [*(p for p in rest if p.role != "device"), plan.target]:
                try:
                    self.nodes[spec.name].wait_ready(deadline)
                except LaunchError as e:
                    raise self._culprit(spec.name, e) from None
            for spec in (p for p in rest if p.role == "device"):
                if self.nodes[spec.name].returncode is not None:
                    raise LaunchError(self.nodes[spec.name].failure("ended during the start"))
            for spec in (p for p in plan.processes if p.role == "host"):
                self.nodes[spec.name] = NodeProcess(spec, plan.run_dir, env)
                self.nodes[spec.name].wait_ready(deadline)
        except BaseException:
            self.stop()
            raise

    def _culprit(self, name: str, error: LaunchError) -> LaunchError:
        """A target that failed naming a node that is missing: blame that node."""
        ready = self.nodes[name].ready_message or {}
        missing = list(dict.fromkeys(ready.get("missing") or []))  # once per node
        if name == self.plan.target.name and missing:
            who = [self.nodes[n] for n in missing if n in self.nodes]
            tails = "\n".join(f"--- {n.spec.name} ({describe_exit(n.returncode)}):\n"
                              f"{n.stderr_tail()}" for n in who)
            return LaunchError(f"node(s) {missing} did not come up: the target says: "
                               f"{ready.get('error')}\n{tails}")
        return error

    def describe(self) -> dict[str, Any]:
        p = self.plan
        return {"rig": p.rig.name, "endpoints": p.endpoints,
                "processes": [{"name": s.name, "node": s.node, "role": s.role,
                               "node_id": s.node_id, "endpoint": s.endpoint,
                               "channels": list(s.channels), "joints": list(s.joints),
                               "argv": list(s.argv)}
                              for s in p.processes]}

    def connect_client(self, timeout_s: float = 10.0) -> Any:
        """The launcher's External Mode client of the target (status, parameters), made by
        the `connect` factory (`Launcher(plan, connect=ExternalModeClient.connect)`); closed
        by `stop`."""
        if self.connect is None:
            raise LaunchError("this launcher has no client factory: Launcher(plan, "
                              "connect=ExternalModeClient.connect)")
        if self.client is None:
            self.client = self.connect(self.plan.target.endpoint, self.plan.options.token,
                                       rig=self.plan.rig.name, timeout_s=timeout_s)
            self.client.timeout_s = 1.0  # progress must not hold up the supervision
        return self.client

    def start_run(self) -> None:
        """Open the target's start gate: its run begins (every node is up by now)."""
        self.nodes[self.plan.target.name].send_line("start")

    # ---- supervise
    def supervise(self, deadline_s: float | None = None) -> Outcome:
        """Until the target ends (or `deadline_s` passes, or Ctrl-C): then stop the rest."""
        target = self.nodes[self.plan.target.name]
        dead: set[str] = set()
        interrupted = False
        reason = "target ended"
        limit = None if deadline_s is None else time.monotonic() + deadline_s
        next_progress = time.monotonic() + self.progress_every_s
        try:
            while target.returncode is None:
                for name, node in self.nodes.items():
                    code = node.returncode
                    if code is not None and name not in dead:
                        dead.add(name)
                        self._event(f"node {name!r} ({node.spec.role}) ended: "
                                    f"{describe_exit(code)}")
                if limit is not None and time.monotonic() > limit:
                    reason = f"supervision deadline of {deadline_s} s passed"
                    break
                if self.progress is not None and time.monotonic() >= next_progress:
                    next_progress += self.progress_every_s
                    try:
                        self.progress(self)
                    except Exception as e:  # progress is informative only
                        self._event(f"progress: {type(e).__name__}: {e}")
                time.sleep(0.05)
        except KeyboardInterrupt:
            interrupted = True
            reason = "interrupted (Ctrl-C)"
            self._event("Ctrl-C: stopping the rig (target first)")
        if target.returncode is not None and target.spec.name not in dead:
            self._event(f"node {target.spec.name!r} (target) ended: "
                        f"{describe_exit(target.returncode)}")
        codes = self.stop(wait_for_others=not interrupted and target.returncode is not None)
        messages = {n: p.last_message for n, p in self.nodes.items()}
        clean = {n: p.ended_cleanly for n, p in self.nodes.items()}
        return Outcome(codes, clean, messages, list(self.events), reason, interrupted)

    def _event(self, text: str) -> None:
        self.events.append(text)
        print(f"[run] {text}", file=self.out, flush=True)

    # ---- stop
    def stop(self, wait_for_others: bool = False) -> dict[str, int]:
        """Stop every process (module docstring); their exit codes. Idempotent."""
        grace = self.plan.options.grace_s
        if self.client is not None:
            try:
                self.client.close()
            except Exception:
                pass
            self.client = None
        codes: dict[str, int] = {}
        tname = self.plan.target.name
        if tname in self.nodes:
            codes[tname] = self.nodes[tname].stop(grace)
        others = [n for n in self.nodes.values() if n.spec.name != tname]
        if wait_for_others:  # nodes notice the target's end by themselves (STOP, timeouts)
            end = time.monotonic() + grace
            for n in others:
                if n.spec.role != "host":
                    n.wait(max(0.0, end - time.monotonic()))
        for n in others:
            codes[n.spec.name] = n.stop(grace)
        self._stopped = True
        return codes

    def __enter__(self) -> Launcher:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        if not self._stopped:
            self.stop()


def kill_process(node: NodeProcess, sig: int = signal.SIGKILL) -> None:
    """Send `sig` to one node's process (for fault tests: `kill -9` of a real node)."""
    node.signal(sig)


def summarize_codes(outcome: Outcome, specs: Sequence[ProcessSpec]) -> list[str]:
    return [f"{s.name:<20} {s.role:<10} {describe_exit(outcome.exit_codes.get(s.name))}"
            for s in specs]
