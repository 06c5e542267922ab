"""One study-level run: the Python API, ``unimarch run`` and the sweep report the same metrics, the testbed's
comparison with the ideal run included (it was once added by ``cli/run.py`` alone)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from unimarch.cli.main import cli
from unimarch.config.presets import load_preset
from unimarch.sim.metrics import compute_metrics
from unimarch.study.run import run_metrics, run_scenario

SHORT = [("simulation.t_final", 0.4)]


def test_python_api_gives_the_metrics_of_unimarch_run(tmp_path):
    sc = load_preset("paper-4.3-testbed").with_overrides(SHORT)
    run = run_scenario(sc)
    assert "testbed" in run.metrics and run.metrics["testbed"]["J_integral_ideal"] > 0
    # the realised wheel peaks replace compute_metrics' (realised speed, commanded turn rate)
    assert run.metrics["peak_wheel_speed_right"] == run.metrics["testbed"]["peak_wheel_speed_right"]
    res = CliRunner().invoke(
        cli,
        [
            "run",
            "--preset",
            "paper-4.3-testbed",
            "--set",
            "simulation.t_final=0.4",
            "--no-plots",
            "--json",
            "--out",
            str(tmp_path / "r"),
        ],
    )
    assert res.exit_code == 0, res.output
    assert json.loads((tmp_path / "r" / "metrics.json").read_text()) == json.loads(json.dumps(run.metrics))


def test_without_a_testbed_the_run_is_compute_metrics():
    sc = load_preset("paper-4.3").with_overrides([*SHORT, ("simulation.engine", "numpy")])
    run = run_scenario(sc)
    assert run.metrics == compute_metrics(sc.run(), sc.robot)
    assert run_metrics(sc, run.result) == run.metrics


def test_a_given_start_and_testbed_seed_are_the_runs():
    sc = load_preset("paper-4.3-testbed").with_overrides(SHORT)
    x0 = sc.initial_state + 0.01
    a = run_scenario(sc, initial_state=x0, testbed_seed=5, compare=False)
    b = run_scenario(sc, initial_state=x0, testbed_seed=5, compare=False)
    c = run_scenario(sc, initial_state=x0, testbed_seed=6, compare=False)
    assert "testbed" not in a.metrics
    assert np.array_equal(a.result.states, b.result.states) and not np.array_equal(a.result.states, c.result.states)
    assert np.allclose(a.result.states[0], x0, atol=0.05)


@pytest.mark.parametrize("module", ["analyze", "animate", "live", "plot", "presets", "reproduce", "run", "sweep"])
def test_command_modules_do_not_import_each_other(module):
    import ast
    from pathlib import Path

    import unimarch.cli as pkg

    source = (Path(pkg.__file__).parent / f"{module}.py").read_text()
    commands = {"analyze", "animate", "live", "plot", "presets", "reproduce", "run", "sweep", "main"}
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom) and node.level == 1:
            assert (node.module or "") not in commands, f"cli/{module}.py imports cli/{node.module}.py"


def test_a_live_runs_simulated_counterpart_has_the_same_plant():
    """A live run on emulated MuJoCo bodies is compared with the physics simulation, not with unicycles."""
    from unimarch.study.run import simulated_counterpart

    pytest.importorskip("mujoco")
    unicycles = load_preset("paper-4.3-live")
    bodies = unicycles.with_override("simulation.method", "physics")
    assert simulated_counterpart(unicycles, 3.0).simulation.method == "sampled"
    twin = simulated_counterpart(bodies, 3.0)
    assert twin.simulation.method == "physics" and twin.physics is not None
    assert twin.simulation.t_final == 3.0 and twin.simulation.output_dt == unicycles.simulation.control_period
