"""`unimarch live emulate/run --plant physics`: the emulated robots as MuJoCo bodies, chosen on the command line.

The refusals happen while validating, before any participant (socket) exists; the one live run goes
through ``--private-network`` (a fresh network namespace with only ``lo``) as in ``test_live_run.py``.
"""

import subprocess
import sys
import tomllib

import pytest

pytest.importorskip("cyclonedds.domain")
pytest.importorskip("mcap_ros2.decoder")

from unimarch.cli.main import main  # noqa: E402
from unimarch.live.netns import private_network_available  # noqa: E402


def one_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0], err
    return err[0]


@pytest.mark.parametrize("command", ["emulate", "run"])
@pytest.mark.parametrize(
    "args, words",
    [
        (["--preset", "paper-4.3"], ["--plant physics", "robot.body_mass", "robot.preset", "ysr-a-assumed"]),
        (
            ["--preset", "paper-4.3-live", "--set", "robot.wheel_friction=-1"],
            ["--plant physics", "robot.wheel_friction"],
        ),
    ],
)
def test_a_robot_table_without_what_the_bodies_need_exits_2_in_one_line(command, args, words, tmp_path, capsys):
    out = ["--out", str(tmp_path / "o")] if command == "run" else []
    assert main(["live", command, *args, "--plant", "physics", *out]) == 2
    line = one_line(capsys)
    assert all(w in line for w in words), line
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("command", ["emulate", "run"])
def test_without_mujoco_the_plant_names_the_extra(command, tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco", None)  # import mujoco now fails as when it is not installed
    out = ["--out", str(tmp_path / "o")] if command == "run" else []
    assert main(["live", command, "--preset", "paper-4.3-live", "--plant", "physics", *out]) == 2
    line = one_line(capsys)
    assert "--plant physics" in line and "pip install 'unimarch[physics]'" in line
    assert not (tmp_path / "o").exists()


def test_plant_unicycle_takes_a_physics_scenario_back_to_unicycles(tmp_path, capsys, monkeypatch):
    """Without MuJoCo a physics scenario is refused, unless --plant unicycle: then validation goes on (to the
    bad --fault here, refused before any network)."""
    monkeypatch.setitem(sys.modules, "mujoco", None)
    args = [
        "live",
        "run",
        "--preset",
        "paper-4.3-live",
        "--set",
        "simulation.method=physics",
        "--fault",
        "explode@1",
        "--out",
        str(tmp_path / "o"),
    ]
    assert main(args) == 2
    assert "pip install 'unimarch[physics]'" in one_line(capsys)
    assert main([*args, "--plant", "unicycle"]) == 2
    assert "--fault must be" in one_line(capsys)


def test_a_live_run_on_the_physics_plant_emulates_the_bodies(tmp_path):
    pytest.importorskip("mujoco")
    ok, why = private_network_available()
    if not ok:
        pytest.skip(f"needs a private network namespace: {why}")
    out = tmp_path / "run"
    cmd = [
        sys.executable,
        "-m",
        "unimarch",
        "live",
        "run",
        "--private-network",
        "--preset",
        "paper-4.3-live",
        "--plant",
        "physics",
        "--t-final",
        "1.5",
        "--out",
        str(out),
        "--no-plots",
        "--json",
    ]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr[-4000:]
    assert tomllib.loads((out / "scenario.toml").read_text())["simulation"]["method"] == "physics"
    assert "robots: MuJoCo rigid bodies" in (out / "live" / "emulator.log").read_text()
