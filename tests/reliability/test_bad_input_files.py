"""Bad input files: hand parameter files, rig files, target parameter files, linear model files
and impossible eigenvalue requests. Each must be refused at the edge with a ConfigError (the
CLI: exit code 2, "brahma CMD: error: ...", no traceback) whose message names what was wrong;
nothing else may escape.

The mutation tests walk every leaf of the bundled files. The gaps they found first (non-UTF-8
files, unhashable rig values, a boolean schema_version, .npy and corrupt .npz files) are fixed:
`brahma.files` reads every TOML and .npz input."""

import copy
import tomllib

import numpy as np
import pytest
from helpers.demo_target import motor_model

from brahma.control.linear_model import save_linear_model
from brahma.errors import ConfigError
from brahma.hil.rig import RIGS_DIR, bundled_rigs, load_rig, parse_rig
from brahma.hil.target_params import load_params_file, param_specs
from brahma.host.cli import main
from brahma.model.params import DEFAULT_PARAMS, parse_hand

HAND_TEXT = DEFAULT_PARAMS.read_text()
HAND = tomllib.loads(HAND_TEXT)


def value_leaves(tree, path=()):
    """Paths of the {value, source} leaves of a hand file."""
    if isinstance(tree, dict):
        if "value" in tree and "source" in tree:
            return [path]
        return [p for k, v in tree.items() for p in value_leaves(v, (*path, k))]
    return []


def set_leaf(tree, path, value):
    out = copy.deepcopy(tree)
    node = out
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    return out


def hand_with(path, value):
    old = HAND
    for k in path:
        old = old[k]
    v = [value] * len(old["value"]) if isinstance(old["value"], list) else value
    return set_leaf(HAND, path, {**old, "value": v})


HAND_LEAVES = value_leaves(HAND)
SIGNED = {"aA", "dA", "lower", "upper", "com", "phi_m", "phi_p"}  # may be negative


def test_the_hand_file_has_its_leaves():
    assert len(HAND_LEAVES) > 150
    parse_hand(HAND)  # the unmodified tree loads


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), "x", True, [1.0, 2.0]],
                         ids=["nan", "inf", "str", "bool", "list"])
def test_every_hand_value_refuses_what_is_not_a_finite_number_and_names_it(bad, record):
    for path in HAND_LEAVES:
        with pytest.raises(ConfigError) as e:
            parse_hand(hand_with(path, bad))
        assert path[-1] in str(e.value), (path, str(e.value))
    record("bad input", f"hand file: each of its {len(HAND_LEAVES)} values set to {bad!r}",
           expected="ConfigError naming the key", detection=f"{len(HAND_LEAVES)} of "
           f"{len(HAND_LEAVES)} refused, key named", data_lost="-", state="not loaded",
           n=len(HAND_LEAVES))


def test_negative_values_are_refused_where_the_quantity_cannot_be_negative():
    accepted = []
    for path in HAND_LEAVES:
        try:
            parse_hand(hand_with(path, -1.0))
            accepted.append(path[-1])
        except ConfigError as e:
            assert path[-1] in str(e), (path, str(e))
    assert set(accepted) <= SIGNED  # everything else must be positive or non-negative
    assert {"aA", "dA", "lower", "com", "phi_m"} <= set(accepted)


@pytest.mark.parametrize("old, new, words", [
    ("resistance = { value = 5.29", "resistance = { value = 1e300",
     "at most rank B' = 0 copies"),
    ("ratio = { value = 19", "ratio = { value = 1e300", "non-finite"),
    ("mass = { value = 0.00895869", "mass = { value = 1e300", "multiplicity"),
    ("gravity = { value = 9.80665", "gravity = { value = 1e300", "uncontrollable"),
    ("length = { value = 0.05054", "length = { value = 1e300", "non-finite"),
], ids=["resistance", "gear_ratio", "mass", "gravity", "length"])
def test_physically_impossible_hands_never_start_a_run(tmp_path, capsys, record, old, new,
                                                       words):
    # the loader checks signs and finiteness, not plausibility (reported): a 1e300 value loads,
    # and the target refuses it at the gain design, before any output is driven
    assert old in HAND_TEXT
    hand = tmp_path / "hand.toml"
    hand.write_text(HAND_TEXT.replace(old, new, 1))
    with np.errstate(all="ignore"):
        code = main(["target", "--hand", str(hand), "--afap", "--duration", "0.2", "--no-rt",
                     "--fingers", "III", "--status-every", "0"])
    err = capsys.readouterr().err
    assert code == 2 and "brahma target: error:" in err and words in err
    assert "running fingers" not in err and "Traceback" not in err
    record("bad input", f"hand file: {new.split(' =')[0]} = 1e300 (brahma target --hand)",
           expected="refused before any output", detection="exit 2 at the gain design: "
           + err.strip().splitlines()[-1].split("error: ")[-1][:70],
           data_lost="-", state="no run (loader checks signs, not plausibility)")



