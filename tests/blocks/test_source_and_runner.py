"""A source block outputs f(t) at its ticks; `run_diagram` runs a diagram on the executive with
its board set's lifecycle (up before the first tick, safe state at every end, shut down after),
and reports a block's fault without raising."""

from __future__ import annotations

import numpy as np
import pytest

from brahma.blocks.block import Block, Context
from brahma.blocks.diagram import DiagramBuilder
from brahma.blocks.runner import run_diagram
from brahma.blocks.source import SourceBlock
from brahma.rt import ExecutiveConfig, RunStatus


class Boards:
    """A board set's lifecycle, recorded."""

    n_joints = 1

    def __init__(self) -> None:
        self.calls: list[str] = []

    def bring_up(self) -> None:
        self.calls.append("up")

    def safe_state(self, reason: str | None = None) -> None:
        self.calls.append(f"safe:{reason}")

    def shut_down(self) -> None:
        self.calls.append("down")


class Fails(Block):
    def __init__(self) -> None:
        super().__init__("fails", 4)
        self.declare_input("u", 1, "rad")

    def step(self, ctx: Context, state: None) -> None:
        if ctx.tick == 8:
            raise RuntimeError("boom")


def _diagram(fail: bool):
    b = DiagramBuilder(1000.0)
    src = b.add(SourceBlock("src", ("a", "b"), "rad", 4, lambda t: np.sin(t) * 2.0), "slow")
    b.export_tap(src.output("y"), "y")
    if fail:
        sink = b.add(Fails(), "slow")
        b.fix_input(sink.input("u"), 0.0)
    return b.build()


def test_the_source_outputs_its_function_of_time_at_its_ticks():
    d = _diagram(False)
    boards = Boards()
    result = run_diagram(d, ExecutiveConfig(base_rate_hz=1000.0, realtime=False), 20,
                         boards=boards)
    assert result.status is RunStatus.COMPLETED
    r = d.taps["y"].read_since(0)
    assert r.ticks.tolist() == [0, 4, 8, 12, 16]
    np.testing.assert_array_equal(r.values, np.repeat(np.sin(r.times)[:, None] * 2.0, 2, 1))
    assert boards.calls == ["up", "safe:None", "down"]


def test_a_fault_is_reported_and_the_boards_go_to_their_safe_state():
    boards = Boards()
    result = run_diagram(_diagram(True), ExecutiveConfig(base_rate_hz=1000.0, realtime=False),
                         20, boards=boards)
    assert result.status is RunStatus.FAULT and "boom" in result.fault.message
    assert boards.calls == ["up", "safe:run ended with status fault", "down"]


def test_the_executive_runs_at_the_diagrams_rate():
    with pytest.raises(ValueError, match="500"):
        run_diagram(_diagram(False), ExecutiveConfig(base_rate_hz=500.0, realtime=False), 4)
