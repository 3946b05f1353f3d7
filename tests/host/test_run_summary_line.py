"""The last line of `brahma run` names the run's 0 V holds: a run that completed through
watchdog trips does not just say 'completed'."""

import json
from pathlib import Path

from brahma.host.commands.run import holds_text


def _summary(events):
    return {"status": "completed", "link": {"remote": {"watchdog": {"events": events}}}}


def test_a_run_with_trips_says_how_many_and_where_the_first_was():
    text = holds_text(_summary([{"kind": "trip", "tick": 2501}, {"kind": "resume", "tick": 2505},
                                {"kind": "trip", "tick": 4123}]))
    assert text == (", with 2 watchdog trip(s): outputs held at 0 V until commands returned "
                    "(first at tick 2501)")


def test_a_run_without_trips_or_without_a_remote_controller_says_nothing_more():
    assert holds_text(_summary([{"kind": "resume", "tick": 3}])) == ""
    assert holds_text({"status": "completed"}) == ""
    assert holds_text({"status": "completed", "link": None}) == ""


def test_it_reads_the_summary_the_launcher_writes(tmp_path: Path):
    # the shape of summary.json's target entry, as written by a real run (2026-12-20)
    target = {"link": {"remote": {"watchdog": {"limit_ticks": 8, "policy": "stop", "events": [
        {"kind": "trip", "tick": 2501, "applied_tick": 2491, "command_tick": 2488,
         "late_ticks": 2}]}}}}
    (tmp_path / "s.json").write_text(json.dumps(target))
    assert "1 watchdog trip(s)" in holds_text(json.loads((tmp_path / "s.json").read_text()))
