"""A demo target in its own process, shared by the host tests; `fresh` puts it back in a known
state (reset, default parameters, running) before a test."""

import time

import numpy as np
import pytest
from helpers.demo_target import DemoTargetProcess, default_gain, motor_model

from brahma.host.client import ExternalModeClient

TOKEN = "host-test-token"
DEFAULTS = {"mode": "p", "kp": 0.85, "ref_shape": "sine", "ref_amplitude": 5.0,
            "ref_period_s": 2.0, "K": default_gain(motor_model())}


@pytest.fixture(scope="session")
def target():
    with DemoTargetProcess(TOKEN, "--autostart") as t:
        yield t


@pytest.fixture(scope="session")
def admin(target):
    c = ExternalModeClient.connect(target.endpoint, token=TOKEN)
    yield c
    c.close()


@pytest.fixture
def fresh(admin):
    """The target reset, with the default parameters, running from tick 0."""
    admin.reset()
    admin.set_many(DEFAULTS)  # queued: the run is stopped
    admin.start()
    deadline = time.monotonic() + 10.0
    while admin.status().tick < 1:  # tick 0's boundary applied the queued values
        assert time.monotonic() < deadline, "the demo target did not start ticking"
        time.sleep(0.005)
    return admin


def collect(stream, until, timeout_s=10.0, prior=None):
    """Samples per signal {name: (ticks, values)} from stream frames, after those in `prior`
    (an earlier result), until `until(samples)` holds; fails after `timeout_s`."""
    got = {n: [kv] for n, kv in (prior or {}).items()}
    deadline = time.monotonic() + timeout_s
    while True:
        samples = {n: tuple(np.concatenate(x) for x in zip(*parts, strict=True))
                   for n, parts in got.items()}
        if samples and until(samples):
            return samples
        left = deadline - time.monotonic()
        assert left > 0, f"stream condition not met in {timeout_s} s; got {list(samples)}"
        frame = stream.get(left)
        assert frame is not None, "the stream ended"
        for b in frame.blocks:
            got.setdefault(b.name, []).append((b.ticks, b.values))


@pytest.fixture
def collect_stream():
    return collect


@pytest.fixture
def defaults():
    return dict(DEFAULTS)
