"""Blocks and diagrams (docs/architecture.md): `Block` declares its ports, parameters, rate and
state; `DiagramBuilder` connects blocks and builds the executive's tasks. The plant, the servo,
the boards and the reference generator are blocks here."""
