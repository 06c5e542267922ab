"""The kernels keep the peak rim speed and divide by the wheel radius once: the same floats as the peak of
the wheel speeds point by point (correctly rounded division is monotonic), for any radius and samples."""

from __future__ import annotations

import numpy as np
import pytest

from unimarch.sim.batch import wheel_speed_peaks


def running_peak(values):
    """The kernels' running peak (metrics.peak): ``old if |v| <= old else |v|``, from 0."""
    old = 0.0
    for v in values:
        a = abs(v)
        old = old if a <= old else a
    return old


@pytest.mark.parametrize("seed", range(40))
def test_dividing_the_peak_once_is_the_peak_of_the_quotients(seed):
    rng = np.random.default_rng(seed)
    runs, robots, points = 3, 2, 200
    rim = rng.normal(0, 10.0 ** rng.uniform(-8, 8), (runs, robots, points))
    rim[rng.random(rim.shape) < 0.01] = np.nan  # a diverging run's samples
    rim[rng.random(rim.shape) < 0.005] = np.inf
    radius = 10.0 ** rng.uniform(-3, 1, runs)
    radius[0] = np.nan if seed % 4 == 0 else radius[0]  # unknown wheels
    peaks = np.array([[running_peak(rim[r, k]) for k in range(robots)] for r in range(runs)])
    with np.errstate(invalid="ignore", over="ignore"):
        expected = np.array([[running_peak(rim[r, k] / radius[r]) for k in range(robots)] for r in range(runs)])
    got = wheel_speed_peaks(peaks, radius)
    expected[~np.isfinite(radius)] = np.nan
    assert np.array_equal(got, expected, equal_nan=True)
