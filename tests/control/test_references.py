"""Reference trajectories: values, shapes and analytic derivatives."""

from __future__ import annotations

import numpy as np
import pytest

from brahma.control import references as ref


def numeric_derivative(f, t, h=1e-6):
    return (f(t + h) - f(t - h)) / (2 * h)


def test_step_and_vector_amplitude():
    t = np.array([0.0, 0.49, 0.5, 1.0])
    assert list(ref.step(t, 2.0, t0=0.5)) == [0, 0, 2, 2]
    amp = [0.1, 0.2, 0.3]  # one column per joint (Eq. 4.17)
    y = ref.step(t, amp, t0=0.5)
    assert y.shape == (4, 3) and np.array_equal(y[2], amp) and np.all(y[:2] == 0)
    assert np.asarray(ref.step(0.7, 1.0)).shape == ()


def test_pulse_generator():
    t = np.arange(0.0, 4.0, 0.004)
    y = ref.pulse(t, 15.0, period=2.0, duty=0.5)
    assert set(np.unique(y)) == {0.0, 15.0}
    assert np.mean(y == 15.0) == pytest.approx(0.5, abs=0.01)
    assert ref.pulse(0.999, 15.0, 2.0) == 15 and ref.pulse(1.0, 15.0, 2.0) == 0
    assert ref.pulse(2.001, 15.0, 2.0) == 15
    assert ref.pulse(0.2, 1.0, 1.0, duty=0.25, t0=0.1) == 1.0
    assert ref.pulse(0.05, 1.0, 1.0, t0=0.1) == 0.0
    with pytest.raises(ValueError, match="duty"):
        ref.pulse(t, 1.0, 1.0, duty=0.0)
    with pytest.raises(ValueError, match="period"):
        ref.pulse(t, 1.0, 0.0)


def test_half_wave_sine():
    t = np.linspace(0.0, 4.0, 4001)
    m = ref.half_wave_sine(t, 15.0, 5.0)
    assert np.all(m.position >= 0) and m.position.max() == pytest.approx(15.0, rel=1e-4)
    assert np.allclose(m.position, np.maximum(0.0, 15.0 * np.sin(5.0 * t)))
    inside = np.sin(5 * t) > 1e-3
    num = numeric_derivative(lambda s: ref.half_wave_sine(s, 15.0, 5.0).position, t)
    assert np.allclose(m.rate[inside], num[inside], rtol=1e-6, atol=1e-6)
    num2 = numeric_derivative(lambda s: ref.half_wave_sine(s, 15.0, 5.0).rate, t)
    assert np.allclose(m.acceleration[inside], num2[inside], rtol=1e-5, atol=1e-4)
    assert np.all(m.rate[~inside & (np.sin(5 * t) < 0)] == 0)


@pytest.mark.parametrize("motion", [ref.minimum_jerk, ref.sigmoid,
                                    lambda *a, **k: ref.sigmoid(*a, kind="quintic", **k)])
def test_smooth_moves(motion):
    t = np.linspace(-0.2, 1.5, 1701)
    m = motion(t, 0.2, 1.2, 1.1, t0=0.1)
    assert np.all(m.position[t <= 0.1] == 0.2) and np.allclose(m.position[t >= 1.2], 1.2)
    assert np.all(np.diff(m.position) >= -1e-15)  # monotone S
    assert m.position[np.argmin(np.abs(t - 0.65))] == pytest.approx(0.7, abs=1e-3)  # midpoint
    inner = (t > 0.11) & (t < 1.19)
    num = numeric_derivative(lambda s: motion(s, 0.2, 1.2, 1.1, t0=0.1).position, t)
    assert np.allclose(m.rate[inner], num[inner], rtol=1e-6, atol=1e-7)
    num2 = numeric_derivative(lambda s: motion(s, 0.2, 1.2, 1.1, t0=0.1).rate, t)
    assert np.allclose(m.acceleration[inner], num2[inner], rtol=1e-5, atol=1e-5)
    assert abs(m.rate[0]) == 0 and abs(m.rate[-1]) == 0


def test_minimum_jerk_values():
    m = ref.minimum_jerk(np.array([0.0, 0.5, 1.0]), 0.0, 1.0, 1.0)
    assert list(m.position) == pytest.approx([0.0, 0.5, 1.0])
    mid = ref.minimum_jerk(0.5, 0.0, 1.0, 1.0)
    assert mid.rate == pytest.approx(30 * 0.5**2 - 60 * 0.5**3 + 30 * 0.5**4)  # 1.875
    assert ref.minimum_jerk(0.25, 0.0, 1.0, 1.0).acceleration == pytest.approx(
        60 * 0.25 - 180 * 0.25**2 + 120 * 0.25**3)
    cubic = ref.sigmoid(0.25, 0.0, 2.0, 1.0)
    assert cubic.position == pytest.approx(2.0 * (3 * 0.25**2 - 2 * 0.25**3))
    # vector end points: one column per joint
    v = ref.minimum_jerk(np.array([0.0, 2.0]), [0.0, 1.0], [1.0, 3.0], 1.0)
    assert v.position.shape == (2, 2) and list(v.position[1]) == [1.0, 3.0]
    with pytest.raises(ValueError, match="duration"):
        ref.minimum_jerk(0.0, 0.0, 1.0, 0.0)
    with pytest.raises(ValueError, match="kind"):
        ref.sigmoid(0.0, 0.0, 1.0, 1.0, kind="logistic")


@pytest.mark.parametrize("Ts, period, duty, t0", [
    (0.004, 0.1, 0.3, 0.0), (0.001, 0.7, 0.5, 0.0), (0.004, 2.0, 0.5, 0.0),
    (0.001, 0.3, 0.1, 0.1)])
def test_sampled_pulse_edges_fall_on_their_own_sample(Ts, period, duty, t0):
    """t = k Ts is rounded: mod(t, period) can land just under an edge and switch one sample
    late (0.1 s period, 0.3 duty at 4 ms: 5338 of 200000 samples did)."""
    k = np.arange(200_000)
    n, on_n, k0 = round(period / Ts), round(duty * period / Ts), round(t0 / Ts)
    expected = ((((k - k0) % n) < on_n) & (k >= k0)).astype(float)
    np.testing.assert_array_equal(ref.pulse(k * Ts, 1.0, period, duty, t0), expected)
