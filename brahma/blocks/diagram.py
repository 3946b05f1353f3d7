"""Diagrams: blocks connected port to port, built into the executive's tasks (Drake's
`DiagramBuilder`, python-control's `interconnect`).

    b = DiagramBuilder(base_rate_hz=1000.0)
    ref = b.add(ReferenceBlock(...), task="controller")
    servo = b.add(ServoBlock(...), task="controller")
    b.connect(ref.output("theta_ref"), servo.input("theta_ref"))
    b.export_tap(servo.output("error"), "error")
    diagram = b.build()
    diagram.install(executive)            # one executive task per task name, in order

A block may be assigned to a node (`add(..., node=...)`): `build(node=n, edges=transport)` then
builds node n's part, and an edge to or from another node's block goes over the transport
(`brahma.blocks.remote`), so one diagram runs in one process or split across nodes.

Each task is a list of blocks of one rate, run in the order of their connections (a block after
the blocks it reads; an `at_end` output is a unit delay and orders nothing). An edge inside a
task is a shared buffer; an edge between tasks is a `Mailbox` stamped with the writer's tick
(+ its divisor for an `at_end` output), so the reader's lag is measured
(`Diagram.edge_lag`). The diagram owns the parameter server (every block's parameters, each
declared by one block) and the taps it exported.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from brahma.blocks.block import Block, Context, PortRef
from brahma.blocks.remote import (
    EdgeTransport,
    ReceivingEdge,
    SendingEdge,
    edge_key,
    lockstep_stamp,
)
from brahma.errors import ConfigError
from brahma.rt.executive import Executive
from brahma.rt.params import ParamServer
from brahma.rt.ports import LagSummary, Mailbox
from brahma.rt.taps import Tap, TapSet
from brahma.rt.task import Task


@dataclass(frozen=True)
class TapExport:
    name: str
    port: PortRef
    doc: str


@dataclass
class _Bound:
    """One block as its task runs it."""

    block: Block
    state: Any
    ctx: Context
    reads: list[tuple[Mailbox, int]]  # (mailbox, input index): copied in before the step
    writes: list[tuple[Mailbox, int, int]]  # (mailbox, output index, tick offset): after it
    taps: list[tuple[Tap, int]]  # (tap, output index): written after the step


class DiagramTask:
    """An executive task: the blocks of one rate, in order (module docstring)."""

    def __init__(self, name: str, divisor: int, bound: list[_Bound], params: ParamServer,
                 pulls: Sequence[ReceivingEdge] = ()) -> None:
        self.name, self.divisor = name, divisor
        self._bound = bound
        self._params = params
        self._pulls = tuple(pulls)  # edges from other nodes, taken in before the blocks run
        self.last_tick = -divisor
        self.missed = 0  # activations the executive skipped (the "skip" overrun policy)
        self._holders = [b.block for b in bound if hasattr(b.block, "hold")]
        # per block, what its step needs, bound once (the loop runs every tick)
        self._plan = [(b.block.step, b.ctx, b.state, b.reads, b.writes, b.taps) for b in bound]

    @property
    def hold(self) -> bool:
        """True holds every block of the task that has a hold (0 V out, e.g. an E-stop)."""
        return any(b.hold for b in self._holders)

    @hold.setter
    def hold(self, value: bool) -> None:
        for b in self._holders:
            b.hold = value

    @property
    def blocks(self) -> tuple[Block, ...]:
        return tuple(b.block for b in self._bound)

    def step(self, tick: int, t: float) -> None:
        self.missed += (tick - self.last_tick) // self.divisor - 1
        snap = self._params.snapshot()
        for pull in self._pulls:
            pull.pump(tick)
        for step, ctx, state, reads, writes, taps in self._plan:
            ctx.tick, ctx.t, ctx.params = tick, t, snap
            if reads:
                for box, i in reads:
                    ctx.u[i][...] = box.read_at(tick).value
            step(ctx, state)
            if writes:
                for box, i, offset in writes:
                    box.write(ctx.y[i], tick + offset)
            for tap, i in taps:
                tap.write(tick, t, ctx.y[i])
        self.last_tick = tick


class Diagram:
    """A built diagram: its tasks, parameter server, taps and the states of its blocks."""

    def __init__(self, base_rate_hz: float, tasks: list[DiagramTask], params: ParamServer,
                 taps: TapSet, tap_info: dict[str, dict[str, str]],
                 states: dict[str, Any], mailboxes: dict[str, Mailbox],
                 outputs: dict[str, np.ndarray], tapped: dict[str, str],
                 received: Sequence[ReceivingEdge] = ()) -> None:
        self.base_rate_hz = base_rate_hz
        self.received = tuple(received)  # the edges this node receives from other nodes
        self.tasks = tasks
        self.params = params
        self.taps = taps
        self.tap_info = tap_info
        self._states = states
        self.mailboxes = mailboxes
        self._outputs = outputs
        self._tapped = tapped  # tap name -> "block.port"
        self._divisors = {b.name: t.divisor for t in tasks for b in t.blocks}

    def task(self, name: str) -> DiagramTask:
        for t in self.tasks:
            if t.name == name:
                return t
        raise KeyError(f"no task {name!r} (tasks: {', '.join(t.name for t in self.tasks)})")

    def state(self, block: Block) -> Any:
        """The per-run state of `block`."""
        return self._states[block.name]

    def value(self, port: PortRef) -> np.ndarray:
        """The buffer of an output port (its last value)."""
        return self._outputs[str(port)]

    def tapped(self, tap: str) -> np.ndarray:
        """The buffer of the output exported as tap `tap` (its last value)."""
        return self._outputs[self._tapped[tap]]

    def tap_rates(self) -> dict[str, float]:
        """Sample rate (Hz) of each exported tap: the base rate over its block's divisor."""
        return {name: self.base_rate_hz / self._divisors[port.split(".", 1)[0]]
                for name, port in self._tapped.items()}

    def edge_lag(self, dst: PortRef) -> LagSummary | None:
        """Reader tick minus stamped tick of the cross-task edge into `dst` (None: no reads)."""
        return self.mailboxes[str(dst)].lag_summary()

    def install(self, executive: Executive,
                wrap: Callable[[DiagramTask], Task] | None = None) -> None:
        """Add the tasks to `executive` in order (`wrap` may stand in for each, keeping its
        name: live timing, an E-stop gate)."""
        for t in self.tasks:
            executive.add_task(t if wrap is None else wrap(t), divisor=t.divisor, name=t.name)


