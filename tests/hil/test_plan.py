"""The typed plans of a rig's processes (`brahma.hil.plan`): JSON round trips, files only their
owner reads, bad, unknown or missing fields refused naming the field, and the command-line
parsers' defaults are the plans' (one source)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import stat
from pathlib import Path

import pytest

from brahma.hil import defaults
from brahma.hil.plan import (
    ChannelPlan,
    ControllerPlan,
    DevicePlan,
    LaunchOptions,
    PlanError,
    TargetPlan,
)
from brahma.hil.scenario import Scenario
from brahma.host.commands import controller as controller_command
from brahma.host.commands import device as device_command
from brahma.host.commands import run as run_command

PLANS = (
    TargetPlan(rig="classical", listen="tcp/127.0.0.1:7447", token="-s3cret", duration_s=2,
               log=Path("target.mcap"), realtime=False, max_lag_s=0),
    ControllerPlan(connect=("tcp/127.0.0.1:7447",), log=Path("c.mcap"), inject="drop=0.1"),
    DevicePlan(node_id=16, connect=["tcp/127.0.0.1:7447"], mode="lockstep",
               channels=[ChannelPlan(0, seed=0, joint="theta3"),
                         {"channel": 3, "seed": 3, "joint": "theta6", "substep_s": 5e-5}]),
)


def _json(base, **change):
    data = json.loads(base.to_json()) | change
    return json.dumps({k: v for k, v in data.items() if v is not ...})


@pytest.mark.parametrize("plan", PLANS, ids=lambda p: p.KIND)
def test_a_plan_survives_its_json_and_its_file(plan, tmp_path):
    assert type(plan).from_json(plan.to_json()) == plan
    path = tmp_path / "p.plan.json"
    path.write_text("old")
    path.chmod(0o644)  # a file that was there: its mode is set too
    plan.write(path)
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    assert type(plan).read(path) == plan


def test_construction_normalizes_the_values():
    device = PLANS[2]
    assert device.connect == ("tcp/127.0.0.1:7447",) and isinstance(device.channels, tuple)
    assert device.channels[1] == ChannelPlan(3, seed=3, joint="theta6", substep_s=5e-5)
    assert PLANS[0].duration_s == 2.0 and isinstance(PLANS[0].duration_s, float)
    assert PLANS[1].log == Path("c.mcap")


@pytest.mark.parametrize(("change", "words"), [
    ({"no_such": 1}, "field 'no_such': unknown field (fields: node_id, listen"),
    ({"node_id": ...}, "field 'node_id': missing"),
    ({"node_id": 1.5}, "field 'node_id': expected an integer, got 1.5"),
    ({"node_id": True}, "field 'node_id': expected an integer, got True"),
    ({"rt": "yes"}, "field 'rt': expected true or false, got 'yes'"),
    ({"period_s": "1ms"}, "field 'period_s': expected a finite number, got '1ms'"),
    ({"hand": 3}, "field 'hand': expected a file path (a string) or null, got 3"),
    ({"connect": "tcp/127.0.0.1:1"}, "field 'connect': expected a list of a string"),
    ({"channels": [{"seed": "x"}]}, "field 'channels[0].seed': expected an integer, got 'x'"),
    ({"channels": [{"sed": 1}]}, "field 'channels[0].sed': unknown field"),
    ({"channels": []}, "field 'channels': expected at least one channel"),
    ({"mode": "fast"}, "field 'mode': expected one of ('free', 'lockstep'), got 'fast'"),
    ({"fifo_priority": 0}, "field 'fifo_priority': expected a SCHED_FIFO priority 1..99"),
    ({"listen": [], "connect": []}, "field 'listen': expected at least one endpoint"),
    ({"plan": "controller"}, "field 'plan': expected 'device', got 'controller'"),
    ({"version": 2}, "field 'version': expected 1, got 2"),
])
def test_a_bad_plan_file_is_refused_naming_the_field(change, words):
    with pytest.raises(PlanError) as e:
        DevicePlan.from_json(_json(PLANS[2], **change), "dev.plan.json")
    assert str(e.value).startswith("device plan dev.plan.json: ") and words in str(e.value)


def test_value_checks_of_the_target_and_the_controller_plans(tmp_path):
    with pytest.raises(PlanError, match="field 'duration_s': expected a duration when "
                                        "realtime is false"):
        TargetPlan(rig="sil", listen="tcp/127.0.0.1:1", token="t", realtime=False)
    for field, value in (("token", ""), ("stale_after", 0), ("max_lag_s", -1.0),
                         ("device_mode", "x"), ("link_priority", 100)):
        with pytest.raises(PlanError, match=f"field '{field}'"):
            TargetPlan.from_json(_json(PLANS[0], **{field: value}))
    with pytest.raises(PlanError, match="field 'idle_timeout_s'"):
        ControllerPlan(connect=("x",), idle_timeout_s=-1.0)
    for text in ("not json", "[1]"):
        with pytest.raises(PlanError, match="controller plan f"):
            ControllerPlan.from_json(text, "f")
    with pytest.raises(PlanError, match="cannot read it"):
        ControllerPlan.read(tmp_path / "none.json")


def _defaults(register) -> dict:
    """Each option's dest -> its default, of the one command `register` adds."""
    sub = argparse.ArgumentParser().add_subparsers()
    register(sub)
    (command,) = sub.choices.values()
    return {a.dest: command.get_default(a.dest) for a in command._actions}


def test_the_parsers_defaults_are_the_plans():
    """One source: every option of `brahma controller`, `brahma device` and `brahma run` that
    is a plan field has that field's default."""
    for register, cls in ((controller_command.register, ControllerPlan),
                          (device_command.register, DevicePlan)):
        found = _defaults(register)
        names = [n for n, f in cls.__dataclass_fields__.items()
                 if n in found and f.default is not dataclasses.MISSING]
        assert len(names) >= 10, cls
        for name in names:
            if name not in ("listen", "connect", "link_senders"):  # repeatable: [] -> ()
                assert found[name] == getattr(cls, name), (cls.KIND, name)
    found = _defaults(run_command.register)
    assert found["duration"] == LaunchOptions.duration_s
    assert found["max_lag_ms"] == TargetPlan.max_lag_s * 1e3
    for name in ("device_mode", "sync_wait_s", "ready_timeout_s", "stale_after"):
        assert found[name] == getattr(LaunchOptions, name) == getattr(TargetPlan, name), name


def test_the_shared_defaults_are_declared_once():
    assert Scenario().base_rate_hz == defaults.BASE_RATE_HZ
    assert Scenario().controller_divisor == defaults.CONTROLLER_DIVISOR
    assert Scenario().controller_period_s == defaults.CONTROLLER_PERIOD_S == 0.004
    assert DevicePlan.period_s == defaults.BASE_PERIOD_S
    assert TargetPlan.max_lag_s == LaunchOptions.max_lag_s == defaults.MAX_LAG_S
    assert (TargetPlan.ready_timeout_s == ControllerPlan.ready_timeout_s
            == LaunchOptions.ready_timeout_s == defaults.READY_TIMEOUT_S)
