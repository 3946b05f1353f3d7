"""Code shared by more than one test folder (importable as `helpers`: see tests/conftest.py)."""

import os
from pathlib import Path

TESTS_DIR = Path(__file__).resolve().parents[1]


def helpers_env(**extra: str) -> dict[str, str]:
    """The environment for a child process that runs a `helpers` module (`python -m helpers.X`):
    this process's, with the tests folder first on PYTHONPATH."""
    path = os.pathsep.join(p for p in (str(TESTS_DIR), os.environ.get("PYTHONPATH", "")) if p)
    return dict(os.environ, PYTHONPATH=path, **extra)
