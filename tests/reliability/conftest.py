"""Shared by the reliability tests: `record` (a case's measured result for docs/reliability.md,
written by bench/reliability_table.py) and `repeats` (how often the long cases run).

Environment (set by bench/reliability_table.py; unset in CI):
    BRAHMA_RELIABILITY_RECORD  a JSON-lines file: each `record(...)` call appends one row, and
                               each test's outcome is appended as {"outcome": ...}
    BRAHMA_RELIABILITY_FULL    "1": the bench variant (e.g. 100 kills instead of 5)
"""

import json
import os

import pytest
from reliability_rig import EXT_TOKEN

RECORD_ENV = "BRAHMA_RELIABILITY_RECORD"
FULL_ENV = "BRAHMA_RELIABILITY_FULL"


def _append(row):
    path = os.environ.get(RECORD_ENV)
    if path:
        with open(path, "a") as f:
            f.write(json.dumps(row, default=str) + "\n")


@pytest.fixture
def record(request):
    """record(group, case, expected, detection, data_lost, state, n=1, **extra): one row of the
    reliability table, tagged with the test that measured it."""

    def write(group, case, *, expected, detection, data_lost, state, n=1, **extra):
        _append({"test": request.node.nodeid, "group": group, "case": case,
                 "expected": expected, "detection": detection, "data_lost": data_lost,
                 "state": state, "n": n, **extra})

    return write


@pytest.fixture
def repeats():
    """repeats(ci, full): `full` when the bench asks for the long variant, else `ci`."""
    return lambda ci, full: full if os.environ.get(FULL_ENV) == "1" else ci


def pytest_runtest_logreport(report):
    if report.when == "call" or (report.when == "setup" and report.outcome != "passed"):
        xfail = hasattr(report, "wasxfail")
        _append({"test": report.nodeid, "outcome": "xfail" if xfail else report.outcome,
                 "duration_s": round(report.duration, 2),
                 "reason": report.wasxfail if xfail else ""})



@pytest.fixture(scope="module")
def ext_target():
    """`brahma target --ext` (fingers III, no RT settings) in its own process for one test
    module (not the session: its 1 kHz loop would load the machine for every later test); its
    stderr is kept (`.stderr()`), for the logged rejections."""
    from helpers.target_process import TargetProcess

    with TargetProcess(EXT_TOKEN, "--no-rt", "--duration", "600", "--fingers", "III",
                       "--status-every", "0") as proc:
        yield proc


@pytest.fixture(scope="module")
def ext_client(ext_target):
    """An admin client (with the token) of `ext_target`, once the run is past tick 700 (after
    the Eq. 4.17 step at 0.5 s)."""
    import time

    from brahma.host.client import ExternalModeClient

    c = ExternalModeClient.connect(ext_target.endpoint, token=EXT_TOKEN, timeout_s=10.0)
    deadline = time.monotonic() + 30.0
    while c.status().tick < 700:
        assert time.monotonic() < deadline, "the target does not tick"
        time.sleep(0.05)
    yield c
    c.close()
