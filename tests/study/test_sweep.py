"""`unimarch sweep`: run ids and seeds, Parquet output, resume after an interrupt, Dask, CLI errors.

Oracles: each sweep row is recomputed independently with `simulate` (numpy reference) + `compute_metrics`;
a resumed sweep is compared with an uninterrupted one; the Dask run with the local run.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("numba")
pq = pytest.importorskip("pyarrow.parquet")

from unimarch.config.presets import load_preset  # noqa: E402
from unimarch.errors import InputError  # noqa: E402
from unimarch.sim.metrics import compute_metrics  # noqa: E402
from unimarch.sim.simulate import simulate  # noqa: E402
from unimarch.study.sweep import SweepPlan, parse_vary, perturbed_state, run_sweep, scenario_for  # noqa: E402


def _plan(**kw) -> SweepPlan:
    base = load_preset("paper-4.1").with_override("simulation.t_final", 1.0).with_override("simulation.dt", 0.01)
    args = {
        "base": base.to_dict(),
        "varies": (parse_vary("controller.k0=2,8"),),
        "runs": 3,
        "seed": 7,
        "perturb": {"xy": 0.02, "xi": 0.0, "theta": 0.1},
        "chunk_size": 2,
    }
    args.update(kw)
    return SweepPlan(**args)


def _rows(path):
    return pq.read_table(path).to_pylist()


def test_parse_vary_ranges_lists_and_errors():
    assert parse_vary("controller.k0=1:10:10").values == tuple(float(x) for x in range(1, 11))
    assert parse_vary("controller.delta=0.01:1:3:log").values == pytest.approx((0.01, 0.1, 1.0))
    assert parse_vary("controller.law=eta1,eta3").values == ("eta1", "eta3")
    for bad in ("controller.k0", "controller.k0=1:2", "controller.k0=1:2:x", "k=0:1:3:log"):
        with pytest.raises(InputError, match="--vary"):
            parse_vary(bad)


def test_rows_match_independent_reference_runs(tmp_path):
    plan = _plan()
    run_sweep(plan, tmp_path / "s", progress=False, figures=False)
    rows = _rows(tmp_path / "s" / "runs.parquet")
    assert [r["run_id"] for r in rows] == list(range(6))
    assert [r["controller.k0"] for r in rows] == [2.0] * 3 + [8.0] * 3
    for r in rows:
        sc = load_preset("paper-4.1").with_override("simulation.t_final", 1.0).with_override("simulation.dt", 0.01)
        sc = sc.with_override("controller.k0", r["controller.k0"])
        rng = np.random.default_rng(np.random.SeedSequence(7, spawn_key=(r["run_id"],)))
        x0 = sc.initial_state + rng.standard_normal((3, 4)) * np.array([0.02, 0.02, 0.0, 0.1])
        res = simulate(sc.controller, sc.path, x0, 1.0, method="rk4", dt=0.01, engine="numpy")
        m = compute_metrics(res)
        assert r["J_integral"] == pytest.approx(m["J_integral"], rel=1e-9)
        assert r["final_formation_error"] == pytest.approx(m["final_formation_error"], rel=1e-7)
        assert r["time_in_eta4"] == pytest.approx(max(m["time_in_eta4"]), abs=1e-9)
        assert r["peak_abs_w"] == pytest.approx(max(m["peak_abs_w"]), rel=1e-8)
        assert r["converged"] == (m["final_formation_error"] < 0.01)
        assert r["status"] == "ok"
    # different replicates really are perturbed differently
    assert len({r["J_integral"] for r in rows}) == 6


def test_interrupted_sweep_resumes_without_redoing_finished_chunks(tmp_path, monkeypatch):
    plan = _plan()
    full = tmp_path / "full"
    run_sweep(plan, full, progress=False, figures=False)

    class Stop(Exception):
        pass

    def stop_after_two(first):
        if first >= 2:
            raise Stop

    part = tmp_path / "part"
    with pytest.raises(Stop):
        run_sweep(plan, part, progress=False, figures=False, on_chunk=stop_after_two)
    assert not (part / "runs.parquet").exists()
    assert len(pq.read_table(part / "runs.parquet.partial")) == 4  # the live view is readable
    import unimarch.study.sweep as sw

    computed = []
    real = sw.run_chunk
    monkeypatch.setattr(sw, "run_chunk", lambda pj, a, b, t=None: computed.append(a) or real(pj, a, b, t))
    run_sweep(plan, part, progress=False, figures=False)
    assert computed == [4]
    assert _rows(part / "runs.parquet") == _rows(full / "runs.parquet")
    computed.clear()
    run_sweep(plan, part, progress=False, figures=False)  # finished: nothing to do
    assert computed == []


def test_resume_refuses_a_different_sweep(tmp_path):
    run_sweep(_plan(), tmp_path / "s", progress=False, figures=False)
    with pytest.raises(InputError, match="holds a different sweep"):
        run_sweep(_plan(seed=8), tmp_path / "s", progress=False, figures=False)


@pytest.mark.parametrize("older", [1, 2])
def test_resume_refuses_a_sweep_of_an_older_runs_format(tmp_path, older):
    """A directory whose sweep.json predates the format key (format 1: no proximity columns) or holds format 2
    (the final error's column named final_error, not final_formation_error as in metrics.json)."""
    import json

    plan = _plan()
    run_sweep(plan, tmp_path / "s", progress=False, figures=False)
    old = plan.to_json()
    if older == 1:
        del old["runs_format"]
    else:
        old["runs_format"] = older
    (tmp_path / "s" / "sweep.json").write_text(json.dumps(old))
    with pytest.raises(InputError, match=f"runs.parquet format {older}, this version writes format 3.*--force"):
        run_sweep(plan, tmp_path / "s", progress=False, figures=False)
    run_sweep(plan, tmp_path / "s", force=True, progress=False, figures=False)  # --force redoes it


def test_summary_figures_and_heat_map(tmp_path):
    plan = _plan(varies=(parse_vary("controller.k0=2,8"), parse_vary("controller.k1=3:6:2")), runs=2)
    summary = run_sweep(plan, tmp_path / "s", progress=False)
    assert summary["runs"] == 8 and summary["grid_size"] == 4
    assert "figures/heatmap_J_controller.k0_controller.k1.png" in summary["figures"]
    for f in summary["figures"]:
        assert (tmp_path / "s" / f).stat().st_size > 1000
    saved = json.loads((tmp_path / "s" / "summary.json").read_text())
    g = saved["grid"][3]
    assert (g["controller.k0"], g["controller.k1"]) == (8.0, 6.0)
    J = [r["J_integral"] for r in _rows(tmp_path / "s" / "runs.parquet") if r["grid_index"] == 3]
    assert g["J_integral_median"] == pytest.approx(float(np.median(J)))


def test_varying_delta_keeps_the_single_threshold_rule():
    plan = _plan(varies=(parse_vary("controller.delta=0.01,0.05"),))
    sc = scenario_for(plan, 1)
    assert sc.controller.commutation.delta == sc.controller.commutation.delta_exit == 0.05


def test_seeds_are_per_run_and_order_free():
    plan = _plan()
    x0 = np.zeros((3, 4))
    a = perturbed_state(plan, x0, 5)
    b = perturbed_state(plan, x0, 5)
    c = perturbed_state(plan, x0, 4)
    np.testing.assert_array_equal(a[0], b[0])
    assert not np.array_equal(a[0], c[0]) and a[1] != c[1]


def test_dask_local_cluster_gives_identical_results(tmp_path):
    distributed = pytest.importorskip("distributed")
    plan = _plan()
    run_sweep(plan, tmp_path / "local", progress=False, figures=False)
    with distributed.LocalCluster(
        n_workers=1,
        threads_per_worker=1,
        processes=False,
        protocol="tcp",
        host="127.0.0.1",
        dashboard_address=None,
    ) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        run_sweep(plan, tmp_path / "dask", progress=False, figures=False, scheduler=cluster.scheduler_address)
    assert _rows(tmp_path / "dask" / "runs.parquet") == _rows(tmp_path / "local" / "runs.parquet")


def _cli(args):
    # click's standalone mode with stderr captured separately
    from click.testing import CliRunner

    from unimarch.cli.main import cli

    return CliRunner().invoke(cli, args)


def test_cli_sweep_end_to_end_and_bad_input(tmp_path):
    out = tmp_path / "cli"
    args = [
        "sweep",
        "paper-4.1",
        "--set",
        "simulation.t_final=0.5",
        "--set",
        "simulation.dt=0.01",
        "--vary",
        "controller.k0=1:10:3",
        "--runs",
        "2",
        "--seed",
        "1",
        "--out",
        str(out),
        "--quiet",
    ]
    assert _cli(args).exit_code == 0
    assert len(pq.read_table(out / "runs.parquet")) == 6
    assert (out / "figures" / "J_vs_controller.k0.png").exists()
    r = _cli(["sweep", "paper-4.1", "--vary", "controller.k00=1,2", "--out", str(tmp_path / "x"), "--quiet"])
    assert r.exit_code == 2
    assert "did you mean 'k0'" in r.stderr and r.stderr.count("\n") == 1
    r = _cli(["sweep", "paper-4.1", "--vary", "controller.k0=-1,2", "--out", str(tmp_path / "y")])
    assert r.exit_code == 2 and "controller.k0 must be > 0" in r.stderr
    r = _cli(["sweep", "paper-4.1", "--runs", "0", "--out", str(tmp_path / "z")])
    assert r.exit_code == 2 and "--runs must be" in r.stderr
    r = _cli(
        [
            "sweep",
            "paper-4.1",
            "--scheduler",
            "tcp://127.0.0.1:1",
            "--set",
            "simulation.t_final=0.1",
            "--out",
            str(tmp_path / "w"),
            "--quiet",
        ]
    )
    assert r.exit_code == 2 and "cannot connect" in r.stderr
    assert not (tmp_path / "w").exists()  # connected before anything was written


def test_testbed_scenario_runs_with_the_run_seed_as_noise_seed(tmp_path):
    import dataclasses

    base = load_preset("paper-4.3-testbed").with_override("simulation.t_final", 1.0)
    plan = SweepPlan(
        base=base.to_dict(), runs=2, seed=3, method="scenario", perturb={"xy": 0.0, "xi": 0.0, "theta": 0.0}
    )
    run_sweep(plan, tmp_path / "s", progress=False, figures=False)
    rows = _rows(tmp_path / "s" / "runs.parquet")
    assert rows[0]["run_seed"] != rows[1]["run_seed"]
    assert rows[0]["J_integral"] != rows[1]["J_integral"]  # same initial state, different noise
    for r in rows:
        tb = dataclasses.replace(base.testbed, seed=r["run_seed"])
        s = base.simulation
        res = simulate(
            base.controller,
            base.path,
            base.initial_state,
            s.t_final,
            method="sampled",
            control_period=s.control_period,
            output_dt=s.output_dt,
            testbed=tb,
        )
        assert r["J_integral"] == pytest.approx(compute_metrics(res)["J_integral"], rel=1e-12)


def test_plain_grid_runs_the_scenarios_own_initial_state(tmp_path):
    # --runs 1 and no --perturb-*: every grid point starts from the scenario's initial state, so its J is
    # the plain run's J (an independent simulate() call with the same override).
    import json
    import subprocess
    import sys

    import pyarrow.parquet as pq

    from unimarch.config.presets import load_preset
    from unimarch.sim.metrics import J_integral

    out = tmp_path / "grid"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "unimarch",
            "sweep",
            "paper-4.1",
            "--vary",
            "controller.k0=3,6",
            "--set",
            "simulation.t_final=3",
            "--out",
            str(out),
            "--no-figures",
            "--quiet",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    table = pq.read_table(out / "runs.parquet").to_pydict()
    for k0, j in zip(table["controller.k0"], table["J_integral"], strict=True):
        scenario = load_preset("paper-4.1").with_overrides(
            [("simulation.t_final", 3), ("controller.k0", k0), ("simulation.method", "rk4")]
        )
        assert j == pytest.approx(J_integral(scenario.run()), rel=1e-9)
    assert json.loads((out / "sweep.json").read_text())


@pytest.mark.parametrize("engine, method", [("numba", "rk4"), ("numba", "sampled"), ("numpy", "sampled")])
def test_rows_carry_the_proximity_of_independent_reference_runs(tmp_path, engine, method):
    """runs.parquet's proximity columns for the compiled batch and for the run-by-run numpy path, each row
    against simulate(engine="numpy") + compute_metrics with the scenario's robot. paper-4.3 drives R1 and
    R2 within 2 x radius; a larger spread of the start (k0 = 8) keeps some runs apart."""
    base = load_preset("paper-4.3").with_override("simulation.t_final", 2.0).with_override("simulation.dt", 0.005)
    assert base.robot is not None and base.robot.radius is not None
    plan = SweepPlan(
        base=base.to_dict(),
        varies=(parse_vary("controller.k0=2,8"),),
        runs=2,
        seed=3,
        perturb={"xy": 0.03, "xi": 0.0, "theta": 0.3},
        method=method,
        engine=engine,
        chunk_size=3,
    )
    run_sweep(plan, tmp_path / "s", progress=False, figures=False)
    rows = _rows(tmp_path / "s" / "runs.parquet")
    assert len(rows) == 4
    for r in rows:
        sc = scenario_for(plan, r["grid_index"])
        x0, _ = perturbed_state(plan, sc.initial_state, r["run_id"])
        s = sc.simulation
        res = simulate(
            sc.controller,
            sc.path,
            x0,
            s.t_final,
            method=method,
            dt=s.dt,
            control_period=s.control_period,
            output_dt=s.output_dt,
            engine="numpy",
        )
        m = compute_metrics(res, sc.robot)
        p = m["proximity"]
        assert r["min_distance"] == pytest.approx(p["min_distance"], rel=1e-9)
        assert r["min_distance_pair"] == "-".join(p["min_distance_pair"])
        assert r["min_distance_t"] == pytest.approx(p["min_distance_t"], abs=1e-12)
        assert r["time_in_contact"] == pytest.approx(p["time_in_contact"], rel=1e-9, abs=1e-12)
        if p["contact"]:
            assert r["first_contact_t"] == pytest.approx(p["first_contact_t"], abs=1e-12)
            assert r["first_contact_pair"] == "-".join(p["first_contact_pair"])
        else:
            assert r["first_contact_t"] is None and r["first_contact_pair"] is None
        assert r["max_formation_error"] == pytest.approx(m["max_formation_error"], rel=1e-9)
        assert r["settling_time_2pct"] == m["settling_time_2pct"]
    assert any(r["first_contact_t"] is not None for r in rows)


def test_the_summary_and_figures_carry_the_proximity(tmp_path):
    """Per grid point the closest approach over its runs and the share of runs that touch, counted from the rows;
    the closest-approach histogram; without a radius no touching share (not assessed)."""
    base = load_preset("paper-4.3").with_override("simulation.t_final", 2.0).with_override("simulation.dt", 0.005)
    plan = SweepPlan(
        base=base.to_dict(),
        varies=(parse_vary("controller.k0=2,8"),),
        runs=2,
        seed=3,
        perturb={"xy": 0.03, "xi": 0.0, "theta": 0.3},
        chunk_size=3,
    )
    summary = run_sweep(plan, tmp_path / "s", progress=False)
    rows = _rows(tmp_path / "s" / "runs.parquet")
    for g, point in enumerate(summary["grid"]):
        mine = [r for r in rows if r["grid_index"] == g]
        assert point["min_distance_min"] == min(r["min_distance"] for r in mine)
        assert point["touching_fraction"] == np.mean([r["first_contact_t"] is not None for r in mine])
    assert summary["touching_runs"] == sum(r["first_contact_t"] is not None for r in rows) > 0
    assert "figures/hist_min_distance.png" in summary["figures"]
    plain = run_sweep(_plan(runs=1), tmp_path / "p", progress=False, figures=False)
    assert "touching_runs" not in plain and "touching_fraction" not in plain["grid"][0]
    assert plain["grid"][0]["min_distance_min"] > 0


def test_rows_without_a_robot_radius_have_null_contact_columns(tmp_path):
    plan = _plan(runs=1)
    assert scenario_for(plan, 0).robot is None or scenario_for(plan, 0).robot.radius is None
    run_sweep(plan, tmp_path / "s", progress=False, figures=False)
    for r in _rows(tmp_path / "s" / "runs.parquet"):
        assert r["min_distance"] > 0 and r["min_distance_pair"] in ("R1-R2", "R1-R3", "R2-R3")
        assert r["time_in_contact"] is None and r["first_contact_t"] is None and r["first_contact_pair"] is None


def test_run_by_run_path_honours_the_scenarios_memory_limit():
    # continuous runs go run by run through simulate(): the scenario's memory limit applies there too (it was
    # once dropped, so a sweep ran what `unimarch run` of the same scenario refuses)
    from unimarch.study.sweep import run_chunk

    plan = _plan(
        method="continuous",
        runs=1,
        base=load_preset("paper-4.1")
        .with_overrides([("simulation.t_final", 1.0), ("simulation.memory_limit", 1e-9)])
        .to_dict(),
    )
    with pytest.raises(InputError, match="simulation.memory_limit"):
        run_chunk(plan.to_json(), 0, 1)


def test_columns_are_declared_reductions_of_the_metrics_vocabulary():
    from unimarch.sim.metrics import METRIC_DESCRIPTIONS
    from unimarch.study.sweep import METRIC_COLUMNS, SWEEP_COLUMNS

    assert {c.key for c in SWEEP_COLUMNS} <= set(METRIC_DESCRIPTIONS)
    assert set(METRIC_COLUMNS) == {c.name for c in SWEEP_COLUMNS} | {"converged", "status"}
    metrics = {
        "J_integral": 2.0,
        "J_normalized": 0.5,
        "final_formation_error": 0.1,
        "max_formation_error": 1.0,
        "settling_time_2pct": None,
        "time_in_eta4": [0.5, 1.5],
        "peak_abs_w": [3.0, -4.0],
        "peak_abs_u": [1.0, 2.0],
        "mode_switches": [2, 3],
        "proximity": {"min_distance": 0.3, "min_distance_pair": ["R1", "R2"], "min_distance_t": 1.0},
    }
    row = {c.name: c.value(metrics) for c in SWEEP_COLUMNS}
    assert row["time_in_eta4"] == 1.5 and row["time_in_eta4_total"] == 2.0 and row["mode_switches"] == 5
    assert row["min_distance_pair"] == "R1-R2" and row["time_in_contact"] is None
    assert row["final_formation_error"] == 0.1 and row["peak_abs_w"] == 3.0
    failed = {c.name: c.value(None) for c in SWEEP_COLUMNS}
    assert failed["mode_switches"] == -1 and failed["settling_time_2pct"] is None
    assert np.isnan(failed["J_integral"])
