"""The animation: frame count, frame times, GIF and MP4 files, option checks."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from unimarch.config.presets import load_preset
from unimarch.errors import InputError
from unimarch.viz import animation


@pytest.fixture(scope="module")
def result():
    return load_preset("paper-4.3").with_override("simulation.t_final", 2.0).run()


def test_frame_count_and_indices(result):
    assert animation.frame_count(15, 10) == 150
    assert animation.frame_count(4, 0.1) == 2
    idx = animation.frame_indices(result, 5, 2)
    assert idx.size == 10 and idx[0] == 0 and idx[-1] == result.t.size - 1
    assert np.all(np.diff(idx) > 0)
    # the nearest sample to each evenly spaced instant
    targets = np.linspace(result.t[0], result.t[-1], 10)
    assert np.all(np.abs(result.t[idx] - targets) <= 0.5 * np.max(np.diff(result.t)) + 1e-12)


@pytest.mark.parametrize("fps, duration", [(0, 1), (-1, 1), (100, 1), (5, 0), (5, float("nan"))])
def test_bad_options_are_input_errors(fps, duration):
    with pytest.raises(InputError, match="--fps|--duration"):
        animation.frame_count(fps, duration)


def test_gif_and_mp4_have_the_expected_frames(tmp_path, result):
    out = animation.write_animation(result, tmp_path, fps=6, duration=1.5)
    gif = Image.open(out["gif"])
    assert gif.n_frames == 9 and gif.size == (640, 480)
    assert abs(gif.info["duration"] - 1000 / 6) <= 10  # GIF delays are whole centiseconds
    assert animation.mp4_encoder() is not None, "imageio-ffmpeg is pinned and ships ffmpeg"
    import imageio_ffmpeg

    frames, _secs = imageio_ffmpeg.count_frames_and_secs(str(out["mp4"]))
    assert frames == 9
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")], "temporary files left behind"


def test_frames_change_and_show_eta4_in_orange(tmp_path, result):
    out = animation.write_animation(result, tmp_path, fps=4, duration=1.0, formats=("gif",), stem="a")
    assert out == {"gif": tmp_path / "a.gif"}
    gif = Image.open(out["gif"])
    first = np.asarray(gif.convert("RGB")).astype(int)
    gif.seek(gif.n_frames - 1)
    last = np.asarray(gif.convert("RGB")).astype(int)
    assert np.abs(first - last).sum() > 0, "robots move between frames"
    # the Sec. 4.3 start is in eta4 for every robot: orange bodies in the first frame
    orange = np.array([0xF4, 0xA2, 0x59])
    assert np.count_nonzero(np.all(np.abs(first - orange) < 12, axis=-1)) > 20


def test_no_mp4_encoder_gives_gif_only(tmp_path, result, monkeypatch):
    monkeypatch.setattr(animation, "mp4_encoder", lambda: None)
    out = animation.write_animation(result, tmp_path, fps=2, duration=1.0)
    assert out["mp4"] is None and out["gif"].exists() and not (tmp_path / "animation.mp4").exists()


def test_bad_format(tmp_path, result):
    with pytest.raises(InputError, match="formats"):
        animation.write_animation(result, tmp_path, formats=("avi",))


def test_scene_of_many_robots_names_the_leader_only():
    from unimarch.config.scenario import Scenario
    from unimarch.viz.scene import AnimationScene

    data = load_preset("paper-4.1").to_dict()
    data["formation"] = {"kind": "line", "spacing": 0.3}
    data["robots"] = [{"x": -0.3 * (19 - k), "y": 0.0, "xi": 0.0, "theta": 0.0} for k in range(20)]
    data["simulation"].update(t_final=1.0, method="rk4")
    r = Scenario.from_dict(data).run()
    scene = AnimationScene(r, None)
    try:
        assert [t.get_text() for t in scene.names if t.get_visible()] == ["R20"]
        labels = [t.get_text() for t in scene.fig.legends[0].get_texts()]
        assert labels[0] == "R20 (leader)" and len(labels) == 6
        assert len(set(scene.colors)) == 20
        assert scene.draw(r.t.size - 1).shape == (scene.pixels[1], scene.pixels[0], 3)
    finally:
        scene.close()
