"""`simulation.method = "physics"`: scenarios, the CLI, determinism, sweeps, and the paper's runs on rigid bodies."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest

pytest.importorskip("mujoco")

from unimarch.cli.main import main  # noqa: E402
from unimarch.config.presets import load_preset  # noqa: E402
from unimarch.errors import ScenarioError  # noqa: E402
from unimarch.sim.metrics import compute_metrics  # noqa: E402
from unimarch.sim.physics.loop import PhysicsResult  # noqa: E402
from unimarch.study.physics import CONVERGED_ERROR, physics_comparison  # noqa: E402

PHYSICS = [("simulation.method", "physics"), ("robot.preset", "ysr-a-assumed")]


def physics(preset: str, *more):
    return load_preset(preset).with_overrides([*PHYSICS, *more])


def _refused(capsys, *args, match):
    code = main(list(args))
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and err.startswith("error: ") and "Traceback" not in err, err
    assert match in err, err


@pytest.mark.parametrize(
    "sets, match",
    [
        (["robot.body_mass=-0.2"], "robot.body_mass must be > 0"),
        (["robot.wheel_friction=-1"], "robot.wheel_friction must be >= 0"),
        (["robot.wheel_width=0.03"], "robot.wheel_width = 0.03 m puts the wheel's outer face"),
        (["simulation.physics_rate=50"], "simulation.physics_rate = 50 Hz is too slow"),
    ],
)
def test_impossible_physics_settings_exit_2_in_one_line(sets, match, tmp_path, capsys):
    args = ["run", "--preset", "paper-4.3", "--out", str(tmp_path / "out"), "--no-plots"]
    for s in ["simulation.method=physics", "robot.preset=ysr-a-assumed", *sets]:
        args += ["--set", s]
    _refused(capsys, *args, match=match)
    assert not (tmp_path / "out").exists()


def test_physics_needs_a_robot():
    with pytest.raises(ScenarioError, match=r"needs a \[robot\] table"):
        load_preset("paper-4.1").with_override("simulation.method", "physics")
    with pytest.raises(ScenarioError, match="needs robot.body_mass"):
        load_preset("paper-4.3").with_override("simulation.method", "physics")  # geometry only


def test_without_mujoco_the_command_exits_2_naming_the_extra(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco", None)
    args = [
        "run",
        "--preset",
        "paper-4.3",
        "--out",
        str(tmp_path / "out"),
        "--no-plots",
        "--set",
        "simulation.method=physics",
        "--set",
        "robot.preset=ysr-a-assumed",
    ]
    _refused(capsys, *args, match="pip install 'unimarch[physics]'")


def test_a_saved_physics_scenario_round_trips():
    sc = physics("paper-4.3", ("simulation.physics_rate", 1000))
    again = type(sc).from_dict(sc.to_dict())
    assert again.physics == sc.physics and again.physics.rate == 1000.0
    assert sc.ideal().physics.robot == sc.physics.robot  # the ideal run keeps the bodies, drops the limits


def test_same_seed_same_bits_and_the_seed_matters():
    noisy = physics("paper-4.3-testbed", ("simulation.t_final", 0.4))
    a, b = noisy.run(), noisy.run()
    assert isinstance(a, PhysicsResult)
    for name in ("states", "inputs", "measured", "period_torque", "period_slip"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    c = noisy.with_override("simulation.seed", 2).run()
    assert not np.array_equal(a.states, c.states)
    assert any("command.wheel_lag = 0.02 s is not used" in note for note in a.notes)


def test_sweep_runs_physics_run_by_run(tmp_path):
    pq = pytest.importorskip("pyarrow.parquet")
    from unimarch.study.sweep import SweepPlan, parse_vary, run_sweep

    base = physics("paper-4.3", ("simulation.t_final", 0.2))
    plan = SweepPlan(
        base=base.to_dict(), varies=(parse_vary("robot.wheel_friction=0.8,0.1"),), runs=1, method="scenario"
    )
    run_sweep(plan, tmp_path / "s", progress=False, figures=False)
    rows = pq.read_table(tmp_path / "s" / "runs.parquet").to_pylist()
    for row in rows:
        alone = compute_metrics(base.with_override("robot.wheel_friction", row["robot.wheel_friction"]).run())
        assert row["status"] == "ok"
        assert row["J_integral"] == alone["J_integral"]  # the same deterministic physics run


# ---------------------------------------------------------------------------------------------- the paper's runs
@pytest.fixture(scope="module")
def paper_4_3():
    sc = physics("paper-4.3")
    result = sc.run()
    return sc, result, physics_comparison(sc, result)


@pytest.mark.slow
@pytest.mark.parametrize("preset", ["paper-4.1", "paper-4.3"])
def test_the_papers_runs_converge_on_rigid_bodies(preset, paper_4_3):
    if preset == "paper-4.3":
        sc, result, cmp = paper_4_3
    else:  # paper-4.1 has no robot: the YSR-A, at the experiment's 20 ms control period
        sc = physics(preset)
        result = sc.run()
        cmp = physics_comparison(sc, result)
    assert cmp["final_formation_error"] < CONVERGED_ERROR, cmp["why_not_converged"]
    assert cmp["converged"] and cmp["why_not_converged"] is None
    assert cmp["kinematic_final_formation_error"] < CONVERGED_ERROR
    assert cmp["J_integral"] == compute_metrics(result)["J_integral"]
    assert 0.5 < cmp["J_ratio"] < 3.0, "J beside the kinematic run's: the same order"


@pytest.mark.slow
def test_a_mujoco_contact_when_the_proximity_report_says_they_touch(paper_4_3):
    sc, result, cmp = paper_4_3
    near = compute_metrics(result, sc.robot)["proximity"]
    if not near["contact"]:
        pytest.skip("no contact in this run")
    assert cmp["contact"], "the footprints overlapped, MuJoCo's contact list must say so"
    # the metric points are every 2 ms, the physics steps too: the two agree within one of them
    assert abs(cmp["first_body_contact_t"] - near["first_contact_t"]) <= 0.0021
    first = cmp["body_contacts"][0]
    assert first["robots"] == near["first_contact_pair"]
    assert first["time"] == pytest.approx(near["time_in_contact"], abs=0.0041)


@pytest.mark.slow
def test_a_slippery_floor_shows_slip_and_a_larger_formation_error():
    short = [("simulation.t_final", 6.0)]
    grip = physics("paper-4.3", *short)
    ice = physics("paper-4.3", *short, ("robot.wheel_friction", 0.1))
    rg, ri = grip.run(), ice.run()
    assert np.max(ri.time_slipping) > 3 * np.max(rg.time_slipping) + 0.05
    assert np.max(ri.peak_slip) > np.max(rg.peak_slip)
    assert compute_metrics(ri)["J_integral"] > compute_metrics(rg)["J_integral"]


def test_run_writes_the_physics_metrics(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(
        [
            "run",
            "--preset",
            "paper-4.3",
            "--out",
            str(out),
            "--no-plots",
            "--set",
            "simulation.t_final=0.4",
            "--set",
            "simulation.method=physics",
            "--set",
            "robot.preset=ysr-a-assumed",
        ]
    )
    assert code == 0, capsys.readouterr().err
    metrics = json.loads((out / "metrics.json").read_text())
    ph = metrics["physics"]
    assert metrics["method"] == "physics" and ph["physics_rate"] == 500.0
    for key in (
        "peak_motor_torque",
        "time_at_torque_limit",
        "peak_wheel_slip",
        "time_in_body_contact",
        "kinematic_J_integral",
        "J_ratio",
    ):
        assert key in ph
    assert "physics (500 Hz)" in capsys.readouterr().out


def test_fig8_labels_the_physics_run_as_what_it_is():
    pytest.importorskip("matplotlib")
    from unimarch.viz.physics_figures import PHYSICS_LABEL, fig_simulation_vs_physics

    sc = physics("paper-4.3", ("simulation.t_final", 0.4))
    ph = sc.run()
    kin = sc.with_override("simulation.method", "sampled").run()
    fig = fig_simulation_vs_physics(kin, ph, radius=sc.robot.radius, contacts=(((0, 1), 0.2, 0.01),))
    ax = fig.axes[0]
    gids = {line.get_gid() for line in ax.get_lines()}
    assert {"simulation-R1", "physics-R3", "physics-contact"} <= gids
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert any(PHYSICS_LABEL in text and "not the paper's experiment" in text for text in labels)
    assert not any("experiment" in text and "not" not in text for text in labels)
