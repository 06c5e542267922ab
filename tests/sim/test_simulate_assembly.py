"""The Python around the compiled kernels: memoised stability bounds, the robot-by-robot desired positions."""

from __future__ import annotations

import numpy as np
import pytest

import unimarch.model.formation as formation_module
from unimarch.config.presets import load_preset
from unimarch.config.scenario import Scenario
from unimarch.model.laws import Gains
from unimarch.sim import budget


def test_stability_bounds_memoised_are_the_bisections():
    gains = Gains(k0=5.0, k1=5.0, c0=3.0, c1=5.0, q0=2.0)
    assert budget.rk4_stable_step(gains) == budget._rk4_bisect(gains)
    assert budget.rk4_stable_step(gains) == budget.rk4_stable_step(Gains(k0=5.0, k1=5.0, c0=3.0, c1=5.0, q0=2.0))
    assert budget.sampled_stable_period(gains) == budget._sampled_bisect(gains)
    other = Gains(k0=16.0, k1=8.0, c0=16.0, c1=8.0, q0=2.0)
    assert budget.rk4_stable_step(other) == budget._rk4_bisect(other) != budget.rk4_stable_step(gains)


@pytest.mark.parametrize("kind,neighbours", [("line", "ahead"), ("wedge", "two-ahead"), ("line", "both-sides")])
def test_desired_positions_robot_by_robot_is_the_gather(monkeypatch, kind, neighbours):
    data = load_preset("paper-4.1").to_dict()
    data["formation"] = {"kind": kind, "spacing": 0.3, "neighbours": neighbours}
    data["robots"] = [{"x": float(k), "y": 0.0, "xi": 0.0, "theta": 0.0} for k in range(7)]
    form = Scenario.from_dict(data).controller.formation
    rng = np.random.default_rng(0)
    for shape in ((50, 7, 4), (3, 5, 7, 4)):
        z = rng.normal(size=shape)[..., :2]
        z[0, 0, 0], z[1, 1, 1], z[2, 2, 0] = np.inf, np.nan, -0.0
        m = rng.normal(size=shape[:-2] + (2,))
        with np.errstate(invalid="ignore"):
            sliced = form.desired_positions(z, m)
            monkeypatch.setattr(formation_module, "_SLICED_ROBOTS", 0)
            gathered = form.desired_positions(z, m)
            monkeypatch.setattr(formation_module, "_SLICED_ROBOTS", 64)
        assert np.array_equal(sliced, gathered, equal_nan=True)
        assert np.array_equal(np.signbit(sliced), np.signbit(gathered))
