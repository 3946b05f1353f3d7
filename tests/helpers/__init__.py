"""Code shared by more than one test folder (importable as `helpers`: see tests/conftest.py)."""

import os
from pathlib import Path

TESTS_DIR = Path(__file__).resolve().parents[1]


def helpers_env(**extra: str) -> dict[str, str]:
    """The environment for a child process that runs a `helpers` module (`python -m helpers.X`):
    this process's, with the tests folder first on PYTHONPATH."""
    path = os.pathsep.join(p for p in (str(TESTS_DIR), os.environ.get("PYTHONPATH", "")) if p)
    return dict(os.environ, PYTHONPATH=path, **extra)


def wait_until(condition, timeout_s: float, period_s: float = 0.005) -> bool:
    """Poll `condition()` until it holds (True) or `timeout_s` passes (False)."""
    import time

    t_end = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > t_end:
            return False
        time.sleep(period_s)
    return True
