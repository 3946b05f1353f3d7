"""Task trace: the Chrome/Perfetto trace-event structure, ordering, overruns, bounded memory."""

from __future__ import annotations

import itertools
import json
import math
import time
from collections import defaultdict

import pytest

from brahma.rt import (
    Executive,
    ExecutiveConfig,
    FunctionTask,
    OverrunPolicy,
    RtSettings,
    TaskTrace,
)

PHASES = {"X", "i", "M"}


def check_trace_events(doc: dict) -> list[dict]:
    """Validate the trace-event JSON object format; return the events."""
    assert isinstance(doc, dict) and isinstance(doc.get("traceEvents"), list)
    events = doc["traceEvents"]
    for e in events:
        assert isinstance(e.get("name"), str) and e["name"], e
        assert e.get("ph") in PHASES, e
        assert isinstance(e.get("pid"), int) and isinstance(e.get("tid"), int), e
        assert isinstance(e.get("ts"), int | float) and math.isfinite(e["ts"]), e
        assert e["ts"] >= 0, e
        if e["ph"] == "X":
            assert isinstance(e.get("dur"), int | float) and e["dur"] >= 0, e
            assert isinstance(e["args"]["tick"], int), e
        elif e["ph"] == "i":
            assert e.get("s") in {"t", "p", "g"}, e
        else:
            assert e["name"] in {"process_name", "thread_name", "thread_sort_index"}, e
            assert isinstance(e.get("args"), dict), e
    tracks: dict[tuple[int, int], list[dict]] = defaultdict(list)
    for e in events:
        if e["ph"] != "M":
            tracks[(e["pid"], e["tid"])].append(e)
    for evs in tracks.values():
        ts = [e["ts"] for e in evs]
        assert ts == sorted(ts), "ts not monotonic on a track"
        xs = [e for e in evs if e["ph"] == "X"]
        for a, b in itertools.pairwise(xs):
            assert a["ts"] + a["dur"] <= b["ts"] + 1e-6, ("overlapping X events", a, b)
    return events


@pytest.mark.parametrize("mode", ["synchronous", "multitask"])
def test_trace_structure_of_a_run(mode, tmp_path):
    ex = Executive(ExecutiveConfig(base_rate_hz=200, mode=mode, rt=RtSettings.none(),
                                   overrun=OverrunPolicy("catch_up"), trace_capacity=1000))
    ex.add_task(FunctionTask("plant", lambda k, t: sum(range(200))))
    ex.add_task(FunctionTask("late", lambda k, t: time.sleep(0.03) if k == 8 else None),
                divisor=4)
    r = ex.run(ticks=40)
    path = r.trace.write_json(tmp_path / "trace.json")
    doc = json.loads(path.read_text())
    events = check_trace_events(doc)
    meta = {(e["name"], e["tid"]): e["args"] for e in events if e["ph"] == "M"}
    assert meta[("process_name", 0)]["name"].endswith(f"({mode})")
    names = {tid: a["name"] for (n, tid), a in meta.items() if n == "thread_name"}
    assert sorted(names.values()) == ["late", "plant"]
    xs = [e for e in events if e["ph"] == "X"]
    by_task = defaultdict(list)
    for e in xs:
        assert names[e["tid"]] == e["name"]  # each task on its own track
        by_task[e["name"]].append(e["args"]["tick"])
    assert by_task["plant"] == list(range(40)) and by_task["late"] == list(range(0, 40, 4))
    late = next(e for e in xs if e["name"] == "late" and e["args"]["tick"] == 8)
    assert late["dur"] >= 30_000  # the 30 ms sleep, in µs
    overruns = [e for e in events if e["ph"] == "i" and e["name"] == "overrun"]
    assert len(overruns) == sum(t.overruns for t in r.tasks.values())
    assert any(names[e["tid"]] == "late" and e["args"]["tick"] == 8 for e in overruns)
    assert doc["otherData"]["dropped_steps"] == {"plant": 0, "late": 0}


def test_trace_is_bounded():
    ex = Executive(ExecutiveConfig(realtime=False, rt=RtSettings.none(), trace_capacity=5))
    ex.add_task(FunctionTask("a", lambda k, t: None))
    ex.add_task(FunctionTask("b", lambda k, t: None), divisor=2)
    r = ex.run(ticks=50)
    doc = r.trace.to_dict()
    events = check_trace_events(doc)
    ticks = defaultdict(list)
    for e in events:
        if e["ph"] == "X":
            ticks[e["name"]].append(e["args"]["tick"])
    assert ticks == {"a": [45, 46, 47, 48, 49], "b": [40, 42, 44, 46, 48]}
    assert doc["otherData"]["dropped_steps"] == {"a": 45, "b": 20}
    assert doc["otherData"]["capacity_per_task"] == 5


def test_trace_record_units():
    tr = TaskTrace(["t"], capacity=4)
    tr.origin_ns = 1_000_000
    tr.record(0, 3, start_ns=1_002_000, end_ns=1_002_500, missed_deadline_ns=1_002_250)
    x, i = [e for e in tr.events() if e["ph"] != "M"]
    assert (x["ph"], x["ts"], x["dur"], x["args"]["tick"]) == ("X", 2.0, 0.5, 3)
    assert (i["ph"], i["ts"], i["args"]["late_us"]) == ("i", 2.25, 0.25)
    with pytest.raises(ValueError, match="capacity"):
        TaskTrace(["t"], capacity=0)
