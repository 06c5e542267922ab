"""Scenario sections of the testbed ([measurement], [command], robot limits and preset) and the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from unimarch.cli.main import cli
from unimarch.config.presets import load_preset
from unimarch.config.scenario import Scenario, load_scenario
from unimarch.errors import ScenarioError
from unimarch.sim.testbed import ROBOT_PRESETS
from unimarch.sim.testbed_loop import TestbedResult

SHORT = 0.6


@pytest.fixture(scope="module")
def testbed_scenario():
    return load_preset("paper-4.3-testbed").with_override("simulation.t_final", SHORT)


def edited(scenario: Scenario, section: str, **values) -> dict:
    data = scenario.to_dict()
    data.setdefault(section, {}).update(values)
    return data


def test_preset_loads_with_the_papers_timing_and_the_assumed_robot(testbed_scenario):
    tb = testbed_scenario.testbed
    assert tb is not None
    assert testbed_scenario.simulation.control_period == 0.02  # paper: 20 ms
    assert tb.measurement.camera_rate == 64.0  # paper: 64 frames/s
    ysr = ROBOT_PRESETS["ysr-a-assumed"]
    assert (tb.robot.wheel_radius, tb.robot.axle_length) == (ysr.wheel_radius, ysr.axle_length)
    assert tb.limits.max_wheel_speed == ysr.max_wheel_speed
    assert tb.seed == 1


def test_preset_file_is_the_shipped_one(testbed_scenario):
    from_file = load_scenario(Path(__file__).parents[2] / "scenarios" / "paper-4.3-testbed.toml")
    assert from_file.testbed == load_preset("paper-4.3-testbed").testbed


def test_round_trip_keeps_the_testbed(testbed_scenario):
    again = Scenario.from_dict(testbed_scenario.to_dict())
    assert again.testbed == testbed_scenario.testbed


def test_ideal_scenarios_are_unchanged_by_the_new_schema():
    sc = load_preset("paper-4.3")
    assert sc.testbed is None
    data = sc.to_dict()
    assert "measurement" not in data and "command" not in data
    assert "seed" not in data["simulation"] and "min_dwell" not in data["controller"]


def test_ideal_of_a_testbed_scenario_drops_every_realism_key(testbed_scenario):
    ideal = testbed_scenario.ideal()
    assert ideal.testbed is None
    assert ideal.robot == testbed_scenario.robot  # geometry kept for wheel-speed metrics


def test_zeroed_testbed_scenario_equals_its_ideal_run(testbed_scenario):
    data = testbed_scenario.to_dict()
    data["measurement"] = {}
    data["command"] = {}
    data["robot"] = {"preset": "ysr-a-assumed", "max_wheel_speed": 1e9}
    zero = Scenario.from_dict(data)
    real, ideal = zero.run(), zero.ideal().run()
    assert isinstance(real, TestbedResult)
    np.testing.assert_allclose(real.states, ideal.states, rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    ("section", "key", "hint"),
    [
        ("measurement", "sigmax", "sigma_x"),
        ("measurement", "latancy", "latency"),
        ("command", "wheel_lagg", "wheel_lag"),
        ("robot", "max_wheel_sped", "max_wheel_speed"),
    ],
)
def test_unknown_keys_fail_with_did_you_mean(testbed_scenario, section, key, hint):
    with pytest.raises(ScenarioError, match=f"unknown key '{section}.{key}'; did you mean '{hint}'"):
        Scenario.from_dict(edited(testbed_scenario, section, **{key: 1.0}))


@pytest.mark.parametrize(
    ("section", "key", "value", "match"),
    [
        ("measurement", "latency", -0.01, r"measurement\.latency must be >= 0; got -0\.01"),
        ("measurement", "latency", "soon", r"measurement\.latency must be a number; got 'soon'"),
        ("measurement", "drop_probability", 1.5, r"measurement\.drop_probability must be a probability"),
        ("measurement", "compensation", "predikt", r"did you mean 'predict'"),
        ("command", "on_loss", "halt", r"command\.on_loss must be one of 'hold', 'stop'"),
        ("robot", "preset", "ysr-a-asumed", r"did you mean 'ysr-a-assumed'"),
        ("robot", "max_wheel_speed", 0, r"robot\.max_wheel_speed must be > 0"),
        ("simulation", "seed", 1.5, r"simulation\.seed must be int; got 1\.5"),
        # the robot preset's own wheel limit is not listed: outside sampled it is not asked for
        (
            "simulation",
            "method",
            "continuous",
            r"testbed options \(\[measurement\], \[command\], "
            r"simulation\.seed\).*simulation\.method = 'sampled'",
        ),
    ],
)
def test_bad_values_fail_with_one_line(testbed_scenario, section, key, value, match):
    with pytest.raises(ScenarioError, match=match) as info:
        Scenario.from_dict(edited(testbed_scenario, section, **{key: value}))
    assert "\n" not in str(info.value)


def test_robot_needs_geometry_or_preset(testbed_scenario):
    data = testbed_scenario.to_dict()
    data["robot"] = {"axle_length": 0.07}
    with pytest.raises(
        ScenarioError,
        match=r"robot\.axle_length is not a robot yet: \[robot\] needs the wheel "
        r"geometry too, robot\.wheel_radius \(metres\), or robot\.preset",
    ):
        Scenario.from_dict(data)


def test_explicit_robot_keys_override_the_preset(testbed_scenario):
    data = edited(testbed_scenario, "robot", preset="e-puck", max_wheel_speed=3.0)
    tb = Scenario.from_dict(data).testbed
    assert tb.limits.max_wheel_speed == 3.0
    assert tb.robot.wheel_radius == ROBOT_PRESETS["e-puck"].wheel_radius


def test_min_dwell_needs_the_sampled_loop():
    data = load_preset("paper-4.1").to_dict()
    data["controller"]["min_dwell"] = 0.1
    match = r"testbed options \(controller\.min_dwell\).*simulation\.method = 'sampled'"
    with pytest.raises(ScenarioError, match=match):
        Scenario.from_dict(data)


def test_a_lab_changes_noise_and_sees_it_in_the_metrics(testbed_scenario):
    from unimarch.sim.testbed_loop import testbed_metrics

    quiet = testbed_scenario.with_override("measurement.sigma_theta", 0.0)
    loud = testbed_scenario.with_override("measurement.sigma_theta", 0.2)
    ideal = testbed_scenario.ideal().run()
    m_quiet, m_loud = testbed_metrics(quiet.run(), ideal), testbed_metrics(loud.run(), ideal)
    assert m_loud["J_integral"] != m_quiet["J_integral"]
    assert m_loud["max_deviation_from_ideal"] > m_quiet["max_deviation_from_ideal"]


def test_cli_run_writes_testbed_metrics(tmp_path):
    out = tmp_path / "run"
    args = ["run", "--preset", "paper-4.3-testbed", "--set", f"simulation.t_final={SHORT}", "--out", str(out)]
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 0, result.output
    metrics = json.loads((out / "metrics.json").read_text())
    tb = metrics["testbed"]
    for key in (
        "saturated_samples",
        "saturated_share",
        "mode_switches",
        "J_integral",
        "J_integral_ideal",
        "final_formation_error",
        "final_formation_error_ideal",
        "peak_wheel_speed_right",
        "peak_wheel_speed_left",
        "max_xi_mismatch",
    ):
        assert key in tb, key
    assert "testbed: J_integral" in result.output
    assert metrics["peak_wheel_speed_right"] == tb["peak_wheel_speed_right"]  # realised, within the limit
    peak = max(tb["peak_wheel_speed_right"] + tb["peak_wheel_speed_left"])
    assert peak <= tb["max_wheel_speed"] * (1 + 1e-12)


def test_cli_bad_testbed_value_exits_2(tmp_path):
    args = ["run", "--preset", "paper-4.3-testbed", "--set", "measurement.latency=-1", "--out", str(tmp_path / "x")]
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 2
    assert "measurement.latency must be >= 0" in result.output


def test_override_adds_a_missing_testbed_section():
    sc = load_preset("paper-4.3").with_override("measurement.latency", 0.04)
    assert sc.testbed is not None and sc.testbed.measurement.latency == 0.04
    with pytest.raises(ScenarioError, match=r"unknown key 'measurement\.latencyy'; did you mean 'latency'"):
        load_preset("paper-4.3").with_override("measurement.latencyy", 0.04)


@pytest.mark.parametrize("method", ["rk4", "continuous"])
def test_a_robot_preset_gives_its_geometry_and_footprint_to_every_method(method):
    """A preset's own max_wheel_speed is the testbed's (sampled) and the same saturation under rk4 and
    continuous (tests/sim/test_testbed_wheel_limit.py); its wheels and radius reach every method (new-user reviews)."""
    from unimarch.sim.metrics import compute_metrics

    sc = load_preset("paper-4.1").with_overrides(
        [("robot.preset", "e-puck"), ("simulation.method", method), ("simulation.t_final", 1.0)]
    )
    assert sc.testbed is None and sc.robot.radius == ROBOT_PRESETS["e-puck"].radius
    assert sc.wheel_limit.max_wheel_speed == ROBOT_PRESETS["e-puck"].max_wheel_speed
    assert compute_metrics(sc.run(), sc.robot)["proximity"]["contact"] is False
    assert sc.with_override("robot.max_wheel_speed", 5.0).wheel_limit.max_wheel_speed == 5.0
    sampled = sc.with_override("simulation.method", "sampled")
    assert sampled.testbed is not None
    assert sampled.testbed.limits.max_wheel_speed == ROBOT_PRESETS["e-puck"].max_wheel_speed
