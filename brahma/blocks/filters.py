"""Signal filters as blocks: the worked example of docs/architecture.md."""

from __future__ import annotations

import numpy as np

from brahma.blocks.block import Block, Context
from brahma.rt.params import ParamSpec


class LowPass(Block):
    """First-order low-pass, y' = (u - y) / tau, discretized exactly for a held input:
    y[k+1] = y[k] + (1 - exp(-Ts / tau)) (u[k] - y[k]). The time constant is a parameter
    (`<name>.tau_s`), tunable live; the first sample starts the filter at its input."""

    def __init__(self, name: str, signals: tuple[str, ...], unit: str, divisor: int,
                 tau_s: float = 0.02) -> None:
        super().__init__(name, divisor)
        self.declare_input("u", len(signals), unit, signals)
        self.declare_output("y", len(signals), unit, signals, doc=f"low-passed {unit}")
        self.tau = self.declare_param(f"{name}.tau_s", ParamSpec(
            "float", range=(1e-4, 1e3), unit="s", doc="low-pass time constant"), tau_s)

    def create_state(self) -> dict[str, np.ndarray | bool]:
        return {"y": np.zeros(self.inputs[0].size), "first": True}

    def step(self, ctx: Context, state: dict) -> None:
        (u,), (y,) = ctx.u, ctx.y
        if state["first"]:
            state["y"][:] = u
            state["first"] = False
        else:
            state["y"] += (1.0 - np.exp(-ctx.dt / ctx.params[self.tau])) * (u - state["y"])
        y[:] = state["y"]
