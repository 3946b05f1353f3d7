"""The rig launcher: every node of a rig as a separate process on loopback (spec §0, §8;
docs/rig.md).

    plan = plan_rig(load_rig("classical"), run_dir, LaunchOptions(token="s3cret"))
    with Launcher(plan) as rig:          # starts, waits for READY, stops everything at the end
        rig.start_run()                  # the target's run begins (its start gate)
        outcome = rig.supervise()        # until the target ends, a node dies or Ctrl-C
    outcome.exit_codes                   # per process: exit code (negative: killed by signal)

Processes (one per rig node, named as the node; a device node serving several joints is one
process serving all their channels, like a multi-axis drive). Each node runs from its typed
plan (`brahma.hil.plan`), which the launcher writes to `<run_dir>/<name>.plan.json` (mode
0600) and passes as its only argument:
    target      python -m brahma.hil.nodes.target --plan F      TargetPlan; listens on its
                                                                endpoint; External Mode on it
    controller  python -m brahma.hil.nodes.controller --plan F  ControllerPlan; connects to the
                                                                target
    device      python -m brahma.hil.nodes.device --plan F      DevicePlan: one ChannelPlan per
                                                                joint it serves (its DAC channel)
    host        brahma dashboard                                HTTP on the host node's endpoint
                                                                port (not started when headless)
(the dashboard runs as `python -m brahma.host.node_command dashboard ...`, only that command's
module imported, with the token in its environment, not on its command line).
`Launcher(plan, connect=ExternalModeClient.connect)` gives `connect_client`, the launcher's
client of the target (the factory comes from the host layer, above this one). Endpoints
"tcp/127.0.0.1:auto" get a free port at launch (`resolve_endpoints`). Node ids: target 1,
controller 2, device node 16 + its lowest channel (`node_ids`; distinct, since a channel
belongs to one node).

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
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from brahma.errors import ConfigError
from brahma.hil.defaults import TARGET_ID, TOKEN_ENV
from brahma.hil.plan import ChannelPlan, ControllerPlan, DevicePlan, LaunchOptions, Plan, TargetPlan
from brahma.hil.rig import Rig, device_nodes, node_ids, target_name
from brahma.hil.spawn import ChildProcess, LaunchError, describe_exit
from brahma.wire.auth import write_key

__all__ = ["ClientFactory", "LaunchError", "LaunchOptions", "Launcher", "NodeProcess", "Outcome",
           "ProcessSpec", "RigPlan", "describe_exit", "kill_process", "plan_rig",
           "resolve_endpoints"]

# each planned role's process: `python -m MODULE --plan FILE`
NODE_MODULES = {"target": "brahma.hil.nodes.target",
                "controller": "brahma.hil.nodes.controller",
                "device": "brahma.hil.nodes.device"}
# runs one `brahma` command with only its module imported (a process, not an import: the
# host layer is above this one)
NODE_COMMAND = "brahma.host.node_command"
LINK_KEY_FILE = "link.key"  # the run's link key in the run directory (0600)
# (endpoint, token, *, rig, timeout_s) -> a client with close(): ExternalModeClient.connect
ClientFactory = Callable[..., Any]
# a progress call that failed this shortly (s) before the target ended is not reported: the
# target closes its External Mode server, then exits (so the last status request of a run can
# go unanswered); measured: 0.07-0.19 s from the failed request's timeout to the exit, loaded
PROGRESS_END_S = 2.0


@dataclass(frozen=True)
class ProcessSpec:
    """One process of the rig: its name (files, messages), rig node, role, node id, the
    endpoint it listens on, its command line, and the plan it runs (written to `plan_path` at
    the start; the dashboard has none) with `env` added to its environment."""

    name: str
    node: str
    role: str
    node_id: int | None
    endpoint: str
    argv: tuple[str, ...]
    plan: Plan | None = None
    plan_path: Path | None = None
    env: Mapping[str, str] = field(default_factory=dict)

    @property
    def channels(self) -> tuple[int, ...]:
        """A device node's DAC channels, in the order of its plan."""
        return tuple(c.channel for c in self._channel_plans())

    @property
    def joints(self) -> tuple[str, ...]:
        """...and their joints, in the same order."""
        return tuple(f"{c.finger}_{c.joint}" for c in self._channel_plans())

    def _channel_plans(self) -> tuple[ChannelPlan, ...]:
        return self.plan.channels if isinstance(self.plan, DevicePlan) else ()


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
        """The dashboard's address with the token (to print; not for files)."""
        url = self.dashboard_address
        return None if url is None else f"{url}?token={self.options.token}"

    @property
    def dashboard_address(self) -> str | None:
        host = [p for p in self.processes if p.role == "host"]
        return f"http://127.0.0.1:{port_of(host[0].endpoint)}/" if host else None


