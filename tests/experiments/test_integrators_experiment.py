"""The integrator study on a small case, and the experiment's output layout."""

import json

import numpy as np
import pytest

from brahma.experiments import integrators as exp
from brahma.experiments.output import ExperimentOutput
from brahma.host.commands.reproduce import chapters
from brahma.model.params import load_hand


@pytest.fixture(scope="module")
def small_study():
    return exp.study(load_hand(), fingers=("III",), configs=(("rigid", "full"),),
                     steps=(1e-3,), methods=("euler", "rk4", "zoh"), t_final=0.2,
                     substeps=(2, 4, 8))


def test_signal_switches_on_the_20ms_grid():
    sig = exp.test_signal(12)
    assert sig.size == 12
    np.testing.assert_allclose(sig.times / 0.02, np.round(sig.times / 0.02), atol=1e-9)
    assert np.abs(sig.values).max() <= 3.0


def test_full_armature_explicit_runs_diverge_and_are_flagged(small_study):
    res = small_study["rigid/full"]
    runs = {r["method"]: r for r in res["runs"]}
    assert res["fastest_pole"] < -9000
    for m in ("euler", "rk4"):
        assert not runs[m]["stable"] and runs[m]["step_map_spectral_radius"] > 1
    assert runs["zoh"]["stable"] and runs["zoh"]["step_map_spectral_radius"] < 1
    assert runs["zoh"]["max_error_rad"] < 0.05 * res["reference"]["max_abs_q"]
    assert res["reference"]["error_vs_tighter_bdf_rad"] < 1e-6


def test_substeps_found_where_the_stability_limit_says(small_study):
    fixes = [r for r in small_study["rigid/full"]["substep_fixes"] if r["stable"]]
    first = {r["method"]: r["substeps"] for r in fixes}
    # pole ~ -9500 rad/s: Euler needs h < 0.21 ms (8 of the tried 2, 4, 8), RK4 h < 0.29 ms
    assert first["euler"] == 8 and first["rk4"] == 4


def test_run_writes_report_metrics_and_figures(tmp_path, monkeypatch):
    assert "integrators" in chapters()
    monkeypatch.setattr(exp, "FINGERS", ("III",))
    monkeypatch.setattr(exp, "CONFIGS", (("rigid", "reduced"), ("flexible", "full")))
    monkeypatch.setattr(exp, "STEPS", (5e-3,))
    monkeypatch.setattr(exp, "T_FINAL", 0.2)
    monkeypatch.setattr(exp, "SUBSTEPS", (4, 32))
    out = ExperimentOutput(tmp_path, "integrators")
    exp.run(out)
    d = out.finish()
    metrics = json.loads((d / "metrics.json").read_text())
    assert set(metrics["table"]) == {"rigid/reduced", "flexible/full"}
    row = metrics["table"]["rigid/reduced"][0]
    assert {"method", "h_ms", "max_error_rad", "stable", "step_map_spectral_radius"} <= set(row)
    assert metrics["thesis_table_3_1"]["vertical"] == [-0.096, -93.634]
    assert len(metrics["table_3_1"]["horizontal"]) == 2
    best = metrics["recommendation"]["real_time_loop"]
    runs = [r for rows in metrics["table"].values() for r in rows if r["substeps"] == 1]
    assert all(r["stable"] for r in runs if r["method"] == best)
    assert not all(r["stable"] for r in runs if r["method"] == "euler")
    assert metrics["linearization"]["model_4_1"]["ranks"]["controllability"]["pbh_full_rank"]
    report = (d / "report.md").read_text()
    assert "## Recommendation" in report and "Table 3.1" in report
    assert (d / "integrator_errors.png").stat().st_size > 10_000
    assert (d / "integrator_trajectories.png").exists()
