"""The block layer: ports, parameters and rates declared by blocks; the builder's checks; task
order, shared buffers inside a task, mailboxes (with their lag) across tasks; the executive runs
the built tasks."""

from __future__ import annotations

import numpy as np
import pytest

from brahma.blocks.block import Block, Context
from brahma.blocks.diagram import DiagramBuilder
from brahma.errors import ConfigError
from brahma.rt import Executive, ExecutiveConfig, ParamSpec, RtSettings


class Counter(Block):
    """y = the number of steps so far (at_end: after this step, or at the start of it)."""

    def __init__(self, name: str, divisor: int = 1, at_end: bool = False) -> None:
        super().__init__(name, divisor)
        self.declare_output("n", 1, "count", ("n",), at_end=at_end)

    def create_state(self) -> list[int]:
        return [0]

    def step(self, ctx: Context, state: list[int]) -> None:
        ctx.y[0][0] = state[0]
        state[0] += 1
        if self.outputs[0].at_end:
            ctx.y[0][0] = state[0]


class Gain(Block):
    """y = k u, k a parameter; records the ticks it ran at."""

    def __init__(self, name: str, divisor: int = 1, k: float = 2.0) -> None:
        super().__init__(name, divisor)
        self.declare_input("u", 1, "count", ("u",))
        self.declare_output("y", 1, "count", ("y",))
        self.k = self.declare_param(f"{name}.k", ParamSpec("float"), k)
        self.seen: list[tuple[int, float]] = []

    def step(self, ctx: Context, state: None) -> None:
        ctx.y[0][:] = ctx.params[self.k] * ctx.u[0]
        self.seen.append((ctx.tick, float(ctx.u[0][0])))


def run(diagram, ticks: int) -> None:
    ex = Executive(ExecutiveConfig(base_rate_hz=1000.0, realtime=False, rt=RtSettings.none()),
                   params=diagram.params)
    diagram.install(ex)
    ex.run(ticks=ticks)


def test_a_task_runs_its_blocks_in_the_order_of_their_edges_on_shared_buffers():
    b = DiagramBuilder(1000.0)
    g = b.add(Gain("g"), "main")  # added first, but it reads c
    c = b.add(Counter("c"), "main")
    b.connect(c.output("n"), g.input("u"))
    b.export_tap(g.output("y"), "y")
    d = b.build()
    assert [x.name for x in d.task("main").blocks] == ["c", "g"]
    assert d.value(c.output("n")) is d._outputs["c.n"]
    run(d, 5)
    assert g.seen == [(k, float(k)) for k in range(5)]  # same tick: no delay
    y = d.taps["y"].read_since(0)
    assert y.ticks.tolist() == [0, 1, 2, 3, 4] and y.values[:, 0].tolist() == [0, 2, 4, 6, 8]
    assert d.mailboxes == {}


def test_an_edge_between_tasks_is_a_mailbox_whose_lag_is_measured():
    b = DiagramBuilder(1000.0)
    c = b.add(Counter("c", 1, at_end=True), "fast")  # the count after its step: tick + 1
    g = b.add(Gain("g", divisor=4), "slow")
    b.connect(c.output("n"), g.input("u"))
    d = b.build()
    assert [t.name for t in d.tasks] == ["fast", "slow"] and d.task("slow").divisor == 4
    run(d, 12)
    # the fast task runs first at each tick: the slow one reads the value stamped tick + 1
    assert g.seen == [(0, 1.0), (4, 5.0), (8, 9.0)]
    lag = d.edge_lag(g.input("u"))
    assert lag.count == 3 and lag.histogram == {-1: 3}


def test_parameters_are_declared_once_each_and_overridden_by_initial_values():
    b = DiagramBuilder(1000.0)
    c = b.add(Counter("c"))
    g = b.add(Gain("g", k=3.0))
    b.connect(c.output("n"), g.input("u"))
    d = b.build(initial={"g.k": 5.0})
    assert d.params.get("g.k") == 5.0
    b2 = DiagramBuilder(1000.0)
    b2.add(Gain("g"))
    other = Gain("h")
    other.params[0] = type(other.params[0])("g.k", ParamSpec("float"), 1.0)  # same name
    b2.add(other)
    b2.fix_input(b2.block("g").input("u"), 1.0)
    b2.fix_input(other.input("u"), 1.0)
    with pytest.raises(ConfigError, match="declared by both 'g' and 'h'"):
        b2.build()
    b3 = DiagramBuilder(1000.0)
    b3.fix_input(b3.add(Gain("g")).input("u"), 0.0)
    with pytest.raises(ConfigError, match="no block reads parameter"):
        b3.build(initial={"nope": 1})


