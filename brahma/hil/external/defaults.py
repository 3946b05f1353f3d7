"""External Mode's default port, without `brahma.hil.external.server`'s imports (NumPy, the link);
that module re-exports it, and `brahma ext` / `brahma dashboard` show it as --connect's default.
"""

from __future__ import annotations

DEFAULT_PORT = 7450
