"""What each process of a rig runs, as typed plans: every option of a node and its default,
declared once. The launcher writes one plan per process to `<run_dir>/<name>.plan.json` (mode
0600: the target's holds the token) and starts the node as `python -m brahma.hil.nodes.<role>
--plan FILE`; `brahma controller` and `brahma device` build the same plan from their options
(their parsers take the defaults from these fields) and run it in process.

    plan = ControllerPlan(connect=("tcp/127.0.0.1:7447",), log=Path("controller.mcap"))
    plan.write(run_dir / "controller.plan.json")
    assert ControllerPlan.read(run_dir / "controller.plan.json") == plan

`LaunchOptions` are `brahma run`'s: what the launcher turns into the plans (`plan_rig`). Only
the standard library is imported here: the parsers read these defaults for --help.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar, TypeVar

from brahma.errors import BrahmaError
from brahma.hil.defaults import (
    BASE_PERIOD_S,
    CONTROLLER_ID,
    DEVICE_MODES,
    DEVICE_SUBSTEP_S,
    FIRST_COMMAND_S,
    MAX_LAG_S,
    READY_TIMEOUT_S,
    STALE_AFTER,
    STATUS_EVERY_S,
    STOP_GRACE_S,
    TARGET_ID,
)
from brahma.hil.plan_codec import Plan, PlanError

__all__ = ["ChannelPlan", "ControllerPlan", "DevicePlan", "LaunchOptions", "Plan", "PlanError",
           "TargetPlan", "plan_main"]


def _priority(plan: Plan, field: str) -> None:
    plan.require(1 <= getattr(plan, field) <= 99, field, "a SCHED_FIFO priority 1..99")


def _endpoints(plan: ControllerPlan | DevicePlan) -> None:
    if not (plan.listen or plan.connect):
        raise plan.error("listen", "expected at least one endpoint in listen or connect")


@dataclass(frozen=True)
class TargetPlan(Plan):
    """The rig's target (`brahma.hil.nodes.target`): plant, boards, the controller in process
    or the remote controller's side, the watchdog, External Mode on its endpoint."""

    KIND: ClassVar[str] = "target"

    rig: str  # bundled rig name or rig TOML file
    listen: str  # its endpoint, tcp/HOST:PORT; the other nodes connect to it
    token: str  # External Mode write token (a secret: the plan file is 0600)
    duration_s: float | None = None  # None: until STOP or a signal
    log: Path | None = None  # MCAP run log
    trace: Path | None = None  # Perfetto task trace
    degrade: bool = False  # after the watchdog fired: 0 V until commands return (else stop)
    realtime: bool = True  # False: as fast as possible (needs duration_s)
    rt: bool = True  # real-time settings (SCHED_FIFO, mlockall)
    sync_wait_s: float = 0.0  # a controller tick waits this long for its command (0: none)
    first_command_s: float = FIRST_COMMAND_S  # the watchdog's allowance for the first command
    max_lag_s: float = MAX_LAG_S  # a tick this far behind real time: 0 V (0: no guard)
    device_mode: str = "free"  # device nodes on their own clock, or "lockstep"
    stale_after: int = STALE_AFTER  # reads and base periods without a device sample: stale
    link_priority: int | None = 50  # SCHED_FIFO of the link's threads with rt (None: normal)
    status_every_s: float = STATUS_EVERY_S  # a status line on stderr this often (0: none)
    ready_timeout_s: float = READY_TIMEOUT_S  # for every node to answer
    params: Path | None = None  # parameter values and timed changes (TOML or JSON)
    hand: Path | None = None  # hand parameter file (default: the built-in BRAHMA hand)
    inject: str | None = None  # link faults on its publishers (`brahma.wire.faults` spec)
    wait_start: bool = False  # after READY, wait for a line "start" on stdin
    link_key: Path | None = None  # the run's link key (0600 file; None: unauthenticated)
    link_senders: tuple[int, ...] = ()  # node ids of the rig's plan (the only senders allowed)

    def __post_init__(self) -> None:
        super().__post_init__()
        self.require(bool(self.token), "token", "a non-empty token")
        self.require(self.device_mode in DEVICE_MODES, "device_mode", f"one of {DEVICE_MODES}")
        self.require(self.realtime or self.duration_s is not None, "duration_s",
                     "a duration when realtime is false (as fast as possible never waits)")
        self.require(self.duration_s is None or self.duration_s > 0, "duration_s",
                     "a positive number of seconds or null")
        self.require(self.stale_after >= 1, "stale_after", "a count >= 1")
        for name in ("sync_wait_s", "max_lag_s", "status_every_s"):
            self.require(getattr(self, name) >= 0, name, "a number of seconds >= 0")
        for name in ("first_command_s", "ready_timeout_s"):
            self.require(getattr(self, name) > 0, name, "a positive number of seconds")
        if self.link_priority is not None:
            _priority(self, "link_priority")