# ----------------------------------------------------------------------------- wiring

def device_substep_s(joint: str, hand: Path | None = None) -> float:
    """The largest of 100, 50, 25, 12.5 us that the device model accepts for the finger load of
    `joint` (a light distal link makes the coupling mode fast: `brahma.io.sim.bench_motor`)."""
    from brahma.io.sim import bench_motor as dm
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


def _planned(name: str, role: str, node_id: int, endpoint: str, plan: Plan,
             run_dir: Path) -> ProcessSpec:
    path = run_dir / f"{name}.plan.json"
    argv = (sys.executable, "-m", NODE_MODULES[role], "--plan", str(path))
    return ProcessSpec(name, name, role, node_id, endpoint, argv, plan, path)


def plan_rig(rig: Rig, run_dir: Path, options: LaunchOptions) -> RigPlan:
    """The processes of `rig` with their plans (module docstring)."""
    o = options
    if not o.realtime and rig.physical_joints() and o.device_mode != "lockstep":
        raise ConfigError(f"rig {rig.name}: as fast as possible needs the device nodes in "
                          "lockstep (device_mode 'lockstep'); a free device runs on its own "
                          "clock")
    run_dir = Path(run_dir)
    endpoints, _ = resolve_endpoints(rig)
    ids = node_ids(rig)
    rig_arg = str(rig.path) if rig.path is not None else rig.name
    tname = target_name(rig)
    target_ep = endpoints[tname]
    auth = {"link_key": run_dir / LINK_KEY_FILE, "link_senders": tuple(sorted(ids.values()))}
    target = TargetPlan(
        rig=rig_arg, listen=target_ep, token=o.token, duration_s=o.duration_s or None,
        log=run_dir / "target.mcap", trace=run_dir / "trace.json" if o.trace else None,
        degrade=o.degrade, realtime=o.realtime, rt=o.rt, sync_wait_s=o.sync_wait_s,
        max_lag_s=o.max_lag_s, device_mode=o.device_mode, stale_after=o.stale_after,
        status_every_s=o.status_every_s, ready_timeout_s=o.ready_timeout_s, params=o.params,
        hand=o.hand, inject=o.inject, wait_start=True, **auth)
    procs = [_planned(tname, "target", TARGET_ID, target_ep, target, run_dir)]
    if rig.controller != tname:
        c = rig.controller
        procs.append(_planned(c, "controller", ids[c], endpoints[c], ControllerPlan(
            rig=rig_arg, listen=(endpoints[c],), connect=(target_ep,), node_id=ids[c],
            target_node=TARGET_ID, log=run_dir / "controller.mcap", hand=o.hand,
            ready_timeout_s=o.ready_timeout_s, inject=o.inject, node_name=c, rt=o.rt, **auth),
            run_dir))
    for node, served in device_nodes(rig).items():
        channels = tuple(  # one motor per channel; seed = its channel
            ChannelPlan(channel, seed=channel, finger=joint.partition("_")[0],
                        joint=joint.partition("_")[2], substep_s=device_substep_s(joint, o.hand))
            for joint, channel in served.items())
        procs.append(_planned(node, "device", ids[node], endpoints[node], DevicePlan(
            node_id=ids[node], rig=rig.name, listen=(endpoints[node],), connect=(target_ep,),
            channels=channels, mode=o.device_mode, period_s=1.0 / rig.base_hz,
            idle_timeout_s=o.device_idle_timeout_s + o.ready_timeout_s, hand=o.hand, rt=o.rt,
            **auth),
            run_dir))
    if not o.headless:
        for host in rig.nodes_of("host"):
            argv = (sys.executable, "-m", NODE_COMMAND, "dashboard", "--connect", target_ep,
                    "--rig", rig.name, "--port", str(port_of(endpoints[host.name])))
            procs.append(ProcessSpec(host.name, host.name, "host", None, endpoints[host.name],
                                     argv, env={TOKEN_ENV: o.token}))
    return RigPlan(rig, run_dir, options, endpoints, tuple(procs))


