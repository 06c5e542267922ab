"""From rest, with the defaults: a result, or one line that ends with commands that run (issue 19, item 6)."""

import re
import shlex

import pytest
from click.testing import CliRunner

from unimarch.cli.main import cli
from unimarch.config.presets import load_preset

SHORT = ["--set", "simulation.t_final=0.4", "--no-plots"]


def test_a_sliding_continuous_run_names_the_exact_commands_that_run(tmp_path):
    """paper-4.3 from rest under the default method slides at t = 0.28 s; every command in the message
    runs as printed (plus where to write and a short horizon)."""
    args = ["run", "--preset", "paper-4.3", "--set", "simulation.method=continuous", *SHORT]
    res = CliRunner().invoke(cli, [*args, "--out", str(tmp_path / "refused")])
    assert res.exit_code == 1
    (line,) = [ln for ln in res.output.splitlines() if ln.startswith("error:")]
    assert "slides on |xi| = delta" in line and not (tmp_path / "refused").exists()
    commands = re.findall(r"`(unimarch run [^`]*)`", line)
    assert len(commands) == 2
    assert "--set controller.delta_exit=0.06" in commands[0] and "--set simulation.method=sampled" in commands[1]
    assert commands[1].count("simulation.method") == 1  # the user's own method=continuous is replaced
    for k, command in enumerate(commands):
        argv = shlex.split(command)[1:]
        assert argv[:3] == ["run", "--preset", "paper-4.3"] and "simulation.t_final=0.4" in argv
        done = CliRunner().invoke(cli, [*argv, "--out", str(tmp_path / f"ok{k}")])
        assert done.exit_code == 0, done.output
        assert (tmp_path / f"ok{k}" / "metrics.json").exists()


def test_a_file_is_named_in_the_commands_as_given(tmp_path):
    import tomli_w

    data = load_preset("paper-4.3").to_dict()
    data["simulation"]["method"] = "continuous"
    file = tmp_path / "my scenario.toml"
    file.write_text(tomli_w.dumps(data))
    res = CliRunner().invoke(cli, ["run", str(file), *SHORT, "--out", str(tmp_path / "x")])
    assert res.exit_code == 1
    assert (
        f"`unimarch run {shlex.quote(str(file))} --set simulation.t_final=0.4 --set controller.delta_exit=0.06`"
        in res.output
    )


def test_rk4_says_when_it_chatters_at_the_step_rate():
    sc = load_preset("paper-4.1").with_overrides(
        [
            ("simulation.method", "rk4"),
            ("simulation.t_final", 0.1),
            ("simulation.engine", "numpy"),
            ("path", {"kind": "circle", "radius": 1.0, "period": 10.0}),
        ]
    )
    result = sc.run()
    (note,) = [n for n in result.notes if "chatters at the step rate" in n]
    assert "R3" in note and "controller.delta_exit=0.034" in note
    calm = sc.with_override("controller.delta_exit", 0.034).run()
    assert not any("chatters" in n for n in calm.notes)


@pytest.mark.parametrize("preset", ["paper-4.1", "graph-5"])
def test_the_shipped_continuous_presets_run_from_rest_with_the_defaults(preset):
    sc = load_preset(preset).with_override("simulation.t_final", 1.0)
    assert sc.simulation.method == "continuous" and (sc.initial_state[:, 2] == 0).all()
    assert sc.run().t[-1] == pytest.approx(1.0)
