"""`brahma design`: eigenstructure and LQR gains from a model file, and its errors."""

from __future__ import annotations

import numpy as np
import pytest

from brahma.control.linear_model import make_linear_model, save_linear_model
from brahma.host.cli import main


@pytest.fixture
def model_file(tmp_path, make_thesis_plant):
    A, B, _ = make_thesis_plant(coupled=True)
    path = tmp_path / "model.npz"
    save_linear_model(path, make_linear_model(A, B))  # C = I: E = C[:12], the angles
    return path


def design(*args):
    return main(["design", *map(str, args)])


def test_eig_design_writes_the_gain(model_file, tmp_path, capsys):
    out = tmp_path / "K.npz"
    assert design("--model", model_file, "--eigs", "-40x12,-50x12,-60x12", "--out", out) == 0
    assert "cond(V)" in capsys.readouterr().err
    with np.load(out) as f:
        K, A, B = f["K"], f["A_aug"], f["B_aug"]
        assert K.shape == (12, 36) and A.shape == (36, 36) and B.shape == (36, 12)
        req, got = f["eigs_requested"], f["eigs_achieved"]
        assert str(f["method"]) == "eig"
        assert np.array_equal(f["E"], np.eye(12, 24))
    assert req.size == 36 and np.sum(req == -50) == 12
    assert np.max(np.abs(got - req)) < 1e-6
    assert np.allclose(np.sort(np.linalg.eigvals(A + B @ K).real), np.sort(req.real), atol=1e-6)


def test_complex_pairs_and_named_set(model_file, tmp_path):
    out = tmp_path / "K.npz"
    assert design("--model", model_file, "--eigs=-30+10jx6,-50x12,-60x12", "--out", out) == 0
    with np.load(out) as f:
        req, got, K = f["eigs_requested"], f["eigs_achieved"], f["K"]
    assert np.sum(req == -30 + 10j) == 6 and np.sum(req == -30 - 10j) == 6
    assert K.dtype == float and np.max(np.abs(got - req)) < 1e-6
    assert design("--model", model_file, "--eigs", "set3", "--out", out) == 0


def test_lqr_design(model_file, tmp_path):
    out = tmp_path / "K.npz"
    assert design("--model", model_file, "--method", "lqr", "--q", "100x24,1e5x12", "--r", "1",
                  "--out", out) == 0
    with np.load(out) as f:
        assert f["eigs_requested"].size == 0 and np.all(f["eigs_achieved"].real < 0)
        assert str(f["method"]) == "lqr"


@pytest.mark.parametrize(("eigs", "message"), [
    ("-40x13,-50x11,-60x12", "requested 13 times"),
    ("-40x12,-50x12", "exactly N = 36"),
    ("-40x12,-50x12,-60xz", "not a number"),
])
def test_impossible_or_malformed_request(model_file, tmp_path, capsys, eigs, message):
    out = tmp_path / "K.npz"
    assert design("--model", model_file, "--eigs", eigs, "--out", out) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not out.exists()


def test_missing_array_and_missing_file(tmp_path, capsys):
    bad = tmp_path / "bad.npz"
    np.savez(bad, A=np.eye(2), C=np.eye(2))
    assert design("--model", bad, "--eigs", "-1x3", "--out", tmp_path / "K.npz") == 2
    assert "missing array 'B'" in capsys.readouterr().err
    assert design("--model", tmp_path / "none.npz", "--eigs", "-1", "--out", tmp_path / "K") == 2
    assert "does not exist" in capsys.readouterr().err


def test_option_combinations(model_file, tmp_path, capsys):
    out = tmp_path / "K.npz"
    assert design("--model", model_file, "--out", out) == 2
    assert "needs --eigs" in capsys.readouterr().err
    assert design("--model", model_file, "--method", "lqr", "--eigs", "-1", "--out", out) == 2
    assert design("--model", model_file, "--method", "lqr", "--q", "1x5", "--out", out) == 2
    assert "Q: 5 diagonal weights given, expected 36" in capsys.readouterr().err
