"""The environment variable the External Mode client takes its token from, without
`brahma.host.client`'s imports (NumPy, SciPy, Zenoh); that module re-exports it, and the `brahma`
parsers name it in their --token help."""

from __future__ import annotations

TOKEN_ENV = "BRAHMA_TOKEN"