@pytest.mark.parametrize("content, words", [
    (b"[fingers.I\n", "not valid TOML"),
    (b"\x00\xff\xfe", "not valid TOML"),
    (HAND_TEXT.replace("schema_version = 1", "schema_version = 2").encode(), "schema_version"),
], ids=["toml", "binary", "version"])
def test_unreadable_hand_files(tmp_path, capsys, content, words):
    hand = tmp_path / "hand.toml"
    hand.write_bytes(content)
    assert main(["export", "urdf", "--params", str(hand), "--out", str(tmp_path / "h.urdf")]) == 2
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err


# --------------------------------------------------------------------------- rig files

def rig_leaves(tree, path=()):
    if isinstance(tree, dict):
        return [p for k, v in tree.items() for p in rig_leaves(v, (*path, k))]
    if isinstance(tree, list) and tree and isinstance(tree[0], dict):
        return [p for i, v in enumerate(tree) for p in rig_leaves(v, (*path, i))]
    return [path]


RIGS = {name: tomllib.loads((RIGS_DIR / f"{name}.toml").read_text()) for name in bundled_rigs()}
FREE_TEXT = {"description", "name"}  # any identifier / text is a valid value


def key_of(path):
    return next(str(k) for k in reversed(path) if not isinstance(k, int))


@pytest.mark.parametrize("bad", ["x", -1, 0, float("nan"), 10**9, "tcp/127.0.0.1:99999",
                                 [], {}],
                         ids=["str", "-1", "0", "nan", "1e9", "endpoint", "list", "table"])
def test_every_rig_value_of_a_wrong_kind_is_refused_naming_its_key(bad, record):
    n = 0
    for name, raw in RIGS.items():
        for path in rig_leaves(raw):
            try:
                parse_rig(set_leaf(raw, path, bad))
            except ConfigError as e:
                assert key_of(path) in str(e), (name, path, bad, str(e))
                continue
            # accepted: only where the value is really valid
            assert (path[-1] in FREE_TEXT and isinstance(bad, str)) or (
                path[-1] in ("watchdog_periods", "speed_max_rad_s") and bad == 10**9), \
                (name, path, bad)
            n += 1
    record("bad input", f"rig files: each value of the bundled rigs set to {bad!r}",
           expected="ConfigError naming the key (or valid)", detection="every refusal names "
           f"its key; {n} accepted where the value is valid", data_lost="-",
           state="not loaded")


def test_every_rig_key_removed_is_named_unless_optional():
    optional = {"description", "coupling", "watchdog_periods", "loss_threshold", "link",
                "actuators", "safety", "speed_max_rad_s"}
    for name, raw in RIGS.items():
        for path in rig_leaves(raw):
            parent = copy.deepcopy(raw)
            node = parent
            for k in path[:-1]:
                node = node[k]
            del node[path[-1]]
            try:
                parse_rig(parent)
            except ConfigError as e:
                assert key_of(path) in str(e) or "missing key" in str(e), (name, path, str(e))
            else:
                assert path[-1] in optional, (name, path)


def test_a_boolean_schema_version_is_refused():
    with pytest.raises(ConfigError, match="schema_version"):
        parse_rig({**RIGS["sil"], "schema_version": True})


@pytest.mark.parametrize("content, words", [
    (b"[rates\n", "not valid TOML"),
    (b"\xff\xfe\x00", "not valid TOML"),
    (b"schema_version = 1\n", "missing key(s)"),
], ids=["toml", "binary", "keys"])
def test_unreadable_rig_files(tmp_path, content, words):
    f = tmp_path / "rig.toml"
    f.write_bytes(content)
    with pytest.raises(ConfigError) as e:
        load_rig(f)
    assert words in str(e.value)


# --------------------------------------------------------------------------- parameter files

SPECS = param_specs(4)


@pytest.fixture
def files(tmp_path):
    np.save(tmp_path / "k.npy", np.zeros((4, 12)))
    (tmp_path / "corrupt.npz").write_bytes(b"PK\x03\x04 not really a zip")
    np.savez(tmp_path / "shape.npz", K=np.zeros((2, 2)))
    np.savez(tmp_path / "nan.npz", K=np.full((4, 12), np.nan))
    np.savez(tmp_path / "noK.npz", gain=np.zeros((4, 12)))
    return tmp_path


