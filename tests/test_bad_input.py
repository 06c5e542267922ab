"""Bad input as a new user types it: exit 2, one line naming the field, the value and the fix, nothing written."""

from __future__ import annotations

import numpy as np
import pytest

from unimarch.cli.main import main


def _refused(capsys, *args, target=None, match=None):
    code = main(list(args))
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and err.startswith("error: "), err
    assert "Traceback" not in err and "internal error" not in err
    if match:
        assert match in err, err
    if target is not None:
        assert not target.exists(), "nothing may be written"
        assert not [p for p in target.parent.iterdir() if p.name.startswith(f".{target.name}")], "debris"
    return err


@pytest.mark.parametrize(
    "sets, match",
    [
        (["simulation.method=rk4", "simulation.dt=50"], "simulation.dt = 50 s is longer than the horizon"),
        (["simulation.method=rk4", "simulation.dt=1.5"], "beyond RK4's stability bound"),
        (["simulation.method=sampled", "simulation.control_period=50"], "simulation.control_period = 50 s is longer"),
        (["simulation.method=sampled", "simulation.control_period=1.0"], "stability bound"),
        (["simulation.output_dt=100"], "simulation.output_dt = 100 s is longer than the horizon"),
        (["simulation.output_dt=1e-6"], "memory"),
        (["controller.kO=3"], "unknown key 'controller.kO'; did you mean 'k0'?"),
        (["robots=[{x=1.0}]"], "robots[1].y is required"),
        (["robots=[{x=1e300, y=0.0}, {x=0.0, y=0.0}, {x=0.3, y=0.0}]"], "robots[1].x = 1e+300"),
        (["path.kind=parabla"], "did you mean 'parabola'"),
    ],
)
def test_nonsense_settings_are_refused_before_any_work(sets, match, tmp_path, capsys):
    args = ["run", "--out", str(tmp_path / "out"), "--no-plots"]
    for s in sets:
        args += ["--set", s]
    _refused(capsys, *args, target=tmp_path / "out", match=match)


def test_a_step_that_does_not_divide_the_output_interval_is_adjusted_and_said(tmp_path, capsys):
    assert (
        main(
            [
                "run",
                "--set",
                "simulation.method=rk4",
                "--set",
                "simulation.output_dt=0.0025",
                "--set",
                "simulation.t_final=1.0",
                "--out",
                str(tmp_path / "o"),
                "--no-plots",
            ]
        )
        == 0
    )
    assert "note: simulation.output_dt = 0.0025 s is not a multiple of the step" in capsys.readouterr().err


def test_too_many_robots_are_refused_with_an_estimate(tmp_path, capsys):
    # 10 000 robots need ~95 GB at paper-4.1's 10 001 output points, 24x the 4 GB limit (100 000 robots took
    # 10 CPU-s of TOML and formation checks for the same refusal)
    rows = "\n".join(f"[[robots]]\nx = {-0.3 * k}\ny = 0.0\n" for k in range(10_000))
    from unimarch.config.presets import preset_text

    text = preset_text("paper-4.1")
    text = text[: text.index("[[robots]]")].replace('kind = "chain"', 'kind = "line"\nspacing = 0.3')
    text = text.replace("offsets = [[-0.3, 0.0], [-0.3, 0.0]]   # [c_21, c_32]\n", "")
    file = tmp_path / "big.toml"
    file.write_text(text + rows)
    err = _refused(
        capsys, "run", str(file), "--out", str(tmp_path / "out"), target=tmp_path / "out", match="GB of memory"
    )
    assert "this run (10000 robots, 10001 output points) needs about" in err, err


def test_a_binary_file_is_not_a_scenario(tmp_path, capsys):
    file = tmp_path / "image.toml"
    file.write_bytes(bytes(range(256)) * 4)
    _refused(capsys, "run", str(file), "--out", str(tmp_path / "out"), target=tmp_path / "out", match="not a text file")


