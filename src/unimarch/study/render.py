"""Figures, animation and report of run and reproduction directories.

``render_run`` / ``render_reproduction`` are what ``unimarch run`` and ``unimarch reproduce`` call inside
their atomic output directory; ``unimarch plot DIR`` and ``unimarch animate DIR`` call them on a saved
directory (:func:`open_run_directory`, :func:`read_result`), redrawing from ``result.npz`` without
simulating; each file they write appears atomically (temporary file + rename).

Where things land
-----------------
run directory: ``trajectories``, ``errors``, ``orientation``, ``inputs``, ``wheels_right``, ``wheels_left``
(``.png``; ``.svg`` / ``.pdf`` when asked: ``[output] formats``, ``--formats``), ``animation.gif`` /
``animation.mp4`` (``--animate`` or ``unimarch animate``), ``report.html``.

reproduction directory: ``fig03_trajectories``, ``fig04_orientation``, ``fig05_inputs`` (Sec. 4.1, the
eta1 run), ``fig08_trajectories``, ``fig09_orientation``, ``fig10_right_wheels``, ``fig11_left_wheels``,
``sec43_errors`` (Sec. 4.3), ``compare_laws_errors`` (Sec. 4.2), ``animation_sec_4_1.*``,
``animation_sec_4_3.*``, ``report.html``; each run sub-directory gets its own ``report.html``.
"""

from __future__ import annotations

import time
import tomllib
from collections.abc import Callable
from pathlib import Path

from ..errors import InputError

__all__ = [
    "check_animation_options",
    "figure_workers",
    "render_run",
    "render_reproduction",
    "robot_from_scenario",
    "open_run_directory",
    "read_result",
    "read_saved_scenario",
    "reproduction_results",
    "reproduction_animations",
    "defaults_of_animation",
    "parse_formats",
    "redraw_formats",
]

Say = Callable[[str], None]


def _quiet(_msg: str) -> None:
    pass


def defaults_of_animation(fps: float | None, duration: float | None) -> tuple[float, float]:
    from ..viz.animation import DEFAULT_DURATION, DEFAULT_FPS

    return (DEFAULT_FPS if fps is None else fps), (DEFAULT_DURATION if duration is None else duration)


def check_animation_options(fps: float | None, duration: float | None) -> None:
    """Validate ``--fps`` / ``--duration`` (None: the default) before any simulation (raises InputError)."""
    if fps is None and duration is None:  # the defaults are valid (and the animation module is not needed)
        return
    from ..viz.animation import frame_count

    frame_count(*defaults_of_animation(fps, duration))


def robot_from_scenario(data: dict):
    """The geometry of a saved scenario's ``[robot]`` table, or None when there is none (the plots then use
    the documented default); a damaged table is an :class:`InputError`."""
    from ..config.scenario import robot_geometry

    try:
        return robot_geometry(data)
    except InputError as exc:
        raise InputError(
            f"the saved scenario's [robot] table is not usable ({exc}); give wheel_radius and axle_length in metres"
        ) from None


def parse_formats(text: str | None) -> tuple[str, ...] | None:
    """``--formats png,svg`` -> ``("png", "svg")`` (None: not given); raises InputError naming the flag."""
    if text is None:
        return None
    from ..config.scenario import check_formats

    return check_formats([f.strip().lower() for f in text.split(",")], "--formats", "--formats png,svg")


def redraw_formats(directory: Path, asked: tuple[str, ...] | None, *, reproduction: bool = False) -> tuple:
    """The formats ``unimarch plot`` redraws: ``asked`` (``--formats``) if given, else the saved scenario's
    ``[output] formats`` (png for a reproduction) and every other format one of the directory's figures
    already has (so that none is left stale beside a redrawn one)."""
    if asked is not None:
        return asked
    from ..config.scenario import FIGURE_FORMATS
    from ..viz.files import RUN_FIGURES

    if reproduction:
        own, stems = ("png",), REPRODUCTION_FIGURES
    else:
        own, stems = tuple((read_saved_scenario(directory).get("output") or {}).get("formats") or ("png",)), RUN_FIGURES
    present = [f for f in FIGURE_FORMATS if f not in own and any((directory / f"{s}.{f}").exists() for s in stems)]
    return (*own, *present)


def figure_workers(enabled: bool = True, formats: tuple[str, ...] = ("png",), robots: int | None = None):
    """A context manager: :class:`unimarch.viz.files.FigureWorkers` when ``enabled`` (figures will be drawn),
    else a no-op yielding None. Enter it before simulating so the workers warm up (for ``formats``)
    meanwhile and, given the number of ``robots``, make the run figures' frames
    (:meth:`~unimarch.viz.files.FigureWorkers.prepare`)."""
    import contextlib

    if not enabled:
        return contextlib.nullcontext(None)
    from ..viz.files import FigureWorkers

    return FigureWorkers(formats=formats, robots=robots)


