"""Rig files: the bundled rigs load, and bad ones get errors that name what was wrong."""

import copy
import tomllib

import pytest

from brahma.errors import ConfigError
from brahma.hil.rig import RIGS_DIR, bundled_rigs, load_rig, parse_rig


@pytest.fixture()
def hybrid() -> dict:
    with (RIGS_DIR / "hybrid.toml").open("rb") as fh:
        return tomllib.load(fh)


def test_bundled_rigs_load():
    assert set(bundled_rigs()) >= {"sil", "classical", "hybrid", "prototyping"}
    sil, classical, hybrid = load_rig("sil"), load_rig("classical"), load_rig("hybrid")
    assert sil.controller == "target" and classical.controller == "controller"
    assert hybrid.physical_joints() == ["IV_theta5"]
    assert len(hybrid.joint_names) == 12 and hybrid.controller_divisor == 4
    assert hybrid.controller_period == pytest.approx(0.004)
    proto = load_rig("prototyping")
    assert proto.physical_joints() == ["IV_theta3", "IV_theta4", "IV_theta5", "IV_theta6"]


def _error(data: dict, edit) -> str:
    data = copy.deepcopy(data)
    edit(data)
    with pytest.raises(ConfigError) as exc:
        parse_rig(data)
    return str(exc.value)


def test_channel_wired_twice(hybrid):
    msg = _error(hybrid, lambda d: d["actuators"].append({"joint": "IV_theta5",
                                                          "node": "device_IV_theta5"}))
    assert "IV_theta5" in msg and "wired twice" in msg


def test_unknown_node(hybrid):
    msg = _error(hybrid, lambda d: d["actuators"][0].update(node="device_nowhere"))
    assert "unknown node 'device_nowhere'" in msg
    msg = _error(hybrid, lambda d: d["controller"].update(node="ghost"))
    assert "controller.node" in msg and "ghost" in msg


def test_rates_not_integer_multiples_of_the_base_tick(hybrid):
    msg = _error(hybrid, lambda d: d["rates"].update(controller_hz=300))
    assert "rates.controller_hz" in msg and "integer" in msg


def test_other_errors(hybrid):
    assert "joint of this rig" in _error(
        hybrid, lambda d: d["actuators"][0].update(joint="I_theta5"))
    assert "role 'device'" in _error(hybrid, lambda d: d["actuators"][0].update(node="host"))
    assert "unknown key" in _error(hybrid, lambda d: d["rates"].update(plant_khz=1))
    assert "provide no actuator" in _error(hybrid, lambda d: d.pop("actuators"))
    assert "exactly one node with role 'target'" in _error(
        hybrid, lambda d: d["nodes"]["controller"].update(role="target"))
    assert "endpoint" in _error(
        hybrid, lambda d: d["nodes"]["host"].update(endpoint="udp/10.0.0.1:7447"))
    assert "fingers" in _error(hybrid, lambda d: d["plant"].update(fingers=["VI"]))
    assert "schema_version" in _error(hybrid, lambda d: d.update(schema_version=2))


def test_missing_rig(tmp_path):
    with pytest.raises(ConfigError, match="not a bundled rig"):
        load_rig(tmp_path / "nope.toml")


def test_the_safety_table_sets_the_monitors_limits(hybrid):
    assert load_rig("classical").safety == {"speed_max": 20.0}  # the rest: the defaults
    assert load_rig("hybrid").safety == {}  # no speed check for a device's bursty counts
    data = copy.deepcopy(hybrid)
    data["safety"] = {"margin_rad": 0, "speed_max_rad_s": 15, "tracking_periods": 10,
                      "frozen_volts": 1.5}
    assert parse_rig(data).safety == {"margin": 0.0, "speed_max": 15.0,
                                      "tracking_periods": 10, "frozen_volts": 1.5}
    for table, words in [({"enabled": False}, r"unknown key\(s\) \['enabled'\]"),
                         ({"speed_max_rad_s": 0}, "safety.speed_max_rad_s: expected a positive"),
                         ({"margin_rad": -0.1}, "safety.margin_rad: expected a number >= 0"),
                         ({"frozen_volts": True}, "safety.frozen_volts"),
                         ({"tracking_periods": 2.5}, "safety.tracking_periods: expected an "
                                                     "integer")]:
        data["safety"] = table
        with pytest.raises(ConfigError, match=words):
            parse_rig(data)