@pytest.mark.parametrize("suffix, content, words", [
    (".json", '{"reference": {"t0": NaN}}', "'reference.t0': value nan"),
    (".json", '{"reference": {"period": Infinity}}', "is not finite"),
    (".json", '{"reference": {"omega": 1e400}}', "'reference.omega': value inf"),
    (".json", '{"reference": {"t0": true}}', "got dtype bool"),
    (".json", '{"reference": {"t0": null}}', "non-numeric value of type NoneType"),
    (".json", '{"reference": {"amplitude": "big"}}', "got str 'big'"),
    (".json", '{"reference": {"amplitude": [[0.1], [0.2], [0.3], [0.4]]}}', "shape (4, 1)"),
    (".json", '{"reference": {"amplitude": [0.1, [0.2], 0.3, 0.4]}}', "cannot be read as an"),
    (".json", '{"reference": {"amplitude": [9, 0, 0, 0]}}', "outside the range"),
    (".json", '{"reference": {"kind": 3}}', "got int 3"),
    (".json", '{"output": {"enable": 1}}', "'output.enable': got dtype int64"),
    (".json", '{"K": {"a": 1}}', "unknown parameter 'K.a'"),
    (".json", "[1, 2]", "expected a table at the top level"),
    (".json", '{"schedule": {"t": 1}}', "'schedule' must be an array of tables"),
    (".json", '{"schedule": [{"t": "1", "output.enable": false}]}', "t must be a time"),
    (".json", '{"schedule": [{"t": NaN, "output.enable": false}]}', "got nan"),
    (".json", '{"schedule": [{"t": 1}]}', "no parameter values"),
    (".toml", "K = [", "not valid TOML"),
    (".toml", 'K = "missing.npz"', "cannot read K"),
    (".toml", 'K = "shape.npz"', "got shape (2, 2)"),
    (".toml", 'K = "nan.npz"', "'K': value nan at index (0, 0)"),
    (".toml", 'K = "noK.npz"', "has no array 'K'"),
    (".toml", 'K = "k.npy"', "cannot read K"),
    (".toml", 'K = "corrupt.npz"', "cannot read K"),
    (".toml", b"\x00\xff", "not valid TOML"),
])
def test_bad_parameter_files_name_the_parameter(files, record, suffix, content, words):
    f = files / f"params{suffix}"
    f.write_bytes(content if isinstance(content, bytes) else content.encode())
    with pytest.raises(ConfigError) as e:
        load_params_file(f, SPECS)
    assert words in str(e.value), str(e.value)
    shown = content if isinstance(content, str) else repr(content)
    record("bad input", f"parameter file {shown[:60]}", expected="ConfigError naming it",
           detection=str(e.value).replace(str(f), f.name)[:90], data_lost="-",
           state="not loaded")


# --------------------------------------------------------------------------- models, eigenvalues

@pytest.fixture
def motor_file(tmp_path):
    path = tmp_path / "motor.npz"
    save_linear_model(path, motor_model())  # n = 2, m = 1: N = 3 closed-loop eigenvalues
    return path


def design(tmp_path, *args):
    return main(["design", *map(str, args), "--out", str(tmp_path / "K.npz")])


@pytest.mark.parametrize("eigs, words", [
    ("-1x2", "need exactly N = 3 eigenvalues"),
    ("-1x4", "need exactly N = 3 eigenvalues"),
    ("-1+1j,-3,-4", "need exactly N = 3"),  # a complex entry is its pair: 4 values
    ("-5x2,-3", "at most rank B' = 1 copies can be assigned"),  # multiplicity > m
    ("0,0,0", "at most rank B' = 1 copies"),
    ("nan,-1,-2", "entry 'nan' is not finite"),
    ("inf,-1,-2", "entry 'inf' is not finite"),
    ("-1,,-2", "empty or malformed entry"),
    ("-1,abc,-2", "is not a number"),
])
def test_impossible_eigenvalue_requests_exit_2_naming_the_problem(tmp_path, capsys, motor_file,
                                                                  record, eigs, words):
    assert design(tmp_path, "--model", motor_file, "--eigs", eigs) == 2
    err = capsys.readouterr().err
    assert "brahma design: error:" in err and words in err, err
    assert not (tmp_path / "K.npz").exists()
    record("bad input", f"brahma design --eigs {eigs} (motor, N = 3)",
           expected="exit 2 naming the problem",
           detection=err.strip().split("error: ")[-1][:80], data_lost="-", state="no gain file")


def test_an_ill_conditioned_assignment_is_refused_by_cond_max(tmp_path, capsys, motor_file):
    assert design(tmp_path, "--model", motor_file, "--eigs", "-1,-1.0000001,-2",
                  "--cond-max", "1e6") == 2
    err = capsys.readouterr().err
    assert "ill-conditioned" in err and "cond" in err


@pytest.mark.parametrize("make, words", [
    (lambda p: p.write_text("hello"), "not a readable .npz"),
    (lambda p: np.savez(p, A=np.eye(2)), "missing array"),
    (lambda p: np.save(p, np.eye(2)), "not a readable"),
    (lambda p: p.write_bytes(b"PK\x03\x04 nope"), "not a readable"),
], ids=["text", "missing", "npy", "corrupt-zip"])
def test_bad_model_files_exit_2(tmp_path, capsys, make, words):
    bad = tmp_path / "bad.npz"
    make(bad)
    if not bad.exists():  # np.save appends .npy
        bad = tmp_path / "bad.npz.npy"
    assert design(tmp_path, "--model", bad, "--eigs", "-1x3") == 2
    assert words in capsys.readouterr().err


def test_lqr_weights_that_are_impossible_exit_2(tmp_path, capsys, motor_file):
    for args, words in ((("--q", "-1"), "positive semidefinite"),
                        (("--r", "0"), "positive definite"), (("--q", "nan"), "not finite")):
        assert design(tmp_path, "--model", motor_file, "--method", "lqr", *args) == 2
        assert words in capsys.readouterr().err