class DiagramBuilder:
    """Adds blocks, connects ports, exports taps, and builds the `Diagram` (module docstring)."""

    def __init__(self, base_rate_hz: float, node: str | None = None) -> None:
        """`node`: where the blocks added without a node run."""
        if not (np.isfinite(base_rate_hz) and base_rate_hz > 0):
            raise ConfigError(f"base rate: expected a positive rate in Hz, got {base_rate_hz!r}")
        self.base_rate_hz = float(base_rate_hz)
        self.node = node
        self._blocks: list[Block] = []
        self._task_of: dict[str, str] = {}
        self._node_of: dict[str, str | None] = {}
        self._edges: dict[str, PortRef] = {}  # input "block.port" -> its source output
        self._fixed: dict[str, np.ndarray] = {}
        self._taps: list[TapExport] = []
        self._built = False
        self.params = ParamServer()  # declared at build; blocks may keep it before
        self.taps = TapSet()  # the exported taps are added at build

    def task_of(self, name: str) -> str:
        """The task a block was added to."""
        self.block(name)
        return self._task_of[name]

    def block(self, name: str) -> Block:
        for b in self._blocks:
            if b.name == name:
                return b
        raise ConfigError(f"diagram: no block {name!r} (blocks: "
                          f"{', '.join(b.name for b in self._blocks)})")

    def node_of(self, name: str) -> str | None:
        """The node a block runs on (the builder's `node` unless added with one)."""
        self.block(name)
        return self._node_of[name] or self.node

    def add(self, block: Block, task: str | None = None, node: str | None = None) -> Block:
        """Add `block` to `task` (default: "rate<divisor>"), on `node` (default: the
        builder's); every block of a task has the task's divisor."""
        if any(b.name == block.name for b in self._blocks):
            raise ConfigError(f"diagram: two blocks named {block.name!r}")
        task = task or f"rate{block.divisor}"
        for other in self._blocks:
            if self._task_of[other.name] == task and other.divisor != block.divisor:
                raise ConfigError(f"diagram: task {task!r} runs every {other.divisor} ticks "
                                  f"({other.name}); block {block.name!r} every {block.divisor}")
        self._blocks.append(block)
        self._task_of[block.name] = task
        self._node_of[block.name] = node
        return block

    def connect(self, src: PortRef, dst: PortRef) -> None:
        """Wire an output to an input (an input has one source)."""
        if src.kind != "output" or dst.kind != "input":
            raise ConfigError(f"connect: expected an output then an input, got {src} ({src.kind}) "
                              f"-> {dst} ({dst.kind})")
        self._known(src.block)
        self._known(dst.block)
        a, b = src.spec, dst.spec
        if a.size != b.size or a.dtype != b.dtype:
            raise ConfigError(f"connect {src} -> {dst}: {a.size} x {a.dtype} into {b.size} x "
                              f"{b.dtype}")
        if a.unit != b.unit:
            raise ConfigError(f"connect {src} -> {dst}: unit {a.unit!r} into {b.unit!r}")
        if str(dst) in self._edges or str(dst) in self._fixed:
            raise ConfigError(f"connect: input {dst} already has a source")
        self._edges[str(dst)] = src

    def source_of(self, dst: PortRef) -> PortRef:
        """The output connected to input `dst`."""
        src = self._edges.get(str(dst))
        if src is None:
            raise ConfigError(f"diagram: input {dst} is not connected")
        return src

    def fix_input(self, dst: PortRef, value: Any) -> None:
        """Hold an input at a constant instead of connecting it."""
        self._known(dst.block)
        if dst.kind != "input" or str(dst) in self._edges:
            raise ConfigError(f"fix_input: {dst} is not a free input")
        v = np.broadcast_to(np.asarray(value, dtype=dst.spec.dtype), (dst.spec.size,)).copy()
        self._fixed[str(dst)] = v

    def export_tap(self, port: PortRef, name: str | None = None, doc: str | None = None) -> None:
        """Tap an output (logged, streamed to External Mode) under `name` (default: block.port)."""
        self._known(port.block)
        if port.kind != "output":
            raise ConfigError(f"export_tap: {port} is an input; tap the output feeding it")
        name = name or str(port)
        if any(t.name == name for t in self._taps):
            raise ConfigError(f"export_tap: two taps named {name!r}")
        self._taps.append(TapExport(name, port, doc if doc is not None else port.spec.doc))

    def _known(self, block: Block) -> None:
        if not any(b is block for b in self._blocks):
            raise ConfigError(f"diagram: block {block.name!r} was not added")

    # ---- build
    def build(self, *, initial: Mapping[str, Any] | None = None, tap_capacity: int = 8192,
              node: str | None = None, edges: EdgeTransport | None = None,
              wait_s: float = 0.0) -> Diagram:
        """The diagram; `initial` overrides parameters' initial values (e.g. a --params file).

        `node`: build that node's part only (None: every block, in this process); the edges
        to and from other nodes' blocks go over `edges`, read as the newest sample or, with
        `wait_s` > 0, in lockstep (`brahma.blocks.remote`)."""
        if self._built:
            raise ConfigError("diagram: a builder builds once")
        self._built = True
        here = self._blocks if node is None else [b for b in self._blocks
                                                   if self.node_of(b.name) == node]
        if not here:
            raise ConfigError(f"diagram: no block runs on node {node!r}")
        mine = {b.name for b in here}
        params = self._params(dict(initial or {}), here)
        outputs = {f"{b.name}.{p.name}": p.zeros() for b in here for p in b.outputs}
        inputs: dict[str, np.ndarray] = {}
        mailboxes: dict[str, Mailbox] = {}
        reads: dict[str, list[tuple[Mailbox, int]]] = {b.name: [] for b in here}
        writes: dict[str, list[tuple[Any, int, int]]] = {b.name: [] for b in here}
        pulls: dict[str, list[ReceivingEdge]] = {}
        sending: dict[str, SendingEdge] = {}
        position = self._positions()
        for b in self._blocks:
            for i, p in enumerate(b.inputs):
                key = f"{b.name}.{p.name}"
                if key in self._fixed:
                    inputs[key] = self._fixed[key]
                    continue
                src = self._edges.get(key)
                if src is None:
                    raise ConfigError(f"diagram: input {key} is not connected (connect it or "
                                      "fix_input it)")
                s_here, d_here = src.block.name in mine, b.name in mine
                offset = src.block.divisor if src.spec.at_end else 0
                if not d_here:
                    if s_here and str(src) not in sending:  # one sender per output
                        sending[str(src)] = SendingEdge(
                            self._transport(edges, src, key).sender(edge_key(src), src.spec))
                        writes[src.block.name].append((sending[str(src)], src.index, offset))
                    continue
                if s_here and self._task_of[src.block.name] == self._task_of[b.name]:
                    inputs[key] = outputs[str(src)]  # the same buffer
                    continue
                box: Mailbox = Mailbox(f"{src} -> {key}", initial=p.zeros(),
                                       initial_tick=0 if s_here else -1)
                mailboxes[key] = box
                inputs[key] = p.zeros()
                reads[b.name].append((box, i))
                if s_here:
                    writes[src.block.name].append((box, src.index, offset))
                    continue
                expected = None if wait_s <= 0 else lockstep_stamp(
                    src.block.divisor, offset, position[src.block.name] < position[b.name])
                receiver = self._transport(edges, src, key).receiver(edge_key(src), src.spec)
                pulls.setdefault(self._task_of[b.name], []).append(
                    ReceivingEdge(edge_key(src), key, src.spec, receiver, box,
                                  expected=expected, wait_s=wait_s))
        taps = self.taps
        tap_info: dict[str, dict[str, str]] = {}
        tap_of: dict[str, list[tuple[Tap, int]]] = {b.name: [] for b in here}
        exported = [e for e in self._taps if e.port.block.name in mine]
        for e in exported:
            spec = e.port.spec
            tap = taps.add(e.name, (spec.size,), capacity=tap_capacity)
            tap_of[e.port.block.name].append((tap, e.port.index))
            tap_info[e.name] = {"unit": spec.unit, "doc": e.doc}
        states = {b.name: b.create_state() for b in here}
        base_period = 1.0 / self.base_rate_hz
        tasks: list[DiagramTask] = []
        for name in dict.fromkeys(self._task_of[b.name] for b in here):
            members = [b for b in here if self._task_of[b.name] == name]
            bound = [_Bound(b, states[b.name],
                            Context([inputs[f"{b.name}.{p.name}"] for p in b.inputs],
                                    [outputs[f"{b.name}.{p.name}"] for p in b.outputs],
                                    b.divisor * base_period),
                            reads[b.name], writes[b.name], tap_of[b.name])
                     for b in self._order(members)]
            tasks.append(DiagramTask(name, members[0].divisor, bound, params,
                                     pulls.get(name, ())))
        return Diagram(self.base_rate_hz, tasks, params, taps, tap_info, states, mailboxes,
                       outputs, {e.name: str(e.port) for e in exported},
                       [r for rs in pulls.values() for r in rs])

    @staticmethod
    def _transport(edges: EdgeTransport | None, src: PortRef, dst: str) -> EdgeTransport:
        if edges is None:
            raise ConfigError(f"diagram: the edge {src} -> {dst} crosses nodes; building one "
                              "node's part needs a transport (edges=...)")
        return edges

    def _positions(self) -> dict[str, tuple[int, int]]:
        """Each block's place in a one-process run: (task index, index in its task's order)."""
        tasks = list(dict.fromkeys(self._task_of[b.name] for b in self._blocks))
        pos: dict[str, tuple[int, int]] = {}
        for ti, name in enumerate(tasks):
            members = [b for b in self._blocks if self._task_of[b.name] == name]
            for bi, b in enumerate(self._order(members)):
                pos[b.name] = (ti, bi)
        return pos

    def _params(self, initial: dict[str, Any], here: Sequence[Block]) -> ParamServer:
        params = self.params
        owner: dict[str, str] = {}
        for b in here:
            for p in b.params:
                if p.name in owner:
                    raise ConfigError(f"diagram: parameter {p.name!r} is declared by both "
                                      f"{owner[p.name]!r} and {b.name!r} (one owner each)")
                owner[p.name] = b.name
                params.declare(p.name, p.spec, initial.pop(p.name, p.initial))
        if initial:
            elsewhere = {p.name: b for b in self._blocks if b not in here for p in b.params}
            for name in sorted(initial):
                if name in elsewhere:
                    b = elsewhere[name]
                    raise ConfigError(f"diagram: parameter {name!r} belongs to block {b.name!r}"
                                      f", which runs on node {self.node_of(b.name)!r}: set it "
                                      "there")
            raise ConfigError(f"diagram: no block reads parameter(s) {sorted(initial)}")
        return params

    def _order(self, members: Sequence[Block]) -> list[Block]:
        """Kahn's order over the task's own edges (add order among equals)."""
        names = {b.name for b in members}
        after: dict[str, set[str]] = {b.name: set() for b in members}
        for dst, src in self._edges.items():
            d = dst.split(".", 1)[0]
            s = src.block.name
            if d in names and s in names and not src.spec.at_end and s != d:
                after[d].add(s)
            elif d in names and s == d and not src.spec.at_end:
                raise ConfigError(f"diagram: {src} feeds its own block {d!r} in the same step "
                                  "(an algebraic loop; declare the output at_end)")
        order: list[Block] = []
        done: set[str] = set()
        while len(order) < len(members):
            ready = [b for b in members if b.name not in done and after[b.name] <= done]
            if not ready:
                loop = sorted(n for n in names if n not in done)
                raise ConfigError(f"diagram: algebraic loop among {loop} (declare one of the "
                                  "outputs at_end, or put the blocks in different tasks)")
            order.append(ready[0])
            done.add(ready[0].name)
        return order
