"""Shared fixtures of the generated-C tests: the hand, a per-session build cache, and a skip
when this machine has no C compiler (the missing-compiler test itself does not need one)."""

from __future__ import annotations

import shutil

import pytest

from brahma.codegen.build import Loaded, load
from brahma.codegen.unit import CUnit
from brahma.model.params import HandModel, load_hand


@pytest.fixture(scope="session")
def hand() -> HandModel:
    return load_hand()


@pytest.fixture(scope="session")
def build_c(tmp_path_factory: pytest.TempPathFactory):
    """unit -> Loaded, built in one cache for the session."""
    if not any(shutil.which(c) for c in ("cc", "gcc", "clang")):
        pytest.skip("no C compiler on this machine")
    cache = tmp_path_factory.mktemp("codegen-cache")

    def build(unit: CUnit) -> Loaded:
        return load(unit, cache_dir=cache)

    return build
