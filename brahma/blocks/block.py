"""A block: a system with declared ports, parameters, rate and state (Drake's `LeafSystem`,
python-control's `NonlinearIOSystem`), stepped by the diagram it is part of.

A block declares, in its constructor,
    inputs and outputs   size, unit, signal names (`declare_input`, `declare_output`);
    parameters           the parameter-server entries it reads, each owned by this block only;
    rate                 `divisor`: it runs every `divisor`-th base tick;
and implements `create_state()` (its per-run state; model and data stay apart) and
`step(ctx, state)`: read `ctx.u[i]`, write `ctx.y[i]` in place, read `ctx.params`.

An output declared `at_end=True` is the block's value at the end of its step (a state after
the update, e.g. the plant's shaft angles after integrating): another task reading it sees it
stamped with the next tick, and within a task it acts as a unit delay (no ordering edge).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from brahma.errors import ConfigError
from brahma.rt.params import ParamSpec

if TYPE_CHECKING:
    from brahma.rt.params import ParamSnapshot

DTYPES = ("float64", "int64")


@dataclass(frozen=True)
class PortSpec:
    """One input or output: `size` values of `dtype` in `unit`, named by `signals`."""

    name: str
    size: int
    unit: str
    signals: tuple[str, ...]
    dtype: str = "float64"
    doc: str = ""
    at_end: bool = False

    def __post_init__(self) -> None:
        if not self.name or not isinstance(self.size, int) or self.size < 1:
            raise ConfigError(f"port {self.name!r}: needs a name and a size >= 1, got "
                              f"{self.size!r}")
        if len(self.signals) != self.size:
            raise ConfigError(f"port {self.name!r}: {self.size} values but {len(self.signals)} "
                              "signal names")
        if self.dtype not in DTYPES:
            raise ConfigError(f"port {self.name!r}: dtype must be one of {DTYPES}, got "
                              f"{self.dtype!r}")

    def zeros(self) -> np.ndarray:
        return np.zeros(self.size, dtype=self.dtype)


@dataclass(frozen=True)
class ParamDecl:
    """A parameter-server entry a block reads: its name, spec and initial value."""

    name: str
    spec: ParamSpec
    initial: Any


@dataclass(frozen=True)
class PortRef:
    """A block's port, as the builder connects it: `block.input("counts")`."""

    block: Block
    kind: str  # "input" | "output"
    index: int

    @property
    def spec(self) -> PortSpec:
        ports = self.block.inputs if self.kind == "input" else self.block.outputs
        return ports[self.index]

    def __str__(self) -> str:
        return f"{self.block.name}.{self.spec.name}"


class Context:
    """What a block's step sees: its input and output buffers, the tick's parameters, the time.
    Made once per block by the diagram; the task updates tick, t and params before each step."""

    __slots__ = ("dt", "params", "t", "tick", "u", "y")

    def __init__(self, u: list[np.ndarray], y: list[np.ndarray], dt: float) -> None:
        self.u, self.y, self.dt = u, y, dt
        self.tick = -1
        self.t = 0.0
        self.params: ParamSnapshot | None = None


def _signals(name: str, size: int, signals: tuple[str, ...] | list[str] | None
             ) -> tuple[str, ...]:
    if signals is None:
        return tuple(f"{name}[{i}]" for i in range(size))
    return tuple(signals)


class Block:
    """Base of every block (module docstring). Subclasses declare ports in `__init__` and
    implement `step`; `create_state` defaults to no state."""

    def __init__(self, name: str, divisor: int = 1) -> None:
        if not name or "." in name:
            raise ConfigError(f"block name {name!r}: expected a non-empty name without '.'")
        if not isinstance(divisor, int) or divisor < 1:
            raise ConfigError(f"block {name!r}: divisor must be an int >= 1, got {divisor!r}")
        self.name = name
        self.divisor = divisor
        self.inputs: list[PortSpec] = []
        self.outputs: list[PortSpec] = []
        self.params: list[ParamDecl] = []

    # ---- declarations (constructor)
    def declare_input(self, name: str, size: int, unit: str,
                      signals: tuple[str, ...] | list[str] | None = None, *,
                      dtype: str = "float64", doc: str = "") -> int:
        """An input port; returns its index in `ctx.u`."""
        return self._declare(self.inputs, PortSpec(name, size, unit, _signals(name, size, signals),
                                                   dtype, doc))

    def declare_output(self, name: str, size: int, unit: str,
                       signals: tuple[str, ...] | list[str] | None = None, *,
                       dtype: str = "float64", doc: str = "", at_end: bool = False) -> int:
        """An output port; returns its index in `ctx.y`."""
        return self._declare(self.outputs, PortSpec(name, size, unit,
                                                    _signals(name, size, signals), dtype, doc,
                                                    at_end))

    def declare_param(self, name: str, spec: ParamSpec, initial: Any) -> str:
        """A parameter this block reads (by its server name, e.g. "K"); returns the name."""
        if any(p.name == name for p in self.params):
            raise ConfigError(f"block {self.name!r}: parameter {name!r} declared twice")
        self.params.append(ParamDecl(name, spec, initial))
        return name

    def _declare(self, ports: list[PortSpec], spec: PortSpec) -> int:
        if any(p.name == spec.name for p in ports):
            raise ConfigError(f"block {self.name!r}: port {spec.name!r} declared twice")
        ports.append(spec)
        return len(ports) - 1

    # ---- ports by name (the builder's connect)
    def input(self, name: str) -> PortRef:
        return PortRef(self, "input", self._index(self.inputs, name, "input"))

    def output(self, name: str) -> PortRef:
        return PortRef(self, "output", self._index(self.outputs, name, "output"))

    def _index(self, ports: list[PortSpec], name: str, kind: str) -> int:
        for i, p in enumerate(ports):
            if p.name == name:
                return i
        raise ConfigError(f"block {self.name!r} has no {kind} {name!r} (its {kind}s: "
                          f"{', '.join(p.name for p in ports) or 'none'})")

    # ---- behaviour
    def create_state(self) -> Any:
        """The block's per-run state (None: stateless)."""
        return None

    def step(self, ctx: Context, state: Any) -> None:
        raise NotImplementedError(f"block {self.name!r} ({type(self).__name__}) has no step")
