"""One metrics vocabulary: the keys of compute_metrics, described beside it in unimarch.sim.metrics; reports take
their descriptions as an argument (no module state a command could change for the next one)."""

from __future__ import annotations

from unimarch.config.presets import load_preset
from unimarch.sim.metrics import METRIC_DESCRIPTIONS, compute_metrics


def test_every_metric_of_a_run_is_described():
    sc = load_preset("paper-4.3").with_overrides([("simulation.t_final", 0.2), ("simulation.engine", "numpy")])
    metrics = compute_metrics(sc.run(), sc.robot)
    assert "peak_wheel_speed_right" in metrics
    assert set(metrics) <= set(METRIC_DESCRIPTIONS)


def test_the_metrics_table_takes_its_descriptions_as_an_argument():
    from unimarch.viz.html import metrics_table

    metrics = {"J_integral": 1.0, "live_ticks": 3}
    default = metrics_table(metrics)
    assert "compared with the paper" in default
    given = metrics_table(metrics, descriptions={"live_ticks": "control ticks computed"})
    assert "control ticks computed" in given and "compared with the paper" not in given
    assert metrics_table(metrics) == default and "live_ticks" not in METRIC_DESCRIPTIONS
