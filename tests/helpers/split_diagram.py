"""One diagram over two nodes, for the tests of edges between nodes (`brahma.blocks.remote`):

    node "a", task "fast" (1 kHz)              node "b", task "slow" (every 4th tick)
    src: [sin(2 pi 7 t), 1000 t] ──────┬─────> lp: low-pass (tau 5 ms)
    gain: 3 x lp.y   <─────────────────│────────┘
                                       └─────> echo: 1 x src.y (what b received: its
                                               second signal is the source's tick)

Edges both ways (a -> b, then b -> a one step later), a same-rate and a slower task; every
output is tapped on the node that computes it. `InMemoryEdges` is a transport within one
process (a queue per receiver), so both halves can run interleaved in a test.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from brahma.blocks.block import Block, Context, PortSpec
from brahma.blocks.diagram import DiagramBuilder
from brahma.blocks.filters import LowPass
from brahma.blocks.source import SourceBlock
from brahma.rt.params import ParamSpec

TAPS = ("src", "lp", "gain", "echo")


class Gain(Block):
    def __init__(self, name: str, size: int, unit: str, k: float, divisor: int = 1) -> None:
        super().__init__(name, divisor)
        signals = tuple(f"y{i}" for i in range(size))
        self.declare_input("u", size, unit, signals)
        self.declare_output("y", size, unit, signals)
        self.k = self.declare_param(f"{name}.k", ParamSpec("float"), k)

    def step(self, ctx: Context, state: None) -> None:
        np.multiply(ctx.u[0], ctx.params[self.k], out=ctx.y[0])


def example_builder() -> DiagramBuilder:
    b = DiagramBuilder(1000.0, node="a")
    src = b.add(SourceBlock("src", ("s0", "s1"), "V", 1,
                            lambda t: np.array([np.sin(2 * np.pi * 7 * t), 1000.0 * t])),
                "fast")
    lp = b.add(LowPass("lp", ("s0", "s1"), "V", 4, tau_s=0.005), "slow", node="b")
    gain = b.add(Gain("gain", 2, "V", 3.0), "fast")
    echo = b.add(Gain("echo", 2, "V", 1.0, divisor=4), "slow", node="b")
    b.connect(src.output("y"), lp.input("u"))
    b.connect(src.output("y"), echo.input("u"))
    b.connect(lp.output("y"), gain.input("u"))
    for name in TAPS:
        b.export_tap(b.block(name).output("y"), name)
    return b


def step_tick(diagram, k: int) -> None:
    """One base tick of a built diagram, its tasks in order (what the AFAP executive does)."""
    for task in diagram.tasks:
        if k % task.divisor == 0:
            task.step(k, k / diagram.base_rate_hz)


class _Queue:
    def __init__(self) -> None:
        self.items: deque[tuple[np.ndarray, int]] = deque()

    def take(self, timeout_s: float) -> tuple[np.ndarray, int] | None:
        return self.items.popleft() if self.items else None


class _Fanout:
    def __init__(self, queues: list[_Queue]) -> None:
        self.queues = queues
        self.sent = 0

    def send(self, value: np.ndarray, tick: int) -> None:
        self.sent += 1
        for q in self.queues:
            q.items.append((value.copy(), tick))


class InMemoryEdges:
    """A transport inside one process: every receiver of a key gets what its sender sends."""

    def __init__(self) -> None:
        self.queues: dict[str, list[_Queue]] = {}
        self.senders: dict[str, _Fanout] = {}

    def sender(self, key: str, spec: PortSpec) -> _Fanout:
        return self.senders.setdefault(key, _Fanout(self.queues.setdefault(key, [])))

    def receiver(self, key: str, spec: PortSpec) -> _Queue:
        q = _Queue()
        self.queues.setdefault(key, []).append(q)
        return q