def test_the_builder_rejects_bad_wiring_naming_the_ports():
    b = DiagramBuilder(1000.0)
    c, g = b.add(Counter("c")), b.add(Gain("g"))
    with pytest.raises(ConfigError, match=r"no output 'm'.*its outputs: n"):
        c.output("m")
    with pytest.raises(ConfigError, match="expected an output then an input"):
        b.connect(g.input("u"), c.output("n"))
    b.connect(c.output("n"), g.input("u"))
    with pytest.raises(ConfigError, match="already has a source"):
        b.connect(c.output("n"), g.input("u"))
    with pytest.raises(ConfigError, match="two blocks named 'c'"):
        b.add(Counter("c"))
    with pytest.raises(ConfigError, match="runs every 1 ticks"):
        b.add(Gain("slow", divisor=4), "rate1")
    with pytest.raises(ConfigError, match="was not added"):
        b.connect(Counter("x").output("n"), g.input("u"))
    unconnected = DiagramBuilder(1000.0)
    unconnected.add(Gain("g"))
    with pytest.raises(ConfigError, match=r"input g\.u is not connected"):
        unconnected.build()


def test_an_algebraic_loop_is_refused_naming_its_blocks():
    b = DiagramBuilder(1000.0)
    g, h = b.add(Gain("g")), b.add(Gain("h"))
    b.connect(g.output("y"), h.input("u"))
    b.connect(h.output("y"), g.input("u"))
    with pytest.raises(ConfigError, match="algebraic loop among \\['g', 'h'\\]"):
        b.build()


class Unit(Block):
    def __init__(self) -> None:
        super().__init__("unit")
        self.declare_input("u", 1, "V", ("u",))


def test_units_and_sizes_must_match():
    b = DiagramBuilder(1000.0)
    c, u = b.add(Counter("c")), b.add(Unit())
    with pytest.raises(ConfigError, match="unit 'count' into 'V'"):
        b.connect(c.output("n"), u.input("u"))


def test_a_task_hold_reaches_every_block_that_holds_and_skipped_ticks_are_counted():
    class Holder(Counter):
        hold = False

    b = DiagramBuilder(1000.0)
    h = b.add(Holder("h"), "t")
    b.add(Counter("c"), "t")
    d = b.build()
    task = d.task("t")
    task.hold = True
    assert h.hold and task.hold
    for k in (0, 1, 5, 6):
        task.step(k, k * 1e-3)
    assert task.missed == 3


def test_port_declarations_are_checked():
    blk = Block("b")
    with pytest.raises(ConfigError, match="2 values but 1 signal names"):
        blk.declare_input("u", 2, "rad", ("a",))
    with pytest.raises(ConfigError, match="dtype"):
        blk.declare_input("u", 1, "rad", dtype="float32")
    blk.declare_input("u", 1, "rad")
    with pytest.raises(ConfigError, match="declared twice"):
        blk.declare_input("u", 1, "rad")
    with pytest.raises(ConfigError, match=r"without '\.'"):
        Block("a.b")
    assert np.array_equal(blk.inputs[0].zeros(), [0.0])


def test_tap_rates_follow_the_tapped_blocks_rates():
    b = DiagramBuilder(1000.0)
    c = b.add(Counter("c", 1, at_end=True), "fast")
    g = b.add(Gain("g", divisor=4), "slow")
    b.connect(c.output("n"), g.input("u"))
    b.export_tap(c.output("n"), "n")
    b.export_tap(g.output("y"), "y")
    d = b.build()
    assert d.tap_rates() == {"n": 1000.0, "y": 250.0}
    assert d.tapped("y") is d.value(g.output("y"))
