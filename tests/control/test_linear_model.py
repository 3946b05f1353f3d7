"""The linear model .npz format and the augmented system (Eq. 4.5)."""

from __future__ import annotations

import numpy as np
import pytest

from brahma.control.augmented import augment, augment_model, split_gain
from brahma.control.linear_model import load_linear_model, make_linear_model, save_linear_model
from brahma.errors import ConfigError


def write_model(path, **arrays):
    np.savez(path, **arrays)
    return path


def full_arrays(n=4, m=2):
    rng = np.random.default_rng(0)
    return dict(A=rng.normal(size=(n, n)), B=rng.normal(size=(n, m)), C=np.eye(n),
                D=np.zeros((n, m)), state_names=np.array([f"q{i}" for i in range(n)]),
                input_names=np.array(["V0", "V1"]), output_names=np.array(
                    [f"y{i}" for i in range(n)]))


def test_round_trip_and_default_E(tmp_path):
    arrays = full_arrays()
    model = load_linear_model(write_model(tmp_path / "m.npz", **arrays))
    assert model.n == 4 and model.m == 2 and model.p == 4
    assert np.array_equal(model.E, np.eye(4)[:2])  # E = C[:m]
    assert model.input_names == ("V0", "V1")
    save_linear_model(tmp_path / "again.npz", model)
    again = load_linear_model(tmp_path / "again.npz")
    assert np.array_equal(again.A, model.A) and np.array_equal(again.E, model.E)
    assert again.state_names == model.state_names


def test_explicit_E_is_used(tmp_path):
    E = np.array([[0, 1.0, 0, 0], [0, 0, 0, 1.0]])
    model = load_linear_model(write_model(tmp_path / "m.npz", **full_arrays(), E=E))
    assert np.array_equal(model.E, E)


@pytest.mark.parametrize("missing", ["A", "B", "C", "D", "state_names", "input_names",
                                     "output_names"])
def test_missing_array_is_named(tmp_path, missing):
    arrays = full_arrays()
    del arrays[missing]
    with pytest.raises(ConfigError, match=f"missing array '{missing}'"):
        load_linear_model(write_model(tmp_path / "m.npz", **arrays))


def test_bad_files(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        load_linear_model(tmp_path / "nope.npz")
    (tmp_path / "junk.npz").write_text("not a zip")
    with pytest.raises(ConfigError, match="not a readable"):
        load_linear_model(tmp_path / "junk.npz")
    arrays = full_arrays()
    arrays["B"] = arrays["B"][:3]
    with pytest.raises(ConfigError, match="B must have n=4 rows"):
        load_linear_model(write_model(tmp_path / "b.npz", **arrays))
    arrays = full_arrays()
    arrays["A"][1, 1] = np.nan
    with pytest.raises(ConfigError, match="'A' has non-finite"):
        load_linear_model(write_model(tmp_path / "a.npz", **arrays))
    arrays = full_arrays()
    arrays["input_names"] = np.array(["V0"])
    with pytest.raises(ConfigError, match="input_names has 1 entries, expected 2"):
        load_linear_model(write_model(tmp_path / "n.npz", **arrays))
    with pytest.raises(ConfigError, match="E must have shape"):
        load_linear_model(write_model(tmp_path / "e.npz", **full_arrays(), E=np.eye(3)))


def test_default_E_needs_enough_outputs():
    with pytest.raises(ConfigError, match="p >= m"):
        make_linear_model(np.eye(3), np.ones((3, 2)), C=np.ones((1, 3)))


def test_augmented_matrices_are_eq_4_5():
    rng = np.random.default_rng(1)
    A, B, E = rng.normal(size=(3, 3)), rng.normal(size=(3, 2)), rng.normal(size=(2, 3))
    aug = augment(A, B, E)
    assert np.array_equal(aug.A, np.block([[A, np.zeros((3, 2))], [-E, np.zeros((2, 2))]]))
    assert np.array_equal(aug.B, np.vstack([B, np.zeros((2, 2))]))
    assert np.array_equal(aug.Br, np.vstack([np.zeros((3, 2)), np.eye(2)]))
    assert (aug.n, aug.m, aug.N) == (3, 2, 5)
    K = rng.normal(size=(2, 5))
    K1, K2 = split_gain(K, 3)
    assert np.array_equal(np.hstack([K1, K2]), K)
    model = make_linear_model(A, B, E=E)
    assert np.array_equal(augment_model(model).A, aug.A)
    with pytest.raises(ValueError, match="augment"):
        augment(A, B, E[:1])
