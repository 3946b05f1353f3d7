"""phase_lag: cross-correlation lag on synthetic signals with a known delay (integer and
fractional samples, with noise), against numpy's correlate, and the helpers."""

import numpy as np
import pytest

from brahma.hil.phase_lag import (
    cross_correlation_lag,
    histogram_mean,
    hold_delay_s,
    parabolic_vertex,
    rms,
)

DT = 1e-3


def bumps(t):
    """A smooth response-like signal: two overlapping bumps of different widths, rest at both
    ends (like a joint answering smooth test moves)."""
    return (0.8 * np.exp(-0.5 * ((t - 1.2) / 0.18) ** 2)
            + 0.5 * np.exp(-0.5 * ((t - 2.3) / 0.3) ** 2))


T = np.arange(4000) * DT


@pytest.mark.parametrize("delay_samples", [0, 1, 3, 17, -5])
def test_an_integer_delay_is_found_exactly(delay_samples):
    est = cross_correlation_lag(bumps(T), bumps(T - delay_samples * DT), DT)
    assert est.peak_samples == delay_samples
    assert est.interpolated
    assert est.lag_samples == pytest.approx(delay_samples, abs=0.02)
    assert est.lag_s == pytest.approx(delay_samples * DT, abs=0.02 * DT)
    assert est.coefficient > 0.999


@pytest.mark.parametrize("delay_samples", [0.25, 0.5, 2.7, 4.4, -1.3])
def test_a_fractional_delay_is_resolved_below_a_sample(delay_samples):
    est = cross_correlation_lag(bumps(T), bumps(T - delay_samples * DT), DT)
    assert est.peak_samples == round(delay_samples)
    assert est.lag_samples == pytest.approx(delay_samples, abs=0.05)
    assert est.lag_ms == pytest.approx(delay_samples * DT * 1e3, abs=0.05)


def test_the_delay_survives_noise_and_a_gain_and_offset_change():
    """White noise (1.25 % of the peak) spreads the estimate by ~0.2 sample, without bias."""
    d = 3.6
    errors = []
    for seed in range(20):
        rng = np.random.default_rng(seed)
        y = 0.9 * bumps(T - d * DT) + 0.05 + 0.01 * rng.standard_normal(T.size)
        est = cross_correlation_lag(bumps(T), y, DT)
        assert 0.98 < est.coefficient < 1.0
        errors.append(est.lag_samples - d)
    assert abs(np.mean(errors)) < 0.15
    assert np.max(np.abs(errors)) < 1.0


def test_the_estimate_agrees_with_numpy_correlate_and_corrcoef():
    rng = np.random.default_rng(9)
    x = bumps(T) + 0.02 * rng.standard_normal(T.size)
    y = bumps(T - 7.3 * DT) + 0.3 + 0.02 * rng.standard_normal(T.size)
    xm, ym = x - x.mean(), y - y.mean()
    c = np.correlate(ym, xm, mode="full")  # c[k]: lag k - (n - 1)
    n = T.size
    lags = np.arange(-(n // 4), n // 4 + 1)
    r = []  # the overlap coefficient from the plain correlation sum and the overlap's sums
    for d in lags:
        xs, ys = (xm[:n - d], ym[d:]) if d >= 0 else (xm[-d:], ym[:n + d])
        m = xs.size
        cov = c[d + n - 1] - xs.sum() * ys.sum() / m
        r.append(cov / np.sqrt((xs @ xs - xs.sum() ** 2 / m) * (ys @ ys - ys.sum() ** 2 / m)))
    r = np.array(r)
    k = int(np.argmax(r))
    est = cross_correlation_lag(x, y, DT)
    assert est.peak_samples == lags[k]
    d = lags[k]
    xs, ys = (x[:n - d], y[d:]) if d >= 0 else (x[-d:], y[:n + d])
    assert est.coefficient == pytest.approx(np.corrcoef(xs, ys)[0, 1], rel=1e-9)
    vertex = 0.5 * (r[k - 1] - r[k + 1]) / (r[k - 1] - 2 * r[k] + r[k + 1])
    assert est.lag_samples == pytest.approx(d + vertex, abs=1e-6)


def test_a_rest_level_cut_by_the_overlap_does_not_pull_the_lag_to_zero():
    """A response that ends held at a level (a step): the plain correlation of mean-removed
    signals is biased towards 0 here; the overlap coefficient is not."""
    x = np.tanh((T - 1.5) / 0.1)
    y = np.tanh((T - 1.5 - 6.5 * DT) / 0.1)
    assert cross_correlation_lag(x, y, DT).lag_samples == pytest.approx(6.5, abs=0.1)


def test_a_lag_beyond_the_window_is_flagged_not_interpolated():
    est = cross_correlation_lag(bumps(T), bumps(T - 0.2), DT, max_lag_s=0.05)
    assert not est.interpolated
    assert est.peak_samples == 50


def test_bad_inputs_are_refused():
    with pytest.raises(ValueError, match="same length"):
        cross_correlation_lag(np.zeros(10), np.zeros(11), DT)
    with pytest.raises(ValueError, match="constant"):
        cross_correlation_lag(np.ones(10), np.arange(10.0), DT)
    with pytest.raises(ValueError, match="dt"):
        cross_correlation_lag(np.arange(10.0), np.arange(10.0), 0.0)
    with pytest.raises(ValueError, match="finite"):
        cross_correlation_lag(np.r_[np.arange(9.0), np.nan], np.arange(10.0), DT)


def test_parabolic_vertex_of_an_exact_parabola():
    vertex = 0.3
    c = [-(k - vertex) ** 2 for k in (-1, 0, 1)]
    assert parabolic_vertex(*c) == pytest.approx(vertex)
    assert parabolic_vertex(1.0, 1.0, 1.0) == 0.0


def test_helpers():
    assert rms(np.array([3.0, -3.0, 3.0, -3.0])) == pytest.approx(3.0)
    assert histogram_mean({0: 1, 1: 2, 3: 1}) == pytest.approx(1.25)
    with pytest.raises(ValueError):
        histogram_mean({})
    # a value refreshed every 4 ticks and read every tick is 0, 1, 2, 3 ticks old
    assert hold_delay_s(4, 1e-3) == pytest.approx(np.mean([0, 1, 2, 3]) * 1e-3)
    assert hold_delay_s(1, 1e-3) == 0.0
