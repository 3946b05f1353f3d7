"""The parameter file loads, follows its documented rules, and bad files get clear errors."""

import copy
import re
import tomllib

import numpy as np
import pytest

from brahma.errors import ConfigError
from brahma.model.params import DEFAULT_PARAMS, FINGERS, LINKS, load_hand, parse_hand


@pytest.fixture(scope="module")
def raw() -> dict:
    with DEFAULT_PARAMS.open("rb") as fh:
        return tomllib.load(fh)


def test_bundled_hand_loads_with_20_joints():
    hand = load_hand()
    assert len(hand.joint_names) == 20
    assert hand.joint_names[13] == "IV_theta4"
    assert hand.actuator.encoder.counts_per_motor_turn == 2000
    assert hand.actuator.gearhead.ratio == 19.0
    for f in hand.fingers.values():
        assert all(link.mass > 0 for link in f.links)
        assert all(j.lower < j.upper for j in f.joints)


def test_every_value_names_a_defined_source(raw):
    def leaves(node, path=""):
        if isinstance(node, dict) and "value" in node:
            yield path, node
        elif isinstance(node, dict):
            for k, v in node.items():
                yield from leaves(v, f"{path}.{k}")

    found = list(leaves({k: v for k, v in raw.items() if k != "sources"}))
    assert len(found) > 150
    for path, leaf in found:
        assert leaf["source"] in raw["sources"], path


def test_index_masses_and_inertias_are_table_a1():
    idx = load_hand().fingers["IV"]
    assert [link.mass for link in idx.links[1:]] == pytest.approx([0.007, 0.003, 0.005])
    # Table A1 in kg*mm^2: Ixx (longitudinal), Iyy, Izz
    np.testing.assert_allclose(np.diag(idx.links[1].inertia), [0.28e-6, 2.783e-6, 2.718e-6])
    np.testing.assert_allclose(np.diag(idx.links[3].inertia), [0.13e-6, 1.203e-6, 1.162e-6])


def test_other_fingers_follow_the_documented_scaling_rule():
    hand = load_hand()
    idx = hand.fingers["IV"]
    for fid in FINGERS:
        for k in (1, 2, 3):
            link, ref = hand.fingers[fid].links[k], idx.links[k]
            s = link.length / ref.length
            assert link.mass == pytest.approx(ref.mass * s**3, rel=1e-5), (fid, LINKS[k])
            np.testing.assert_allclose(link.inertia, ref.inertia * s**5, rtol=1e-5)
            np.testing.assert_allclose(link.com, [link.length / 2, 0, 0], rtol=1e-6)


def test_lengths_are_anthropometric_ratios_of_190_mm():
    idx = load_hand().fingers["IV"]
    np.testing.assert_allclose(idx.lengths, np.array([0.245, 0.143, 0.097]) * 0.190, rtol=1e-6)


def test_arrays_are_read_only():
    link = load_hand().fingers["I"].links[1]
    with pytest.raises(ValueError):
        link.inertia[0, 0] = 1.0


def _bad(raw: dict, edit) -> str:
    data = copy.deepcopy(raw)
    edit(data)
    with pytest.raises(ConfigError) as exc:
        parse_hand(data)
    return str(exc.value)


def test_missing_key_is_named(raw):
    msg = _bad(raw, lambda d: d["fingers"]["II"]["links"]["middle"].pop("mass"))
    assert "fingers.II.links.middle" in msg and "missing" in msg and "mass" in msg


def test_unknown_key_is_named(raw):
    extra = {"value": 1, "source": "maxon_re25"}
    msg = _bad(raw, lambda d: d["actuator"]["motor"].update(resistence=extra))
    assert "actuator.motor" in msg and "unknown" in msg and "resistence" in msg


def test_negative_mass_is_rejected(raw):
    def edit(d):
        d["fingers"]["III"]["links"]["distal"]["mass"]["value"] = -0.001
    msg = _bad(raw, edit)
    assert "fingers.III.links.distal.mass" in msg and "positive" in msg


def test_inertia_not_positive_definite_is_rejected(raw):
    def edit(d):
        d["fingers"]["V"]["links"]["proximal"]["inertia"]["value"] = [1e-6, 1e-6, 1e-6, 2e-6, 0, 0]
    msg = _bad(raw, edit)
    assert "fingers.V.links.proximal.inertia" in msg and "positive-definite" in msg


def test_inertia_violating_triangle_inequality_is_rejected(raw):
    def edit(d):
        d["fingers"]["V"]["links"]["proximal"]["inertia"]["value"] = [1e-7, 1e-7, 5e-6, 0, 0, 0]
    assert "triangle" in _bad(raw, edit)


def test_limits_in_the_wrong_order_are_rejected(raw):
    def edit(d):
        j = d["fingers"]["IV"]["joints"]["theta5"]
        j["lower"]["value"], j["upper"]["value"] = 1.0, 0.5
    msg = _bad(raw, edit)
    assert "fingers.IV.joints.theta5" in msg and "lower < upper" in msg


def test_undefined_source_is_rejected(raw):
    def edit(d):
        d["actuator"]["gearhead"]["ratio"]["source"] = "a friend"
    msg = _bad(raw, edit)
    assert "actuator.gearhead.ratio" in msg and "a friend" in msg


def test_value_without_source_is_rejected(raw):
    def edit(d):
        d["actuator"]["gearhead"]["ratio"] = 19
    assert "actuator.gearhead.ratio" in _bad(raw, edit)


def test_non_numeric_and_nonfinite_values_are_rejected(raw):
    def text(d):
        d["fingers"]["I"]["dA"]["value"] = "3 cm"
    def nan(d):
        d["fingers"]["I"]["aA"]["value"] = float("nan")
    assert "fingers.I.dA" in _bad(raw, text)
    assert "fingers.I.aA" in _bad(raw, nan) and "finite" in _bad(raw, nan)


def test_missing_finger_and_phi_p_on_a_finger(raw):
    assert "fingers" in _bad(raw, lambda d: d["fingers"].pop("II"))

    def edit(d):
        d["fingers"]["II"]["phi_p"]["value"] = 0.3
    assert "fingers.II.phi_p" in _bad(raw, edit)


def test_file_errors(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_hand(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("schema_version = = 1\n")
    with pytest.raises(ConfigError, match=re.escape(str(bad))):
        load_hand(bad)
