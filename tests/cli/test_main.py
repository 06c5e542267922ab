"""The command line as a user meets it: real processes, exit codes, files on disk."""

import csv
import json
import os
import subprocess
import sys
import tomllib

import numpy as np
import pytest
import tomli_w

from unimarch.config.presets import load_preset
from unimarch.study.output import load_result


def unimarch(*args, cwd=None):
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    return subprocess.run(
        [sys.executable, "-m", "unimarch", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=env,
        timeout=300,
    )


@pytest.fixture
def short_scenario(tmp_path):
    data = load_preset("paper-4.1").to_dict()
    data["simulation"]["t_final"] = 3.0
    data["simulation"]["output_dt"] = 0.01
    file = tmp_path / "short.toml"
    file.write_text(tomli_w.dumps(data))
    return file


def test_run_writes_the_three_files(short_scenario, tmp_path):
    out = tmp_path / "run"
    proc = unimarch("run", short_scenario, "--out", out, "--timeseries", "--no-plots")
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    for key in ("J_integral", "J_normalized", "time_in_eta4", "final_formation_error"):
        assert key in metrics
    assert len(metrics["time_in_eta4"]) == 3
    with (out / "timeseries.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == ["t", "robot", "x", "y", "xi", "theta", "u", "w", "mode", "ex", "ey"]
    assert len(rows) == 301 * 3
    assert {r["mode"] for r in rows} == {"eta1", "eta4"}
    assert [r["robot"] for r in rows[:3]] == ["1", "2", "3"]
    assert float(rows[0]["x"]) == -0.63 and rows[0]["mode"] == "eta4"
    # the resolved scenario re-runs as is, to the same numbers
    again = tmp_path / "again"
    proc = unimarch("run", out / "scenario.toml", "--out", again, "--no-plots")  # figures: the next test
    assert proc.returncode == 0, proc.stderr
    assert json.loads((again / "metrics.json").read_text()) == metrics
    # without --timeseries no CSV: result.npz holds the same trajectories (the CSV's numbers, to its 12 digits)
    assert not (again / "timeseries.csv").exists()
    saved = load_result(again / "result.npz")
    assert saved.states.shape == (301, 3, 4)
    csv_states = np.array([[float(r[c]) for c in ("x", "y", "xi", "theta")] for r in rows]).reshape(301, 3, 4)
    np.testing.assert_allclose(csv_states, saved.states, rtol=1e-11, atol=1e-12)
    csv_inputs = np.array([[float(r["u"]), float(r["w"])] for r in rows]).reshape(301, 3, 2)
    np.testing.assert_allclose(csv_inputs, saved.inputs, rtol=1e-11, atol=1e-12)


def test_run_without_arguments_runs_paper_41_with_eta1(tmp_path):
    proc = unimarch("run", "--set", "simulation.t_final=1.0", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    (run_dir,) = (tmp_path / "results").iterdir()
    assert run_dir.name.startswith("paper-4.1-eta1-")
    scenario = tomllib.loads((run_dir / "scenario.toml").read_text())
    assert scenario["name"] == "paper-4.1" and scenario["controller"]["law"] == "eta1"


def test_json_override_and_law(short_scenario, tmp_path):
    proc = unimarch(
        "run",
        short_scenario,
        "--law",
        "eta3",
        "--set",
        "controller.k0=4",
        "--out",
        tmp_path / "o",
        "--json",
        "--no-plots",
    )
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads(proc.stdout)
    assert metrics["law"] == "eta3"
    scenario = tomllib.loads((tmp_path / "o" / "scenario.toml").read_text())
    assert scenario["controller"]["k0"] == 4 and scenario["controller"]["law"] == "eta3"


def test_existing_output_is_kept_without_force(short_scenario, tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    proc = unimarch("run", short_scenario, "--out", out)
    assert proc.returncode == 2
    assert "exists" in proc.stderr and "--force" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert (out / "keep.txt").read_text() == "mine"
    proc = unimarch("run", short_scenario, "--out", out, "--force", "--no-plots")
    assert proc.returncode == 0, proc.stderr
    assert not (out / "keep.txt").exists() and (out / "metrics.json").exists()


def test_bad_scenario_one_line_exit_2_traceback_only_with_debug(short_scenario, tmp_path):
    text = short_scenario.read_text().replace("k0 = 5.0", "k0 = -5.0")
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    proc = unimarch("run", bad, "--out", tmp_path / "x")
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "controller.k0 must be > 0" in lines[0] and "got -5.0" in lines[0]
    assert "Traceback" not in proc.stderr and not (tmp_path / "x").exists()
    proc = unimarch("--debug", "run", bad, "--out", tmp_path / "x")
    assert proc.returncode != 0 and "Traceback" in proc.stderr


def test_failed_run_exit_1_leaves_nothing(short_scenario, tmp_path):
    out = tmp_path / "diverge"
    proc = unimarch(
        "run",
        short_scenario,
        "--out",
        out,
        "--set",
        "controller.k0=-400",
        "--set",
        "controller.allow_unstable=true",
        "--set",
        "controller.k1=-40",
        "--set",
        "simulation.method='sampled'",
    )
    assert proc.returncode == 1
    assert "diverged" in proc.stderr and "Traceback" not in proc.stderr
    assert not out.exists() and not [p for p in tmp_path.iterdir() if p.name.startswith(".diverge")]


@pytest.mark.parametrize(
    "args,match",
    [
        (["run", "--preset", "paper-41"], "did you mean 'paper-4.1'"),
        (["run", "--set", "controller.k0"], "--set expects KEY=VALUE"),
        (["run", "--set", "controler.k0=1"], "did you mean 'controller.k0'"),
        (["run", "nonexistent.toml"], "cannot read scenario file"),
        (["run", "--law", "eta9"], "Invalid value for '--law'"),
    ],
)
def test_bad_arguments(args, match, tmp_path):
    proc = unimarch(*args, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert match in proc.stderr and "Traceback" not in proc.stderr


def test_presets_command():
    proc = unimarch("presets")
    assert proc.returncode == 0 and "paper-4.1" in proc.stdout and "paper-4.3" in proc.stdout
    shown = unimarch("presets", "--show", "paper-4.3")
    assert tomllib.loads(shown.stdout)["controller"]["law"] == "eta2"


def test_single_robot_and_directory_permissions(tmp_path):
    data = load_preset("paper-4.1").to_dict()
    data["formation"]["offsets"] = []
    data["robots"] = data["robots"][-1:]
    data["simulation"]["t_final"] = 2.0
    file = tmp_path / "one.toml"
    file.write_text(tomli_w.dumps(data))
    out = tmp_path / "one"
    proc = unimarch("run", file, "--out", out, "--no-plots", "--json")
    assert proc.returncode == 0, proc.stderr
    assert len(json.loads(proc.stdout)["time_in_eta4"]) == 1
    assert (out.stat().st_mode & 0o777) == (0o777 & ~_umask())


def _umask():
    old = os.umask(0)
    os.umask(old)
    return old
