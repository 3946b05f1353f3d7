"""Shared fixture: run one `brahma reproduce` chapter into a fresh directory."""

from __future__ import annotations

import json

import pytest

from brahma.experiments.output import ExperimentOutput


@pytest.fixture(scope="session")
def reproduce(tmp_path_factory):
    """reproduce(chapter, run, *args) -> (output dir, metrics.json as a dict), after
    run(ExperimentOutput, *args) and finish()."""

    def run_chapter(chapter, run, *args):
        out = ExperimentOutput(tmp_path_factory.mktemp("reproduce"), chapter)
        run(out, *args)
        where = out.finish()
        return where, json.loads((where / "metrics.json").read_text())

    return run_chapter
