"""Running a built diagram on the executive, for a number of base ticks, with the lifecycle of
its board set (as `brahma.hil.target.Target` runs the target's): the boards are brought up
before the first tick (counters zeroed at the shafts' angles then), driven to their safe state
(0 V) at every end by the executive's safe-state hook, and shut down after the run.

    result = run_diagram(diagram, ExecutiveConfig(base_rate_hz=1000.0, realtime=False),
                         ticks=4000, boards=boards)
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from brahma.blocks.boards import BoardSet
from brahma.blocks.diagram import Diagram
from brahma.rt import Executive, ExecutiveConfig, RunResult, RunStatus


def run_diagram(diagram: Diagram, config: ExecutiveConfig, ticks: int, *,
                boards: BoardSet | None = None,
                hooks: Sequence[Callable[[int], None]] = ()) -> RunResult:
    """Run `diagram` for `ticks` base ticks (module docstring); `hooks` run at every tick
    boundary after the parameter server's (e.g. a device read, a probe). Never raises for a
    fault in a block: see `RunResult.status` and `.fault`."""
    if config.base_rate_hz != diagram.base_rate_hz:
        raise ValueError(f"the executive runs at {config.base_rate_hz} Hz, the diagram at "
                         f"{diagram.base_rate_hz} Hz")
    ex = Executive(config, params=diagram.params)
    diagram.install(ex)
    for hook in hooks:
        ex.add_boundary_hook(hook)
    if boards is not None:
        ex.add_safe_state(lambda status: boards.safe_state(
            None if status in (RunStatus.COMPLETED, RunStatus.STOPPED)
            else f"run ended with status {status.value}"))
        boards.bring_up()
    try:
        return ex.run(ticks=ticks)
    finally:
        if boards is not None:
            boards.shut_down()