@dataclass(frozen=True)
class ControllerPlan(Plan):
    """The controller node (`brahma.hil.nodes.controller`, `brahma controller`)."""

    KIND: ClassVar[str] = "controller"

    rig: str = "classical"  # bundled rig name or rig TOML file: fingers, rates
    listen: tuple[str, ...] = ()  # endpoints to listen on
    connect: tuple[str, ...] = ()  # the target's endpoint(s)
    node_id: int = CONTROLLER_ID
    target_node: int = TARGET_ID
    log: Path | None = None  # MCAP log of the node's own view
    hand: Path | None = None  # hand parameter file (default: the built-in BRAHMA hand)
    target_timeout_s: float = 0.5  # no sensor frame for this long after the first: target lost
    idle_timeout_s: float = 120.0  # no frame and no command from the start: exit 3 (0: never)
    ready_timeout_s: float = READY_TIMEOUT_S  # for the target to connect
    inject: str | None = None  # link faults on its publishers (`brahma.wire.faults` spec)
    node_name: str = "controller"  # its rig node name, for inject's nodes=
    rt: bool = True  # mlockall, gc freeze, SCHED_FIFO for the link's threads (the servo's)
    fifo_priority: int = 70  # of the link's threads: under the target's loop (80)
    link_key: Path | None = None  # the run's link key (0600 file; None: unauthenticated)
    link_senders: tuple[int, ...] = ()  # node ids of the rig's plan (the only senders allowed)

    def __post_init__(self) -> None:
        super().__post_init__()
        _endpoints(self)
        _priority(self, "fifo_priority")
        self.require(self.target_timeout_s > 0, "target_timeout_s", "a positive number of s")
        self.require(self.idle_timeout_s >= 0, "idle_timeout_s", "a number of seconds >= 0")
        self.require(self.ready_timeout_s > 0, "ready_timeout_s", "a positive number of s")


@dataclass(frozen=True)
class ChannelPlan(Plan):
    """One motor of a device node: its DAC channel (and topics; checked by the node's
    `NodeConfig`), the seed of its unit draw and noise, the finger joint it carries, its
    model's integration sub-step."""

    KIND: ClassVar[str] = "channel"

    channel: int = 0
    seed: int = 0
    finger: str = "IV"  # as in the hybrid rig
    joint: str = "theta5"  # as in H4
    substep_s: float = DEVICE_SUBSTEP_S


@dataclass(frozen=True)
class DevicePlan(Plan):
    """A device node (`brahma.hil.nodes.device`, `brahma device`): one or several channels
    (a multi-axis drive), one loop, one link."""

    KIND: ClassVar[str] = "device"

    node_id: int
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    rig: str = "default"  # the link's key prefix brahma/<rig>/
    channels: tuple[ChannelPlan, ...] = (ChannelPlan(),)
    mode: str = "free"  # own clock, or "lockstep": one period per DAC frame
    period_s: float = BASE_PERIOD_S  # own loop period, or the period advanced per frame
    unit: str = "bench-1"  # named unit parameter set: bench-1 | nominal
    exact_unit: bool = False  # the named unit as is, without the seeded tolerance draw
    load: str = "finger"  # finger (a finger joint: inertia + gravity) | inertia
    load_inertia: float = 1e-5  # of the "inertia" load, kg m^2
    encoder_jitter_counts: float = 0.0  # encoder edge jitter, std in counts
    current_noise_v: float = 0.002  # current monitor noise at the ADC, V std
    watchdog_s: float = 0.1  # free mode: no DAC frame for this long disables the amplifiers
    heartbeat_s: float = 0.05
    idle_timeout_s: float = 0.0  # no DAC frame and no command for this long: exit 3 (0: never)
    hand: Path | None = None  # hand parameter file (`brahma device --params`)
    rt: bool = True  # SCHED_FIFO for the loop and the link's threads, mlockall, gc frozen
    fifo_priority: int = 75  # between the target's loop (80) and the controller node (70)
    link_key: Path | None = None  # the run's link key (0600 file; None: unauthenticated)
    link_senders: tuple[int, ...] = ()  # node ids of the rig's plan (the only senders allowed)

    def __post_init__(self) -> None:
        super().__post_init__()
        _endpoints(self)
        _priority(self, "fifo_priority")
        self.require(bool(self.channels), "channels", "at least one channel")
        self.require(self.mode in DEVICE_MODES, "mode", f"one of {DEVICE_MODES}")


@dataclass(frozen=True)
class LaunchOptions(Plan):
    """What `brahma run` asks of the rig's processes; `launcher.plan_rig` makes the plans."""

    KIND: ClassVar[str] = "launch"

    token: str
    duration_s: float | None = 10.0
    headless: bool = True
    degrade: bool = TargetPlan.degrade
    realtime: bool = TargetPlan.realtime  # False: as fast as possible (devices in lockstep)
    rt: bool = TargetPlan.rt  # real-time settings for every node
    sync_wait_s: float = TargetPlan.sync_wait_s
    status_every_s: float = TargetPlan.status_every_s
    ready_timeout_s: float = READY_TIMEOUT_S
    grace_s: float = STOP_GRACE_S  # between the stop's steps (the end, SIGINT, SIGTERM, KILL)
    device_mode: str = TargetPlan.device_mode
    stale_after: int = TargetPlan.stale_after
    max_lag_s: float = TargetPlan.max_lag_s
    device_idle_timeout_s: float = 5.0  # after the start-up allowance (ready_timeout_s)
    params: Path | None = None
    hand: Path | None = None
    trace: bool = False
    inject: str | None = None  # link faults for the target and the controller node


P = TypeVar("P", bound=Plan)


def plan_main(cls: type[P], run: Callable[[P], int], argv: Sequence[str] | None,
              prog: str) -> int:
    """A node's process: `python -m PROG --plan FILE` reads its plan and runs it; a bad plan,
    or an error the node reports at its start, exits 2 with the message on stderr."""
    parser = argparse.ArgumentParser(prog=f"python -m {prog}",
                                     description=f"Run a {cls.KIND} node from its plan file "
                                     "(brahma.hil.plan), as the rig launcher does.")
    parser.add_argument("--plan", type=Path, required=True, metavar="FILE")
    args = parser.parse_args(argv)
    try:
        return run(cls.read(args.plan))
    except BrahmaError as e:
        print(f"{prog}: error: {e}", file=sys.stderr, flush=True)
        return 2
