"""Inter-robot distances in every result: against a brute-force oracle, a closed form, and the presets."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from unimarch.config.presets import load_preset
from unimarch.sim.metrics import compute_metrics
from unimarch.sim.proximity import closest_pairs, proximity_summary
from unimarch.sim.result import trapezoid_weights


def _oracle(z):
    K, n = z.shape[:2]
    best = np.full(K, np.inf)
    pair = np.full((K, 2), -1)
    for k in range(K):
        for i, j in itertools.combinations(range(n), 2):
            d = float(np.hypot(*(z[k, i] - z[k, j])))
            if d < best[k]:
                best[k], pair[k] = d, (i, j)
    return best, pair


@pytest.mark.parametrize("n", [2, 3, 7, 60, 200])
@pytest.mark.parametrize("method", ["pairs", "tree"])
def test_closest_pairs_match_the_brute_force_oracle(n, method, rng):
    z = rng.normal(0.0, 1.0, (12, n, 2)) * rng.uniform(0.1, 10.0)
    d, p = closest_pairs(z, method=method)
    d0, p0 = _oracle(z)
    np.testing.assert_allclose(d, d0, rtol=1e-13)
    np.testing.assert_array_equal(np.sort(p, axis=1), p0)


def test_one_robot_has_no_pair():
    d, p = closest_pairs(np.zeros((4, 1, 2)))
    assert np.all(np.isinf(d)) and np.all(p == -1)


def test_contact_time_of_two_robots_passing_each_other():
    # R1 at rest at the origin, R2 passes along y = 0.05 at 1 m/s: distance sqrt(0.05^2 + t^2) for t in
    # [-1, 1]; with radius 0.04 they touch while |t| < sqrt(0.08^2 - 0.05^2) = 0.06245 s.
    t = np.linspace(-1.0, 1.0, 200_001)
    z = np.zeros((t.size, 2, 2))
    z[:, 1, 0], z[:, 1, 1] = t, 0.05
    d, p = closest_pairs(z)
    out = proximity_summary(t, trapezoid_weights(t), d, p, 0.04)
    assert out["min_distance"] == pytest.approx(0.05, abs=1e-12)
    assert out["min_distance_t"] == pytest.approx(0.0, abs=1e-9)
    assert out["time_in_contact"] == pytest.approx(2 * np.sqrt(0.08**2 - 0.05**2), abs=2e-5)
    assert out["first_contact_t"] == pytest.approx(-np.sqrt(0.08**2 - 0.05**2), abs=2e-5)
    assert out["first_contact_pair"] == ["R1", "R2"] and out["contact"]


@pytest.mark.parametrize("law, expected", [("eta2", 0.019), ("eta1", 0.036), ("eta3", 0.081)])
def test_the_experiments_set_up_drives_robots_into_each_other(law, expected):
    # measured independently before this code existed (issue 14): 0.019 m under eta2, 0.036 m under eta1,
    # 0.081 m under eta3 in paper-4.3; the robots are 7.5 cm across (assumed YSR-A footprint)
    sc = load_preset("paper-4.3").with_override("controller.law", law)
    near = compute_metrics(sc.run(), sc.robot)["proximity"]
    assert near["min_distance"] == pytest.approx(expected, abs=0.0015)
    assert near["contact"] == (expected < 0.075)


def test_the_papers_simulation_keeps_its_distance():
    near = compute_metrics(load_preset("paper-4.1").run())["proximity"]
    assert near["min_distance"] >= 0.296
    assert "contact" not in near  # no robot radius in paper-4.1: distances only
