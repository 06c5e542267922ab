"""One-line messages of the command line say what they mean (issue 19, item 7)."""

from unimarch.cli.common import proximity_warning


def test_the_touch_warning_names_each_distance_with_its_own_pair():
    near = {
        "contact": True,
        "first_contact_pair": ["R1", "R2"],
        "contact_distance": 0.21,
        "first_contact_t": 1.5,
        "time_in_contact": 0.4,
        "min_distance": 0.12,
        "min_distance_pair": ["R1", "R3"],
        "min_distance_t": 3.0,
    }
    line = proximity_warning(near)
    assert line.startswith("robots touch: R1-R2 closer than 2 x radius = 0.21 m from t = 1.5 s")
    assert "closest approach 0.12 m (R1-R3 at t = 3 s)" in line
    same = proximity_warning({**near, "min_distance_pair": ["R1", "R2"]})
    assert "closest approach 0.12 m (see" in same and "R1-R3" not in same


import tomllib  # noqa: E402

import pytest  # noqa: E402
from click.testing import CliRunner  # noqa: E402

from unimarch.cli.main import cli  # noqa: E402


@pytest.mark.parametrize(
    "sets, used",
    [
        (["simulation.method=rk4", "simulation.dt=0.003", "simulation.output_dt=0.002"], 0.003),
        (["simulation.method=sampled", "simulation.control_period=0.02", "simulation.output_dt=0.03"], 0.02),
    ],
)
def test_an_output_grid_other_than_output_dt_is_noted_and_recorded(tmp_path, sets, used):
    args = ["run", "--no-plots", "--out", str(tmp_path / "r"), "--set", "simulation.t_final=0.3"]
    for item in sets:
        args += ["--set", item]
    res = CliRunner().invoke(cli, args)
    assert res.exit_code == 0, res.output
    notes = [ln for ln in res.output.splitlines() if "not simulation.output_dt" in ln]
    assert len(notes) == 1 and f"outputs every {used:g} s" in notes[0]
    saved = tomllib.loads((tmp_path / "r" / "scenario.toml").read_text())
    assert saved["simulation"]["output_dt"] == used
    again = CliRunner().invoke(
        cli, ["run", str(tmp_path / "r" / "scenario.toml"), "--no-plots", "--out", str(tmp_path / "again")]
    )
    assert again.exit_code == 0 and "not simulation.output_dt" not in again.output


def test_a_formation_error_that_grows_without_bound_is_a_warning(tmp_path):
    """k0 < 0 (allowed with allow_unstable): the errors (10) grow exponentially but stay below the divergence
    bound within t_f, so the run ends normally; it must not end silently."""
    args = [
        "run",
        "--no-plots",
        "--set",
        "controller.k0=-1",
        "--set",
        "controller.allow_unstable=true",
        "--set",
        "simulation.t_final=6",
        "--set",
        "simulation.method=rk4",
    ]
    res = CliRunner().invoke(cli, [*args, "--out", str(tmp_path / "bad")])
    assert res.exit_code == 0, res.output
    (line,) = [ln for ln in res.output.splitlines() if ln.startswith("warning: the formation error grows")]
    assert "still growing" in line and "unimarch analyze" in line
    good = CliRunner().invoke(
        cli, ["run", "--no-plots", "--set", "simulation.t_final=6", "--out", str(tmp_path / "ok")]
    )
    assert good.exit_code == 0 and "error grows" not in good.output


def test_a_robot_radius_alone_says_what_is_missing():
    from unimarch.config.presets import load_preset
    from unimarch.errors import InputError

    with pytest.raises(
        InputError,
        match=r"robot\.radius is not a robot yet: \[robot\] needs the wheel geometry "
        r"too, robot\.wheel_radius and robot\.axle_length \(metres\), or "
        r"robot\.preset = one of .*e-puck",
    ):
        load_preset("paper-4.1").with_override("robot", {"radius": 0.05})
    sc = load_preset("paper-4.1").with_override("robot", {"radius": 0.05, "preset": "e-puck"})
    assert sc.robot.radius == 0.05


def test_the_sweep_table_never_cuts_a_heading_or_a_cell(capsys):
    from unimarch.cli.sweep import _print_summary

    row = {
        "controller.k0": 2.5,
        "controller.delta_exit": 0.0345,
        "path.amplitude": 0.125,
        "runs": 1000,
        "J_integral_median": 1.23456,
        "J_integral_p05": 0.98765,
        "J_integral_p95": 12.3456,
        "final_formation_error_median": 0.00123,
        "time_in_eta4_median": 1.234,
        "peak_abs_w_median": 123.4,
        "converged_fraction": 0.99,
        "min_distance_min": 0.0123,
        "touching_fraction": 0.25,
    }
    summary = {
        "runs": 2000,
        "converged_fraction": 0.99,
        "diverged": 0,
        "touching_runs": 3,
        "varied": ["controller.k0", "controller.delta_exit", "path.amplitude"],
        "grid": [row, row],
    }
    _print_summary(summary)
    out = capsys.readouterr().out
    for text in (
        "J p05-p95",
        "0.9877-12.3456",
        "|w| peak median",
        "final err median",
        "controller.delta_exit",
        "closest (min)",
        "0.0123 m",
    ):
        assert text in out, text


def test_set_robots_field_names_the_entry_number_not_another_key():
    from unimarch.config.presets import load_preset
    from unimarch.errors import InputError

    sc = load_preset("paper-4.1")
    with pytest.raises(
        InputError,
        match=r"robots is a list of \[\[robots\]\] tables, one per robot; give the "
        r"entry's number, e.g. robots\.1\.x=",
    ) as err:
        sc.with_override("robots.x", 1.0)
    assert "max_u" not in str(err.value)
    moved = sc.with_override("robots.2.x", -0.5)
    assert moved.initial_state[1, 0] == -0.5 and moved.initial_state[0, 0] == sc.initial_state[0, 0]
    with pytest.raises(InputError, match=r"robots has 3 entries; give one by its number 1\.\.3"):
        sc.with_override("robots.4.x", 1.0)
