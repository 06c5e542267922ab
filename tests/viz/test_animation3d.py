"""`unimarch animate --view 3d`: MuJoCo's off-screen renderer, or exit 2 naming what to install."""

from __future__ import annotations

import pytest

mujoco = pytest.importorskip("mujoco")

from unimarch.cli.main import main  # noqa: E402


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "p43"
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
    assert code == 0
    return out


def _headless_gl() -> bool:
    import os

    os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        mujoco.Renderer(mujoco.MjModel.from_xml_string("<mujoco/>"), 8, 8).close()
        return True
    except Exception:
        return False


def test_3d_animation_has_the_asked_frames(run_dir, capsys):
    if not _headless_gl():
        pytest.skip("no headless OpenGL (EGL/OSMesa) on this machine")
    from PIL import Image

    code = main(["animate", str(run_dir), "--view", "3d", "--fps", "5", "--duration", "1"])
    assert code == 0, capsys.readouterr().err
    gif = Image.open(run_dir / "animation_3d.gif")
    assert gif.n_frames == 5 and gif.size == (640, 400)
    first = gif.convert("RGB").getextrema()
    assert any(hi - lo > 50 for lo, hi in first), "a picture, not a blank frame"
    assert "the run's physical robot" in capsys.readouterr().out


def test_without_a_renderer_it_exits_2_naming_what_to_install(run_dir, capsys, monkeypatch):
    def no_gl(*_a, **_k):
        raise RuntimeError("cannot create an EGL context")

    monkeypatch.setattr(mujoco, "Renderer", no_gl)
    code = main(["animate", str(run_dir), "--view", "3d", "--fps", "5", "--duration", "1"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "apt-get install libegl1" in err and "OSMesa" in err, err
