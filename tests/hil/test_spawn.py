"""The one child-process implementation (`brahma.hil.spawn`) that the launcher's nodes, the
processes waited for at their start and the tests' device nodes use: READY, stdout and stderr
kept, the stop in steps."""

from __future__ import annotations

import signal
import sys
import time

import pytest

from brahma.hil.spawn import ChildProcess, LaunchError, ReadyProcess


def python(code: str) -> list[str]:
    return [sys.executable, "-c", code]


def test_stdout_stderr_and_ready_are_kept(tmp_path):
    code = ("import json, sys, time\n"
            "print('hello', flush=True); print('early', file=sys.stderr, flush=True)\n"
            "print(json.dumps({'ready': True, 'n': 1}), flush=True)\n"
            "time.sleep(0.3); print('late', file=sys.stderr, flush=True)\n"
            "print(json.dumps({'done': 2}), flush=True)")
    p = ChildProcess(python(code), "demo", out_path=tmp_path / "d.out",
                     err_path=tmp_path / "d.err")
    assert p.wait_ready(time.monotonic() + 30) == {"ready": True, "n": 1}
    assert p.stderr() == "early\n"  # read at offsets: the child's next write lands after it
    assert p.wait(30) == 0
    assert p.output().splitlines() == ["hello", '{"ready": true, "n": 1}', '{"done": 2}']
    assert p.last_message == {"done": 2} and p.stop() == 0
    assert p.stderr() == "early\nlate\n" == (tmp_path / "d.err").read_text()
    assert (tmp_path / "d.out").read_text() == p.output()


@pytest.mark.parametrize(("code", "words"), [
    ("import json; print(json.dumps({'ready': False, 'error': 'no target'}))", "no target"),
    ("import sys; print('boom', file=sys.stderr); sys.exit(3)", "exited before READY; exit "
     "code 3; stderr tail:\nboom"),
    ("import time; time.sleep(30)", "did not report READY in time"),
])
def test_a_process_that_does_not_come_up_is_named(code, words):
    with pytest.raises(LaunchError) as e:
        ReadyProcess(python(code), ready_timeout_s=1.0, name="demo")
    assert str(e.value).startswith("node 'demo' (process, pid ") and words in str(e.value)


def test_the_stop_goes_in_steps_to_sigkill():
    code = ("import signal, time\n"
            "for s in (signal.SIGINT, signal.SIGTERM): signal.signal(s, signal.SIG_IGN)\n"
            "print('up', flush=True); time.sleep(30)")
    p = ChildProcess(python(code), "stubborn")
    while not p.lines:
        time.sleep(0.01)
    assert p.stop(grace_s=0.2) == -signal.SIGKILL
    assert p.sent_signals == [signal.SIGINT, signal.SIGTERM, signal.SIGKILL]
    assert p.ended_cleanly  # ended by the signals sent to it
    assert ChildProcess(python("import time; time.sleep(30)"), "x",
                        stop_signals=()).stop() == -signal.SIGKILL  # none: SIGKILL at once
