"""The launcher's progress reports during `supervise`, with stand-in nodes (no processes).

A target closes its External Mode server before its process exits, so the last status request
of a run can go unanswered: that failure is the run's end, not an event. A failure while the
target goes on running is still reported."""

from __future__ import annotations

from typing import Any

import pytest

from brahma.hil.launcher import Launcher, LaunchOptions, plan_rig
from brahma.hil.rig import load_rig


class StandIn:
    """A node of the plan whose end the test decides (`ended`); stop() returns its code."""

    def __init__(self, spec: Any) -> None:
        self.spec = spec
        self.ended = False
        self.last_message: dict[str, Any] | None = None
        self.ended_cleanly = True

    @property
    def returncode(self) -> int | None:
        return 0 if self.ended else None

    def wait(self, timeout_s: float | None) -> int | None:
        return self.returncode

    def stop(self, grace_s: float | None = None) -> int:
        self.ended = True
        return 0


@pytest.fixture
def rig(tmp_path):
    plan = plan_rig(load_rig("classical"), tmp_path, LaunchOptions(token="t", headless=True))
    launcher = Launcher(plan, progress_every_s=0.01)
    launcher.nodes = {p.name: StandIn(p) for p in plan.processes}
    return launcher, launcher.nodes[plan.target.name]


def progress_events(outcome) -> list[str]:
    return [e for e in outcome.events if e.startswith("progress:")]


def test_an_unanswered_status_request_at_the_targets_end_is_not_an_event(rig):
    launcher, target = rig

    def progress(_launcher: Launcher) -> None:
        target.ended = True  # its server closed, then the process exited
        raise TimeoutError("no answer to GetStatus within 1.0 s")

    launcher.progress = progress
    outcome = launcher.supervise(deadline_s=30)
    assert outcome.reason == "target ended"
    assert progress_events(outcome) == []


def test_a_failure_the_target_outlives_is_reported_when_it_answers_again(rig):
    launcher, target = rig
    calls = []

    def progress(_launcher: Launcher) -> None:
        calls.append(1)
        if len(calls) == 1:
            raise TimeoutError("no answer to GetStatus within 1.0 s")
        if progress_events_so_far():  # reported: the target may end now
            target.ended = True

    def progress_events_so_far() -> list[str]:
        return [e for e in launcher.events if e.startswith("progress:")]

    launcher.progress = progress
    outcome = launcher.supervise(deadline_s=30)
    assert outcome.reason == "target ended"
    assert progress_events(outcome) == ["progress: TimeoutError: no answer to GetStatus "
                                        "within 1.0 s"]


def test_a_failure_the_target_outlives_is_reported_without_a_later_answer(rig):
    launcher, target = rig

    def progress(_launcher: Launcher) -> None:
        if any(e.startswith("progress:") for e in launcher.events):
            target.ended = True  # reported while it still ran
        raise TimeoutError("no answer to GetStatus within 1.0 s")

    launcher.progress = progress
    outcome = launcher.supervise(deadline_s=30)
    assert outcome.reason == "target ended"
    assert progress_events(outcome)  # the first one, at least (before the end)


def test_failures_are_reported_when_supervision_ends_before_the_target(rig):
    launcher, _ = rig
    calls = []

    def progress(_launcher: Launcher) -> None:
        calls.append(1)
        if len(calls) == 1:
            raise TimeoutError("no answer to GetStatus within 1.0 s")
        raise KeyboardInterrupt  # Ctrl-C, the target still running: the rig is stopped

    launcher.progress = progress
    outcome = launcher.supervise(deadline_s=30)
    assert outcome.interrupted
    assert progress_events(outcome) == ["progress: TimeoutError: no answer to GetStatus "
                                        "within 1.0 s"]