@pytest.mark.parametrize("where", ["/proc/unimarch-x", "file/sub"])
def test_an_unwritable_output_is_refused_before_simulating(where, tmp_path, capsys, monkeypatch):
    (tmp_path / "file").write_text("a file")
    monkeypatch.chdir(tmp_path)
    import unimarch.sim.simulate

    def boom(*_a, **_k):
        raise AssertionError("must not simulate")

    monkeypatch.setattr(unimarch.sim.simulate, "simulate", boom)
    _refused(capsys, "run", "--out", where, "--no-plots", match="cannot be created")


def test_analyze_refuses_a_size_it_cannot_hold(capsys):
    _refused(capsys, "analyze", "--n", "100000", match="use --n <=")


def test_sweep_refuses_a_grid_it_cannot_hold(tmp_path, capsys):
    _refused(
        capsys,
        "sweep",
        "paper-4.1",
        "--vary",
        "controller.k0=1:10:1000000000",
        "--out",
        str(tmp_path / "sw"),
        target=tmp_path / "sw",
        match="NUM <=",
    )


def test_sweep_refuses_a_scheduler_that_is_not_an_address(tmp_path, capsys):
    _refused(
        capsys,
        "sweep",
        "paper-4.1",
        "--vary",
        "controller.k0=1:2:2",
        "--scheduler",
        "not-an-address",
        "--out",
        str(tmp_path / "sw"),
        target=tmp_path / "sw",
        match="--scheduler must be",
    )


def test_a_damaged_result_npz_is_named_plainly(tmp_path, capsys):
    assert main(["run", "--set", "simulation.t_final=0.5", "--out", str(tmp_path / "r"), "--no-plots"]) == 0
    capsys.readouterr()
    (tmp_path / "r" / "result.npz").write_bytes(b"\x93NUMPY garbage" + bytes(100))
    err = _refused(capsys, "plot", str(tmp_path / "r"), match="not a result.npz written by unimarch")
    assert "pickle" not in err


def test_a_killed_runs_temporary_directory_is_removed_by_the_next_run(tmp_path, capsys):
    stale = tmp_path / ".r.tmp-999999-abcd"  # no such process
    stale.mkdir()
    (stale / "timeseries.csv").write_text("half")
    alive = tmp_path / ".r.tmp-1-keep"  # pid 1 is alive: another run's, left alone
    alive.mkdir()
    assert main(["run", "--set", "simulation.t_final=0.5", "--out", str(tmp_path / "r"), "--no-plots"]) == 0
    assert not stale.exists() and alive.exists()


def test_initial_state_at_the_divergence_bound_is_input_not_failure():
    from tests.conftest import make_controller
    from unimarch.errors import InputError
    from unimarch.sim.simulate import check_initial_state

    x0 = np.zeros((3, 4))
    x0[1, 3] = np.inf
    with pytest.raises(InputError, match=r"robots\[2\]\.theta"):
        check_initial_state(make_controller(), x0)


def test_one_table_where_an_array_of_tables_is_meant_says_to_double_the_brackets(tmp_path, capsys):
    import tomli_w

    from unimarch.config.presets import load_preset

    data = load_preset("graph-5").to_dict()
    data["formation"]["edges"] = data["formation"]["edges"][0]  # written as [formation.edges]: one table
    file = tmp_path / "one.toml"
    file.write_text(tomli_w.dumps(data))
    assert "[formation.edges]" in file.read_text()
    _refused(
        capsys,
        "run",
        str(file),
        "--out",
        str(tmp_path / "out"),
        target=tmp_path / "out",
        match="(write [[formation.edges]], with double brackets, once per entry)",
    )


def test_analyze_n_names_why_a_graph_is_not_resized(capsys):
    _refused(
        capsys,
        "analyze",
        "--preset",
        "graph-5",
        "--n",
        "8",
        match="--n resizes chains and shapes whose robots follow one robot each; this formation is a graph",
    )