# ----------------------------------------------------------------------------- processes

class NodeProcess(ChildProcess):
    """One process of a `RigPlan` (`spawn.ChildProcess`): stdout teed to `<name>.out` (its
    JSON lines collected), stderr in `<name>.err`, in its own session, the spec's environment
    added to `env` (default: this process's); stopped by SIGINT (the dashboard: SIGTERM),
    then SIGTERM, then SIGKILL."""

    def __init__(self, spec: ProcessSpec, run_dir: Path, env: Mapping[str, str] | None = None,
                 stdin: bool = False) -> None:
        self.spec = spec
        first = (signal.SIGTERM,) if spec.role == "host" else (signal.SIGINT, signal.SIGTERM)
        super().__init__(spec.argv, spec.name, role=spec.role,
                         out_path=run_dir / f"{spec.name}.out",
                         err_path=run_dir / f"{spec.name}.err",
                         env={**(os.environ if env is None else env), **spec.env},
                         stdin=stdin, own_session=True, stop_signals=first)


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
        write_key(plan.run_dir / LINK_KEY_FILE)  # the run's link key, 0600 (docs/link.md)
        (plan.run_dir / "plan.json").write_text(json.dumps(self.describe(), indent=2))
        for spec in plan.processes:
            if spec.plan is not None:
                spec.plan.write(spec.plan_path)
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
        """plan.json: the processes, their endpoints, command lines and plan files (no
        secret: the token is in the target's plan file, readable by its owner only)."""
        p = self.plan
        return {"rig": p.rig.name, "endpoints": p.endpoints,
                "processes": [{"name": s.name, "node": s.node, "role": s.role,
                               "node_id": s.node_id, "endpoint": s.endpoint,
                               "channels": list(s.channels), "joints": list(s.joints),
                               "argv": list(s.argv),
                               "plan": None if s.plan_path is None else str(s.plan_path)}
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
        """Until the target ends (or `deadline_s` passes, or Ctrl-C): then stop the rest. A
        failed `progress` call is an event, unless the target ends within PROGRESS_END_S."""
        target = self.nodes[self.plan.target.name]
        dead: set[str] = set()
        interrupted = False
        reason = "target ended"
        limit = None if deadline_s is None else time.monotonic() + deadline_s
        next_progress = time.monotonic() + self.progress_every_s
        # progress failures not reported yet, (when, text): one the target's end follows within
        # PROGRESS_END_S is that end (its External Mode server closes before the process exits)
        failures: list[tuple[float, str]] = []
        try:
            while target.returncode is None:
                for name, node in self.nodes.items():
                    code = node.returncode
                    if code is not None and name not in dead:
                        dead.add(name)
                        self._event(f"node {name!r} ({node.spec.role}) ended: "
                                    f"{describe_exit(code)}")
                while failures and time.monotonic() - failures[0][0] > PROGRESS_END_S:
                    self._event(failures.pop(0)[1])
                if limit is not None and time.monotonic() > limit:
                    reason = f"supervision deadline of {deadline_s} s passed"
                    break
                if self.progress is not None and time.monotonic() >= next_progress:
                    next_progress += self.progress_every_s
                    try:
                        self.progress(self)
                    except Exception as e:  # progress is informative only
                        failures.append((time.monotonic(), f"progress: {type(e).__name__}: {e}"))
                    else:  # the target answers again: the failures were not its end
                        while failures:
                            self._event(failures.pop(0)[1])
                time.sleep(0.05)
        except KeyboardInterrupt:
            interrupted = True
            reason = "interrupted (Ctrl-C)"
            self._event("Ctrl-C: stopping the rig (target first)")
        if target.returncode is None:  # not the target's end (a deadline, Ctrl-C)
            for _, text in failures:
                self._event(text)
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

