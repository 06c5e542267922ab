"""A live run is scored as every run is: :func:`unimarch.live.score.read_run` turns a bag into a result and
:func:`unimarch.study.run.live_run` gives it :func:`~unimarch.study.run.run_metrics`, the ``live_*``
statistics and the simulated counterpart; ``unimarch live score`` goes through the same two (``live``
itself never imports ``study``: ``tests/test_layers.py``).

The oracle: a bag written from the sampled-data simulation that ``live_run`` compares with (its exact
states as ground truth on the control grid, its speeds and turn rates as commands) is that run, so its J
is the simulation's (to the quadrature) and ``live_J_ratio`` is 1.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

pytest.importorskip("rosbags")
pytest.importorskip("mcap_ros2.decoder")

from unimarch.cli.main import cli  # noqa: E402
from unimarch.config.presets import load_preset  # noqa: E402
from unimarch.live.bag import BagWriter  # noqa: E402
from unimarch.live.cdr import ODOM_TWIST, Codec, encode_time, quaternion_from_yaw  # noqa: E402
from unimarch.live.score import read_run  # noqa: E402
from unimarch.live.settings import live_settings  # noqa: E402
from unimarch.study.run import live_run, run_metrics, run_scenario, simulated_counterpart  # noqa: E402

T_FINAL = 1.0
START_NS = 1_767_000_000 * 10**9


def write_bag(path, scenario, settings, sim) -> None:
    """``sim``'s states as ground truth and its (xi, w) as commands, stamped on the control grid."""
    bag = BagWriter(path)
    start = bag.add(settings.start_topic, "builtin_interfaces/msg/Time", reliable=True, transient_local=True)
    bag.write(start, START_NS, encode_time(START_NS))
    odom = Codec("nav_msgs/msg/Odometry", ("world", "base_link"))
    command = (
        Codec(settings.command_msg, ("base_link",))
        if settings.command_msg.endswith("Stamped")
        else Codec(settings.command_msg, ())
    )
    for k in range(sim.n):
        truth = bag.add(settings.topics("truth", k), "nav_msgs/msg/Odometry", reliable=False)
        cmd = bag.add(settings.topics("command", k), settings.command_msg, reliable=False)
        for j, t in enumerate(sim.t):
            stamp = START_NS + int(round(t * 1e9))
            x, y, xi, theta = sim.states[j, k]
            vals = np.zeros(85)
            vals[:7] = (x, y, 0.0, *quaternion_from_yaw(theta))
            vals[ODOM_TWIST] = xi
            bag.write(truth, stamp, odom.encode(stamp, vals))
            bag.write(cmd, stamp, command.encode(stamp, (xi, 0.0, 0.0, 0.0, 0.0, sim.inputs[j, k, 1])))
    bag.close()


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    scenario = load_preset("paper-4.3-live").with_override("simulation.t_final", T_FINAL)
    settings = live_settings(scenario)
    sim = run_scenario(simulated_counterpart(scenario, T_FINAL), compare=False)
    bag = tmp_path_factory.mktemp("score") / "bag"
    write_bag(bag, scenario, settings, sim.result)
    return scenario, settings, sim, bag


def test_a_bag_of_the_simulated_counterpart_scores_as_that_run(recorded):
    scenario, settings, sim, bag = recorded
    result, stats, _ = read_run(bag, scenario, settings)
    assert np.allclose(result.states, sim.result.states, rtol=0, atol=1e-12)
    run = live_run(scenario, result, stats)
    # the metrics of every run, then the live statistics, then the counterpart
    alone = run_metrics(scenario, result, compare=False)
    assert list(run.metrics)[: len(alone)] == list(alone)
    assert {k: run.metrics[k] for k in alone} == alone
    assert all(key in run.metrics for key in stats)
    assert run.metrics["live_J_integral_simulated"] == sim.metrics["J_integral"]
    # the same states; J from the 20 ms grid vs the sampled method's own finer points differs by 3e-5 here,
    # a wrong counterpart by far more (measured: one tick shorter 1.5e-2, without the testbed 4e-2, rk4 0.1)
    assert run.metrics["live_J_ratio"] == pytest.approx(1.0, abs=1e-4)
    assert run.metrics["live_final_formation_error_simulated"] == sim.metrics["final_formation_error"]


def test_unimarch_live_score_writes_the_study_runs_metrics(recorded, tmp_path):
    scenario, settings, _, bag = recorded
    result, stats, _ = read_run(bag, scenario, settings)
    expected = json.loads(json.dumps(live_run(scenario, result, stats).metrics))
    res = CliRunner().invoke(
        cli,
        [
            "live",
            "score",
            str(bag),
            "--preset",
            "paper-4.3-live",
            "--set",
            f"simulation.t_final={T_FINAL}",
            "--no-plots",
            "--json",
            "--out",
            str(tmp_path / "s"),
        ],
    )
    assert res.exit_code == 0, res.output
    assert json.loads((tmp_path / "s" / "metrics.json").read_text()) == expected
