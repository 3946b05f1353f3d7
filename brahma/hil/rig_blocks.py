"""Blocks a rig file adds to the target's diagram, by kind (one line of TOML each):

    blocks = [{kind = "lowpass", input = "controller.measured_angle", tau_s = 0.02}]

Each entry names a `kind` of `KINDS`, the output port it reads (`block.port` of the target's
diagram, docs/architecture.md), an optional `name` (default: the kind) and the kind's options.
The block runs in the task of the block it reads, at its rate; every output is tapped as
`<name>.<port>` (logged, streamed to External Mode) and its parameters are tunable live.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from brahma.blocks.block import Block, PortSpec
from brahma.blocks.filters import LowPass
from brahma.errors import ConfigError


@dataclass(frozen=True)
class BlockKind:
    make: Callable[..., Block]  # make(name, source port, divisor, **options)
    options: Mapping[str, type]  # option -> its type
    doc: str


KINDS: dict[str, BlockKind] = {
    "lowpass": BlockKind(
        lambda name, src, divisor, **o: LowPass(name, src.signals, src.unit, divisor, **o),
        {"tau_s": float}, "first-order low-pass of the input, time constant tau_s (s)"),
}


@dataclass(frozen=True)
class BlockEntry:
    """A validated `blocks` entry of a rig file."""

    kind: str
    name: str
    input: str  # "block.port"
    options: dict[str, Any] = field(default_factory=dict)

    def make(self, src: PortSpec, divisor: int) -> Block:
        return KINDS[self.kind].make(self.name, src, divisor, **self.options)


def parse_blocks(entries: Any) -> tuple[BlockEntry, ...]:
    """The rig's `blocks` list, each entry checked against its kind."""
    if not isinstance(entries, list):
        raise ConfigError("blocks: expected a list of tables, e.g. "
                          "[{kind = \"lowpass\", input = \"controller.measured_angle\"}]")
    out: list[BlockEntry] = []
    for i, entry in enumerate(entries):
        where = f"blocks[{i}]"
        if not isinstance(entry, dict):
            raise ConfigError(f"{where}: expected a table, got {entry!r}")
        kind = entry.get("kind")
        if kind not in KINDS:
            raise ConfigError(f"{where}.kind: expected one of {sorted(KINDS)}, got {kind!r}")
        spec = KINDS[kind]
        unknown = set(entry) - {"kind", "name", "input", *spec.options}
        if unknown:
            raise ConfigError(f"{where}: unknown key(s) {sorted(unknown)}; a {kind} takes "
                              f"{sorted({'name', 'input', *spec.options})}")
        source = entry.get("input")
        if not isinstance(source, str) or source.count(".") != 1:
            raise ConfigError(f"{where}.input: expected 'block.port' (e.g. "
                              f"'controller.measured_angle'), got {source!r}")
        name = entry.get("name", kind)
        if not isinstance(name, str) or not name.isidentifier():
            raise ConfigError(f"{where}.name: expected an identifier, got {name!r}")
        options = {}
        for key, typ in spec.options.items():
            if key in entry:
                value = entry[key]
                if isinstance(value, bool) or not isinstance(value, (typ, int)):
                    raise ConfigError(f"{where}.{key}: expected a {typ.__name__}, got "
                                      f"{value!r}")
                options[key] = typ(value)
        if any(e.name == name for e in out):
            raise ConfigError(f"{where}.name: two blocks named {name!r}")
        out.append(BlockEntry(kind, name, source, options))
    return tuple(out)
