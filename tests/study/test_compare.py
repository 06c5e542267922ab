"""``unimarch compare``: the directory it writes, paired runs, the verdicts, testbeds, Dask, and bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from unimarch.cli.main import cli
from unimarch.config.presets import load_preset
from unimarch.errors import InputError
from unimarch.study.compare import METRICS, ComparePlan, compare_run, run_compare, summarise_runs


def _plan(preset="paper-4.1", laws=("eta1", "frontpoint", "tracking"), runs=1, t_final=2.0, **kw):
    sc = load_preset(preset).with_overrides([("simulation.method", "sampled"), ("simulation.t_final", t_final)])
    perturb = {"xy": 0.02, "xi": 0.0, "theta": 0.05} if runs > 1 else {"xy": 0.0, "xi": 0.0, "theta": 0.0}
    return ComparePlan(base=sc.to_dict(), laws=laws, runs=runs, seed=3, perturb=perturb, **kw)


def test_compare_writes_one_directory_with_the_table_figures_and_one_sentence_per_metric(tmp_path):
    out = tmp_path / "cmp"
    res = CliRunner().invoke(
        cli,
        [
            "compare",
            "paper-4.1",
            "--laws",
            "eta1,frontpoint,tracking",
            "--set",
            "simulation.method=sampled",
            "--set",
            "simulation.t_final=2",
            "--out",
            str(out),
        ],
    )
    assert res.exit_code == 0, res.output
    for name in (
        "compare.json",
        "table.csv",
        "runs.csv",
        "report.html",
        "errors.png",
        "orientation.png",
        "scenario.toml",
    ):
        assert (out / name).is_file(), name
    data = json.loads((out / "compare.json").read_text())
    assert list(data["verdicts"]) == [k for k, _, _ in METRICS]
    assert all(v["sentence"].endswith(".") for v in data["verdicts"].values())
    assert data["laws"]["frontpoint"]["information"]["follower"] == sorted(
        ["state", "offset", "weight", "pred_front_point", "path_velocity"]
    )
    assert data["laws"]["tracking"]["time_in_eta4"]["median"] == 0.0  # the baselines have no eta4
    html = (out / "report.html").read_text()
    assert "Which law wins" in html and "data:image/png;base64" in html
    assert len((out / "table.csv").read_text().splitlines()) == 4  # header + 3 laws


def test_replicates_start_from_the_same_state_for_every_law_and_differ_between_replicates():
    plan = _plan(runs=2, t_final=0.5)
    rows = [compare_run(plan.to_json(), law, r) for law in plan.laws for r in range(2)]
    start = {(r["law"], r["replicate"]): r["series"]["error"][0] for r in rows}  # e(0) depends on x0 only
    for r in range(2):
        assert len({start[(law, r)] for law in plan.laws}) == 1
    assert start[("eta1", 0)] != start[("eta1", 1)]


def test_the_verdict_names_the_winner_its_margin_ties_and_the_paired_win_share():
    plan = _plan(laws=("eta1", "eta2", "frontpoint"), runs=3, t_final=0.5)
    J = {"eta1": [1.0, 2.0, 3.0], "eta2": [0.5, 2.5, 4.0], "frontpoint": [1.0, 2.0, 3.0]}
    rows = []
    for law, values in J.items():
        for r, v in enumerate(values):
            row = {"law": law, "replicate": r, "status": "ok", **{k: 0.0 for k, _, _ in METRICS}}
            row["J_integral"] = v
            row["min_distance"] = 0.1 * (r + 1) * (2.0 if law == "eta2" else 1.0)
            rows.append(row)
    s = summarise_runs(plan, rows)
    j = s["verdicts"]["J_integral"]
    assert j["tied"] == ["eta1", "frontpoint"] and j["runner_up"] == "eta2" and j["winner"] is None
    assert "0.5 m s better than eta2 (2.5 m s, 20 % lower)" in j["sentence"]
    assert j["paired_win_fraction"] == pytest.approx(2 / 3)  # eta1 beats eta2 in runs 1 and 2
    d = s["verdicts"]["min_distance"]
    assert d["winner"] == "eta2" and d["paired_win_fraction"] == 1.0  # higher is better
    assert s["verdicts"]["peak_wheel_speed"]["sentence"].startswith("peak wheel speed: every law gives 0")
    assert s["laws"]["eta2"]["J_integral"] == {"median": 2.5, "p05": 0.5, "p95": 4.0}


def test_compare_runs_a_testbed_scenario_and_counts_the_time_at_the_wheel_limit(tmp_path):
    plan = _plan("paper-4.3-testbed", laws=("eta2", "frontpoint"), t_final=1.0)
    summary = run_compare(plan, tmp_path / "tb", figures=False)
    for law in plan.laws:
        at = summary["laws"][law]["time_at_wheel_limit"]["median"]
        assert at is not None and 0.0 < at <= 1.0 + 1e-9  # both saturate: Sec. 4.3's gains are brisk
        assert summary["laws"][law]["diverged"] == 0
        assert summary["laws"][law]["peak_wheel_speed"]["median"] <= 40.0 + 1e-9  # realised: within the limit


def test_a_failure_while_writing_leaves_nothing_behind(tmp_path, monkeypatch):
    import unimarch.viz.compare_report as report

    def broken(directory, result):
        raise RuntimeError("disk full")

    monkeypatch.setattr(report, "write_compare_report", broken)
    with pytest.raises(RuntimeError):
        run_compare(_plan(laws=("eta1",), t_final=0.5), tmp_path / "cmp", figures=False)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "args, message",
    [
        (["--laws", "eta1,eta4"], "--laws: 'eta4' is not a law"),
        (["--laws", "eta1,eta1"], "--laws names a law twice"),
        (["--runs", "0"], "--runs must be a whole number >= 1"),
        (["--scheduler", "not an address"], "--scheduler must be a Dask scheduler address"),
        (["--orientation-tol", "0"], "--orientation-tol must be > 0"),
        (["--set", "controller.lookahead=-1"], "controller.lookahead must be > 0"),
    ],
)
def test_bad_input_exits_2_with_one_line(tmp_path, args, message):
    res = CliRunner().invoke(cli, ["compare", "paper-4.1", "--out", str(tmp_path / "x"), *args])
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.output.splitlines() if ln.startswith("error")]
    assert len(lines) == 1 and message in lines[0], res.output
    assert not (tmp_path / "x").exists()


def test_an_existing_output_directory_is_refused_before_any_work(tmp_path):
    (tmp_path / "x").mkdir()
    res = CliRunner().invoke(cli, ["compare", "paper-4.1", "--out", str(tmp_path / "x")])
    assert res.exit_code == 2 and "exists" in res.output


def test_the_plan_refuses_unknown_laws_in_python_too():
    with pytest.raises(InputError, match="did you mean 'eta1'"):
        _plan(laws=("eta11",))


@pytest.mark.slow
def test_dask_gives_the_same_rows_as_the_local_run(tmp_path):
    distributed = pytest.importorskip("distributed")
    plan = _plan(laws=("eta1", "frontpoint"), runs=2, t_final=0.5)
    local = run_compare(plan, tmp_path / "local", figures=False)
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, protocol="tcp", host="127.0.0.1", dashboard_address=None
    ) as cluster:
        remote = run_compare(plan, tmp_path / "dask", figures=False, scheduler=cluster.scheduler_address)
    assert remote["runs"] == local["runs"]
    assert np.isfinite(local["laws"]["eta1"]["J_integral"]["median"])


def test_a_diverged_run_is_counted_and_left_out_of_the_medians():
    plan = _plan(laws=("eta1", "tracking"), runs=2, t_final=0.5)
    rows = [
        {"law": law, "replicate": r, "status": "ok", **{k: float(r + 1) for k, _, _ in METRICS}}
        for law in plan.laws
        for r in range(2)
    ]
    rows[3] = {"law": "tracking", "replicate": 1, "status": "diverged", **{k: None for k, _, _ in METRICS}}
    s = summarise_runs(plan, rows)
    assert s["laws"]["tracking"]["diverged"] == 1 and s["laws"]["eta1"]["diverged"] == 0
    assert s["laws"]["tracking"]["J_integral"]["median"] == 1.0 and s["laws"]["eta1"]["J_integral"]["median"] == 1.5


@pytest.mark.slow
def test_compare_runs_on_the_physics_plant():
    pytest.importorskip("mujoco")
    sc = load_preset("paper-4.1").with_overrides(
        [("simulation.method", "physics"), ("simulation.t_final", 1.0), ("robot", {"preset": "ysr-a-assumed"})]
    )
    plan = ComparePlan(base=sc.to_dict(), laws=("eta1", "frontpoint", "tracking"))
    for law in plan.laws:
        row = compare_run(plan.to_json(), law, 0)
        assert row["status"] == "ok" and np.isfinite(row["J_integral"]) and row["peak_wheel_speed"] <= 40.0 + 1e-9
        assert row["time_at_wheel_limit"] is not None