def render_run(
    directory: Path,
    result,
    robot=None,
    *,
    plots: bool = True,
    formats: tuple[str, ...] = ("png",),
    animate: bool = False,
    fps: float | None = None,
    duration: float | None = None,
    progress: bool = False,
    say: Say = _quiet,
    workers=None,
) -> dict[str, float]:
    """Figures in ``formats`` (unless ``plots`` is False), the animation (if ``animate``) and
    ``report.html`` of one run.

    ``workers``: a started :class:`unimarch.viz.files.FigureWorkers` to draw the figures in parallel (see
    :func:`figure_workers`). Returns the seconds each step took."""
    from ..viz.report import write_run_report

    timing = {}
    if plots:
        say("drawing figures")
        t0 = time.perf_counter()
        from ..viz.files import write_run_figures

        write_run_figures(directory, result, robot, formats=formats, workers=workers)
        timing["figures"] = time.perf_counter() - t0
    if animate:
        say("rendering the animation")
        t0 = time.perf_counter()
        from ..viz.animation import write_animation

        write_animation(
            result,
            directory,
            fps=defaults_of_animation(fps, duration)[0],
            duration=defaults_of_animation(fps, duration)[1],
            progress=progress,
            radius=None if robot is None else robot.radius,
        )
        timing["animation"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    write_run_report(directory)
    timing["report"] = time.perf_counter() - t0
    return timing


#: The reproduction's figures and the CPU seconds each takes to draw as PNG (measured), by which they are
#: shared out among the drawing processes.
REPRODUCTION_FIGURE_COSTS = {
    "fig03_trajectories": 0.13,
    "fig04_orientation": 0.08,
    "fig05_inputs": 0.19,
    "fig08_trajectories": 0.15,
    "fig09_orientation": 0.08,
    "fig10_right_wheels": 0.12,
    "fig11_left_wheels": 0.12,
    "sec43_errors": 0.11,
    "compare_laws_errors": 0.12,
    "sec43_control_period": 0.08,
}
#: File stems of the reproduction's figures.
REPRODUCTION_FIGURES = tuple(REPRODUCTION_FIGURE_COSTS)


def _reproduction_figures(directory: Path, runs: dict, robot43, formats: tuple[str, ...]) -> None:
    from ..viz import figures
    from ..viz.files import write_figures
    from .reproduce import PAPER_J

    r41 = runs["sec_4_2_eta1"]
    r43 = runs["sec_4_3"]
    figs = {
        "fig03_trajectories": lambda: figures.fig_trajectories(
            r41, title="Fig. 3 (Sec. 4.1): trajectories in the plane, eta1, continuous time"
        ),
        "fig04_orientation": lambda: figures.fig_orientation(
            r41, title="Fig. 4 (Sec. 4.1): orientation differences, wrapped to (−π, π]"
        ),
        "fig05_inputs": lambda: figures.fig_inputs(
            r41, title="Fig. 5 (Sec. 4.1): control inputs u (left) and w (right), eta1"
        ),
        "fig08_trajectories": lambda: figures.fig_trajectories(
            r43, robot=robot43, title="Fig. 8 (Sec. 4.3 set-up, simulated): trajectories, eta2, Tₛ = 20 ms"
        ),
        "fig09_orientation": lambda: figures.fig_orientation(
            r43, title="Fig. 9 (Sec. 4.3 set-up, simulated): orientation differences"
        ),
        "fig10_right_wheels": lambda: figures.fig_wheels(
            r43, "right", robot43, title="Fig. 10 (Sec. 4.3 set-up): right wheel speeds"
        ),
        "fig11_left_wheels": lambda: figures.fig_wheels(
            r43, "left", robot43, title="Fig. 11 (Sec. 4.3 set-up): left wheel speeds"
        ),
        "sec43_errors": lambda: figures.fig_errors(r43, title="Sec. 4.3 set-up: formation errors (not in the paper)"),
        "compare_laws_errors": lambda: figures.fig_compare_laws(
            {law: runs[f"sec_4_2_{law}"] for law in PAPER_J if f"sec_4_2_{law}" in runs}, PAPER_J
        ),
    }
    stems = [stem for stem in REPRODUCTION_FIGURES if stem != "sec43_control_period"]
    sensitivity = _control_period_sensitivity(directory)
    if sensitivity is not None:
        from ..viz.sampling import fig_control_period

        figs["sec43_control_period"] = lambda: fig_control_period(sensitivity)
        stems.append("sec43_control_period")
    if "sec_4_3_physics" in runs:  # `reproduce --physics`: Fig. 8 with the physics run as the "experiment"
        from ..viz.physics_figures import PHYSICS_LABEL, fig_simulation_vs_physics

        phys = runs["sec_4_3_physics"]
        figs["fig08_simulation_vs_physics"] = lambda: fig_simulation_vs_physics(
            r43,
            phys,
            radius=None if robot43 is None else robot43.radius,
            contacts=getattr(phys, "contacts", ()),
            title=f"Fig. 8 (Sec. 4.3 set-up): kinematic simulation vs {PHYSICS_LABEL}",
        )
        stems.append("fig08_simulation_vs_physics")
    write_figures(
        directory,
        {stem: figs[stem] for stem in stems},
        formats,
        costs={**REPRODUCTION_FIGURE_COSTS, "fig08_simulation_vs_physics": 0.15},
    )


def _control_period_sensitivity(directory: Path) -> dict | None:
    """The Sec. 4.3 study of J against the control period from ``reproduction.json`` (None in older ones)."""
    import json

    try:
        rep = json.loads((directory / "reproduction.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return rep.get("sec_4_3", {}).get("control_period")


def reproduction_animations(directory: Path, runs: dict, fps, duration, progress: bool, robot43=None) -> None:
    from ..viz.animation import write_animation

    for stem, key, what, robot in (
        ("animation_sec_4_1", "sec_4_2_eta1", "Sec. 4.1, eta1", None),
        ("animation_sec_4_3", "sec_4_3", "Sec. 4.3 set-up, eta2, 20 ms", robot43),
    ):
        write_animation(
            runs[key],
            directory,
            fps=fps,
            duration=duration,
            stem=stem,
            progress=progress,
            title=f"{what}: robots R1..R3, leader R3",
            radius=None if robot is None else robot.radius,
        )


def render_reproduction(
    directory: Path,
    results: dict,
    robot43=None,
    *,
    plots: bool = True,
    formats: tuple[str, ...] = ("png",),
    animate: bool = True,
    fps: float | None = None,
    duration: float | None = None,
    progress: bool = False,
    say: Say = _quiet,
) -> dict[str, float]:
    """Figures (in ``formats``), animations and reports of a reproduction directory. ``results`` maps run
    names (``sec_4_2_eta1`` .. ``sec_4_3``) to results. Returns the seconds each step took."""

    from ..viz.report import write_run_report
    from ..viz.reproduction_report import write_reproduction_report

    timing = {}
    if plots:
        say("drawing the paper's figures")
        t0 = time.perf_counter()
        _reproduction_figures(directory, results, robot43, formats)
        timing["figures"] = time.perf_counter() - t0
    if plots and animate:
        say("rendering the animations")
        t0 = time.perf_counter()
        reproduction_animations(directory, results, *defaults_of_animation(fps, duration), progress, robot43)
        timing["animation"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    note = (
        "Part of a reproduction: the figures of this run are in the reproduction's "
        "`../report.html`; `unimarch plot` on this directory draws its own."
    )
    for name in results:
        if (directory / name / "metrics.json").exists():
            write_run_report(directory / name, note=note)
    write_reproduction_report(directory)
    timing["report"] = time.perf_counter() - t0
    return timing


# ------------------------------------------------------------------------------------------ run directories
def open_run_directory(run_dir: str) -> tuple[Path, bool]:
    """Check a run or reproduction directory; returns ``(path, is_reproduction)``."""
    path = Path(run_dir)
    if not path.is_dir():
        raise InputError(
            f"run directory {run_dir!r} does not exist; give a directory written by "
            "`unimarch run` or `unimarch reproduce`"
        )
    if (path / "reproduction.json").exists():
        for sub in ("sec_4_2_eta1", "sec_4_3"):
            if not (path / sub / "result.npz").exists():
                raise InputError(f"{str(path / sub)!r} has no result.npz; re-run `unimarch reproduce --force`")
        return path, True
    if not (path / "result.npz").exists():
        raise InputError(
            f"{run_dir!r} has no result.npz (figures are drawn from it); give a directory written "
            "by `unimarch run`, or run it again"
        )
    return path, False


def read_result(file: Path):
    """The :class:`~unimarch.sim.result.SimulationResult` saved in ``file`` (``result.npz``)."""
    from .output import load_result

    try:
        return load_result(file)
    except OSError as exc:
        raise InputError(
            f"cannot read {str(file)!r}: {exc.strerror or exc}; re-run the simulation to rewrite it"
        ) from None
    except (KeyError, ValueError, EOFError, TypeError) as exc:  # np.load names pickles for any foreign file
        raise InputError(
            f"{str(file)!r} is not a result.npz written by unimarch, or it is damaged; re-run the "
            "simulation to rewrite it"
        ) from exc


def read_saved_scenario(directory: Path) -> dict:
    """The raw table of ``directory/scenario.toml`` (empty when there is none)."""
    file = directory / "scenario.toml"
    if not file.exists():
        return {}
    try:
        return tomllib.loads(file.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{str(file)!r} is not valid TOML ({exc}); re-run the simulation to rewrite it") from None


def reproduction_results(path: Path) -> tuple[dict, object]:
    """The results of a reproduction directory's runs and the Sec. 4.3 robot geometry."""
    results = {
        sub.name: read_result(sub / "result.npz")
        for sub in sorted(path.iterdir())
        if sub.is_dir() and (sub / "result.npz").exists()
    }
    return results, robot_from_scenario(read_saved_scenario(path / "sec_4_3"))
