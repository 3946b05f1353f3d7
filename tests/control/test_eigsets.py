"""The eigenvalue-list syntax of `brahma design --eigs` and the thesis sets."""

from __future__ import annotations

import numpy as np
import pytest

from brahma.control.eigsets import THESIS_EIGENVALUE_SETS, parse_eigenvalues, parse_weights


def test_repeats_and_pairs():
    lam = parse_eigenvalues("-40x2, -10+5jx2, -3")
    assert list(lam) == [-40, -40, -10 + 5j, -10 - 5j, -10 + 5j, -10 - 5j, -3]
    assert list(parse_eigenvalues("-10-5j")) == [-10 + 5j, -10 - 5j]  # the same pair
    assert list(parse_eigenvalues("-4e1X1")) == [-40]


def test_thesis_sets_have_36_values():
    for name in THESIS_EIGENVALUE_SETS:
        lam = parse_eigenvalues(name)
        assert lam.size == 36 and np.all(lam.imag == 0)
    assert sorted(set(parse_eigenvalues("set1").real)) == [-40, -30, -20]
    assert np.sum(parse_eigenvalues("nominal") == -50) == 12


@pytest.mark.parametrize("text", ["", "-40x", "-40x0", "abc", "-40,,-50", "nanx2", "-40x1.5"])
def test_malformed(text):
    with pytest.raises(ValueError):
        parse_eigenvalues(text)


def test_weights():
    assert list(parse_weights("100x2,1e4")) == [100, 100, 1e4]
    with pytest.raises(ValueError, match="real"):
        parse_weights("1+1j")
    with pytest.raises(ValueError):
        parse_weights("nominal")  # set names are for eigenvalues only
