"""The HIL chapter (H1-H4) in its reduced variant (short windows): the files, and metrics that
agree with an independent computation from the CSVs it wrote. Timing-dependent numbers (the
separate-tasks runs) are only checked for being reported; the synchronous, lockstep form is
deterministic, so its lag bound is asserted."""

import csv
import json
import math
import re

import numpy as np
import pytest

from brahma.experiments import hil
from brahma.experiments.output import ExperimentOutput
from brahma.hil.phase_lag import cross_correlation_lag, rms

CONTROLLER_PERIOD_MS = 4.0


@pytest.fixture(scope="module")
def chapter(tmp_path_factory):
    out = ExperimentOutput(tmp_path_factory.mktemp("reproduce"), "hil")
    hil.run(out, hil.HilConfig.fast())
    d = out.finish()
    return d, json.loads((d / "metrics.json").read_text())


def columns(path):
    with path.open() as fh:
        rows = list(csv.reader(fh))
    return {k: np.array([float(r[i]) for r in rows[1:]]) for i, k in enumerate(rows[0])}


def test_the_report_and_every_figure_it_names_exist(chapter):
    d, _ = chapter
    report = (d / "report.md").read_text()
    names = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", report)
    for fig in ("fig_5_10_h1_sine", "fig_5_10_h1_pulse", "fig_5_14_15_h2_sine",
                "fig_5_18_19_h2_pulse", "fig_5_22_test_signals", "fig_5_23_h3", "fig_5_25_h4",
                "fig_5_26_h4_theta5", "fig_5_27_compare", "h4_lag_sources"):
        assert f"{fig}.png" in names
    for name in names:
        assert (d / name).stat().st_size > 10_000
    assert "Where θ5's lag comes from" in report


def test_the_metrics_have_the_lags_both_ways_and_the_thesis_beside_them(chapter):
    _, m = chapter
    for joint in ("theta5", "theta4", "theta3", "theta6"):
        lag = m[f"phase_lag_{joint}_ms"]
        assert set(lag) == {"separate_tasks", "synchronous"}
        assert all(isinstance(v, float) and math.isfinite(v) for v in lag.values())
    assert {"H1", "H2", "H3", "H4", "cause"} <= set(m["thesis"])
    assert "different tasks" in m["thesis"]["cause"]


def test_h1_metrics_agree_with_the_csv(chapter):
    d, m = chapter
    for name in ("sine", "pulse"):
        c = columns(d / f"h1_{name}_controller.csv")
        e = c["reference_rad"] - c["theta_encoder_rad"]
        r = m["H1"][name]
        assert r["rms_error_rad"] == pytest.approx(rms(e), rel=1e-6)
        assert r["peak_voltage_V"] == pytest.approx(np.max(np.abs(c["u_V"])), rel=1e-6)
        lag = cross_correlation_lag(c["reference_rad"], c["theta_encoder_rad"], 0.004,
                                    max_lag_s=0.3)
        assert r["lag_ms"] == pytest.approx(lag.lag_ms, abs=0.05)  # CSV rounding
        # the real-time run is the offline loop, up to the encoder's and DAC's quantization
        assert r["max_abs_difference_to_offline_rad"] < 0.01
        assert r["counts_read_lag_ticks"] == {"0": c["t_s"].size}


def test_h2_compares_the_two_motors_and_its_lockstep_has_no_timing_in_it(chapter):
    d, m = chapter
    for name in ("sine", "pulse"):
        c = columns(d / f"h2_{name}.csv")
        r = m["H2"][name]
        diff = c["theta_physical_rad"] - c["theta_simulated_rad"]
        assert r["rms_difference_rad"] == pytest.approx(rms(diff), rel=1e-6)
        assert 0 < r["rms_difference_rad"] < 0.05 * 15  # close, not identical
        lag = cross_correlation_lag(c["theta_simulated_rad"], c["theta_physical_rad"], 0.004,
                                    max_lag_s=0.3)
        assert r["lag_physical_behind_simulated_ms"] == pytest.approx(lag.lag_ms, abs=0.05)
        assert r["lockstep_mismatches"] == 0
        assert r["replica_max_abs_difference_rad"] == 0.0  # replayed here, count for count
        # a frame per plant tick (4 per controller sample), then the safe state's 0 V frame
        assert r["device_node"]["frames"] == 4 * c["t_s"].size + 1
    assert set(m["H2"]["device"]["differences"]) >= {"resistance", "torque_constant"}


def overlap_peak(x, y, max_lag):
    """Integer lag maximising the overlap correlation coefficient, from np.correlate."""
    n = x.size
    xm, ym = x - x.mean(), y - y.mean()
    c = np.correlate(ym, xm, mode="full")
    best, arg = -np.inf, None
    for d in range(-max_lag, max_lag + 1):
        xs, ys = (xm[:n - d], ym[d:]) if d >= 0 else (xm[-d:], ym[:n + d])
        k = xs.size
        cov = c[d + n - 1] - xs.sum() * ys.sum() / k
        r = cov / np.sqrt((xs @ xs - xs.sum() ** 2 / k) * (ys @ ys - ys.sum() ** 2 / k))
        if r > best:
            best, arg = r, d
    return arg


def test_h4_lags_recomputed_from_the_csvs(chapter):
    d, m = chapter
    base = columns(d / "h34_classical_synchronous.csv")
    for slug, key in (("hybrid_synchronous", "synchronous"),
                      ("hybrid_separate_tasks", "separate_tasks")):
        run = columns(d / f"h34_{slug}.csv")
        for joint in ("theta5", "theta4"):
            x, y = base[f"q_{joint}_rad"], run[f"q_{joint}_rad"]
            est = cross_correlation_lag(x, y, 1e-3, max_lag_s=0.05)
            assert m[f"phase_lag_{joint}_ms"][key] == pytest.approx(est.lag_ms, abs=0.02)
            assert est.peak_samples == overlap_peak(x, y, 50)


def test_the_synchronous_scheduling_keeps_theta5_within_one_controller_period(chapter):
    _, m = chapter
    sync = m["H3_H4"]["runs"]["hybrid, synchronous"]
    assert sync["device_sample_read_lag_ticks"] == {"0": sum(
        sync["device_sample_read_lag_ticks"].values())}
    assert sync["lockstep_mismatches"] == 0
    assert abs(m["phase_lag_theta5_ms"]["synchronous"]) <= CONTROLLER_PERIOD_MS
    assert sync["predicted_read_lag_ms"] == 0.0


def test_the_separate_tasks_report_their_lag_sources(chapter):
    _, m = chapter
    sep = m["H3_H4"]["runs"]["hybrid, separate tasks"]
    hist = {int(k): v for k, v in sep["device_sample_read_lag_ticks"].items()}
    assert sum(hist.values()) == round(m["H3_H4"]["window_s"] * 1000)
    mean = sum(k * v for k, v in hist.items()) / sum(hist.values())
    assert sep["predicted_read_lag_ms"] == pytest.approx(mean * 1.0)
    for key in ("sample_age_at_read_ms", "read_after_tick_ms", "used_sample_delay_ms",
                "device_motion_lag_ms", "held_motor_angle_lag_ms"):
        assert sep[key] is not None
