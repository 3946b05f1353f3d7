"""The native timing probe's wrapper (bench/probe.py): it builds, runs and reports; behaviour
only, no timing figures are asserted (this machine is a noisy shared VM)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))

import probe

pytestmark = pytest.mark.skipif(probe.compiler() is None,  # $CC, cc, gcc via shutil.which
                                reason="no C compiler")


def test_compiles_once() -> None:
    built = probe.compile_probe()
    assert set(built) == {"probe_periodic", "probe_udp"}
    assert all(p.is_file() for p in built.values())
    assert probe.compile_probe() is built


def test_periodic() -> None:
    r = probe.run_periodic(1000, 0.3)
    assert r.kind == "periodic"
    assert len(r.samples_us) == r.attempts == 300
    assert (r.samples_us >= 0).all()
    assert 0 <= r.p50_us <= r.p99_us <= r.p999_us <= r.max_us
    assert r.max_us == pytest.approx(r.samples_us.max(), abs=1e-3)
    assert set(r.late) == set(probe.DEADLINES_MS)
    assert r.late[1.0] >= r.late[4.0] >= r.late[8.0] >= 0
    assert r.window_s > 0 and r.steal_pct >= 0 and r.load_avg >= 0


def test_periodic_in_background() -> None:
    job = probe.start_periodic(500, 0.2, deadlines_ms=(2.0,))
    r = job.result(timeout=10)
    assert job.result() is r
    assert len(r.samples_us) == 100 and set(r.late) == {2.0}


@pytest.mark.parametrize("closed", [False, True])
def test_pingpong(closed: bool) -> None:
    r = probe.run_pingpong(250, 0.3, closed=closed)
    assert r.kind == ("closed" if closed else "pingpong")
    assert r.lost >= 0 and r.lost <= r.attempts
    assert len(r.samples_us) == r.attempts - r.lost > 0
    assert (r.samples_us > 0).all()
    assert r.p50_us <= r.p99_us <= r.max_us
    if not closed:
        assert r.attempts == 75


@pytest.mark.parametrize(("rate", "seconds", "match"),
                         [(0, 1.0, "rate_hz"), (1000, -1.0, "seconds"), (1000, 0, "seconds")])
def test_bad_arguments(rate: float, seconds: float, match: str) -> None:
    for run in (probe.run_periodic, probe.run_pingpong):
        with pytest.raises(ValueError, match=match):
            run(rate, seconds)
    with pytest.raises(ValueError, match="fifo"):
        probe.run_periodic(1000, 0.1, fifo=0)


def test_native_rejects_bad_arguments() -> None:
    exe = str(probe.compile_probe()["probe_periodic"])
    job = probe.ProbeJob("periodic", 1000, [exe, "--rate", "0"], (1.0,))
    with pytest.raises(probe.ProbeError, match="--rate"):
        job.result(timeout=10)
