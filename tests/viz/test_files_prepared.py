"""The figure worker's head start: PNG encoder options, and figures made ahead of the result
(:func:`unimarch.viz.style.prepare_subplots`) that give the same files as figures made when drawn."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from unimarch.config.presets import load_preset
from unimarch.viz import figures, files, style
from unimarch.viz.files import RUN_FIGURES, FigureWorkers, write_run_figures


@pytest.fixture(scope="module")
def r41():
    return load_preset("paper-4.1").with_override("simulation.t_final", 3.0).run()


@pytest.fixture(autouse=True)
def _no_prepared_left():
    style.forget_prepared()
    yield
    style.forget_prepared()


def _pixels(path):
    with Image.open(path) as im:
        return im.mode, np.asarray(im)


def test_png_is_written_with_the_encoder_options(tmp_path, monkeypatch):
    """atomic_savefig hands PNG_OPTIONS to PIL (zlib level 1); an explicit pil_kwargs wins; other formats
    get none."""
    seen = []
    fig, ax = style.subplots(figsize=(2, 1.5))
    ax.plot([0, 1], [0, 1])
    original = type(fig).savefig

    def spy(self, fname, **kwargs):
        seen.append((kwargs.get("format"), kwargs.get("pil_kwargs")))
        return original(self, fname, **kwargs)

    monkeypatch.setattr(type(fig), "savefig", spy)
    files.atomic_savefig(fig, tmp_path / "a.png")
    files.atomic_savefig(fig, tmp_path / "b.png", pil_kwargs={"compress_level": 9})
    files.atomic_savefig(fig, tmp_path / "c.svg")
    assert seen == [("png", {"compress_level": 1}), ("png", {"compress_level": 9}), ("svg", None)]
    assert files.PNG_OPTIONS == {"compress_level": 1}
    np.testing.assert_array_equal(_pixels(tmp_path / "a.png")[1], _pixels(tmp_path / "b.png")[1])


def test_subplots_returns_a_prepared_figure_for_the_same_arguments_only():
    style.prepare_subplots([((2, 1), {"figsize": (3.0, 2.0), "sharex": True})])
    other, _ = style.subplots(2, 1, figsize=(3.0, 2.5), sharex=True)
    assert style.forget_prepared() == 1  # a different size: not the prepared one
    style.prepare_subplots([((2, 1), {"figsize": (3.0, 2.0), "sharex": True})])
    fig, axes = style.subplots(2, 1, figsize=(3.0, 2.0), sharex=True)
    assert style.forget_prepared() == 0 and fig is not other and len(axes) == 2
    assert tuple(fig.get_size_inches()) == (3.0, 2.0)


def _line_of(n: int, t_final: float):
    sc = load_preset("paper-4.1")
    if n != 3:
        data = sc.to_dict()
        data["formation"] = {"kind": "line", "spacing": 0.3}
        data["robots"] = [{"x": -0.3 * (n - 1 - k), "y": 0.02 * k, "xi": 0.0, "theta": 0.0} for k in range(n)]
        sc = type(sc).from_dict(data)
    return sc.with_override("simulation.t_final", t_final).run()


@pytest.fixture(scope="module")
def r8():
    """Eight robots: the figures with one panel per quantity (more than PANELS_PER_ROBOT_MAX robots)."""
    return _line_of(8, 2.0)


@pytest.mark.parametrize("n", [3, 8])
def test_every_prepared_frame_is_used_by_the_run_figures(n):
    """run_figure_frames(n) lists exactly the subplots calls the run figures make for n robots (but the
    trajectories'): drawing them uses up every prepared figure."""
    result = _line_of(n, 0.5)
    assert result.n == n
    style.prepare_subplots(figures.run_figure_frames(n))
    made = {key: list(ready) for key, ready in style._PREPARED.items()}
    used = []
    for stem, make in files.run_figures(result).items():
        fig = make()
        used += [stem] if any(fig is f for ready in made.values() for f, _ in ready) else []
    assert style.forget_prepared() == 0
    assert used == [s for s in RUN_FIGURES if s != "trajectories"]


@pytest.mark.parametrize(("which", "ticks"), [("r41", 0), ("r41", files.PREPARED_TICKS), ("r41", 12), ("r8", 5)])
def test_prepared_figures_give_the_same_pngs_as_the_serial_path(tmp_path, request, which, ticks):
    """Frames made ahead (as the warm worker does), with ticks made ahead (more than drawn: 12), and
    figures made when drawn: the same PNG pixels."""
    result = request.getfixturevalue(which)
    serial, prepared = tmp_path / "serial", tmp_path / "prepared"
    serial.mkdir(), prepared.mkdir()
    write_run_figures(serial, result, processes=0)
    style.prepare_subplots(figures.run_figure_frames(result.n), ticks=ticks)
    write_run_figures(prepared, result, processes=0)
    assert style.forget_prepared() == 0
    for stem in RUN_FIGURES:
        a, b = _pixels(serial / f"{stem}.png"), _pixels(prepared / f"{stem}.png")
        assert a[0] == b[0]
        np.testing.assert_array_equal(a[1], b[1])


def test_workers_prepared_for_the_robots_write_the_serial_files(tmp_path, r41):
    serial, parallel = tmp_path / "serial", tmp_path / "parallel"
    serial.mkdir(), parallel.mkdir()
    write_run_figures(serial, r41, processes=0)
    with FigureWorkers(processes=2) as workers:
        if not workers.parallel:
            pytest.skip("no fork start method here")
        workers.prepare(r41.n)
        write_run_figures(parallel, r41, workers=workers)
    for stem in RUN_FIGURES:
        np.testing.assert_array_equal(_pixels(serial / f"{stem}.png")[1], _pixels(parallel / f"{stem}.png")[1])


@pytest.mark.parametrize("enabled", [True, False])
def test_serial_drawing_frees_each_figure_and_restores_the_collector(tmp_path, enabled):
    """write_figures(processes=0) draws with the collector paused: each figure is freed (collected) before
    the next is made, and the collector is left as it was (on or off, nothing frozen)."""
    import gc
    import weakref

    made = []

    def make():
        assert all(ref() is None for ref in made), "an earlier figure is still alive"
        fig, ax = style.subplots(figsize=(2, 1.5))
        ax.plot([0, 1], [0, 1])
        made.append(weakref.ref(fig))
        return fig

    was = gc.isenabled()
    (gc.enable if enabled else gc.disable)()
    try:
        out = files.write_figures(tmp_path, {"a": make, "b": make, "c": make}, processes=0)
        assert gc.isenabled() == enabled and gc.get_freeze_count() == 0
    finally:
        (gc.enable if was else gc.disable)()
    assert [p.name for stem in out for p in out[stem]] == ["a.png", "b.png", "c.png"]
    assert all(ref() is None for ref in made)
