"""Writing figures: each file atomically, the run's figures serially or in forked drawing processes.

:func:`save_figure` writes a figure in each format through a temporary file and a rename;
:func:`write_run_figures` draws and writes the run figures of :data:`RUN_FIGURES`; :class:`FigureWorkers`
draws them in processes forked from a worker that imports matplotlib while the caller simulates.
matplotlib is imported inside the functions only (importing this module does not import it).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from ..atomic import atomic_file
from ..model.unicycle import DifferentialDrive
from ..sim.result import SimulationResult
from .figures import fig_errors, fig_inputs, fig_orientation, fig_trajectories, fig_wheels
from .layout import place_grid, suptitle
from .style import forget, set_log_scale, subplots

__all__ = [
    "DEFAULT_FORMATS",
    "PNG_OPTIONS",
    "RUN_FIGURES",
    "FigureWorkers",
    "RUN_FIGURE_COSTS",
    "atomic_savefig",
    "balanced_groups",
    "run_figures",
    "save_figure",
    "warm_up",
    "BUSY_FREE_CORES",
    "write_figures",
    "write_run_figures",
]

#: What a figure is written as unless asked otherwise (a scenario's ``[output] formats``, ``--formats``).
DEFAULT_FORMATS = ("png",)

#: File stems written by :func:`write_run_figures`, in report order, with a one-line caption each.
RUN_FIGURES = {
    "trajectories": "Trajectories in the plane: the marching path m(t), each robot's path, the "
    "robots drawn as "
    "oriented unicycles at a few instants and the formation links at those instants; where robots touch "
    "(closer than twice the robot radius), red marks at the first contact and the closest approach with the "
    "two robots' footprints.",
    "errors": "Formation errors ||e_i|| = ||z_i - z_i*|| per robot and sqrt(sum e_i^2) (the integrand of J), "
    "linear and log scale.",
    "orientation": "Orientation differences theta_i - theta_j, drawn continuously: a whole turn of one robot "
    "against another adds 2 pi (no jump from pi to -pi), and each curve ends in (-pi, pi].",
    "inputs": "Control inputs u (acceleration) and w (angular velocity) per robot; shaded: the robot is in eta4.",
    "wheels_right": "Right wheel angular speed per robot; shaded: the robot is in eta4.",
    "wheels_left": "Left wheel angular speed per robot; shaded: the robot is in eta4.",
}


#: Options of PIL's PNG encoder for every PNG written here: zlib level 1 instead of PIL's 6. The pixels
#: are the same (PNG is lossless); the run's six files are ~6 % larger (528 kB instead of 496 kB) and
#: encoding them takes ~35 % less CPU (~0.08 s instead of ~0.125 s, docs/performance.md).
PNG_OPTIONS = {"compress_level": 1}


def atomic_savefig(fig, file: Path, **kwargs) -> None:
    """``fig.savefig`` into a temporary file beside ``file``, then renamed to it (format: the suffix). A PNG
    is encoded with :data:`PNG_OPTIONS` unless ``pil_kwargs`` is given."""
    fmt = file.suffix[1:]
    if fmt == "png":
        kwargs.setdefault("pil_kwargs", dict(PNG_OPTIONS))
    with atomic_file(file) as tmp:
        fig.savefig(tmp, format=fmt, **kwargs)


def save_figure(fig, directory: str | Path, stem: str, formats: Sequence[str] = DEFAULT_FORMATS) -> list[Path]:
    """Write ``stem.<format>`` for each of ``formats`` (each via a temporary file and a rename); close the
    figure. Returns the files."""
    directory = Path(directory)
    out = []
    try:
        if fig.get_layout_engine() is not None:
            # Place the axes once (constrained layout, at the saving dpi) and keep those positions: with an
            # engine set, every savefig draws the figure twice and lays it out each time. The layout is in
            # figure fractions, so the same for every format.
            fig.draw_without_rendering()
            fig.set_layout_engine(None)
        for fmt in formats:
            file = directory / f"{stem}.{fmt}"
            atomic_savefig(fig, file)
            out.append(file)
    finally:
        forget(fig)
    return out


def run_figures(result: SimulationResult, robot: DifferentialDrive | None = None) -> dict:
    """The figures of one run, ``{stem: Figure}`` in :data:`RUN_FIGURES` order (drawn lazily by callers)."""
    return {
        "trajectories": lambda: fig_trajectories(result, robot=robot),
        "errors": lambda: fig_errors(result),
        "orientation": lambda: fig_orientation(result),
        "inputs": lambda: fig_inputs(result),
        "wheels_right": lambda: fig_wheels(result, "right", robot),
        "wheels_left": lambda: fig_wheels(result, "left", robot),
    }


#: CPU seconds to draw and write each run figure as PNG (paper-4.1, three robots; measured): the drawing
#: processes get shares of about equal cost (:func:`balanced_groups`).
RUN_FIGURE_COSTS = {
    "inputs": 0.22,
    "trajectories": 0.14,
    "wheels_left": 0.13,
    "wheels_right": 0.13,
    "errors": 0.12,
    "orientation": 0.085,
}


def write_run_figures(
    directory: str | Path,
    result: SimulationResult,
    robot: DifferentialDrive | None = None,
    *,
    formats: Sequence[str] = DEFAULT_FORMATS,
    workers: FigureWorkers | None = None,
    processes: int | None = None,
) -> dict[str, list[Path]]:
    """Draw and write every figure of :data:`RUN_FIGURES` into ``directory``; returns ``{stem: files}``.

    With ``workers`` (a started :class:`FigureWorkers`) the figures are drawn in its processes; without,
    by :func:`write_figures` in ``processes`` processes forked from this one. The files are the same
    either way, and this returns once every file is in place."""
    if workers is not None and workers.parallel:
        return workers.write_run_figures(directory, result, robot, formats)
    return write_figures(directory, run_figures(result, robot), formats, processes=processes, costs=RUN_FIGURE_COSTS)


def balanced_groups(stems: Sequence[str], costs: dict[str, float], ways: int) -> list[list[str]]:
    """``stems`` split into ``ways`` groups of about equal total cost: most expensive first, each to the
    group with the least so far (an unknown stem costs as much as the dearest known one)."""
    dearest = max(costs.values(), default=1.0)
    groups: list[list[str]] = [[] for _ in range(max(1, ways))]
    load = [0.0] * len(groups)
    for stem in sorted(stems, key=lambda s: -costs.get(s, dearest)):
        g = load.index(min(load))
        groups[g].append(stem)
        load[g] += costs.get(stem, dearest)
    return groups


def write_figures(
    directory: str | Path,
    makers: dict,
    formats: Sequence[str] = DEFAULT_FORMATS,
    *,
    processes: int | None = None,
    costs: dict[str, float] | None = None,
) -> dict[str, list[Path]]:
    """Draw ``makers`` (``{stem: callable returning a Figure}``) and write each figure in ``formats``;
    returns ``{stem: files}`` in the order of ``makers``.

    The figures are shared out by :func:`balanced_groups` (``costs``: seconds or any relative measure per
    stem; default equal) among ``processes`` processes: this one and ``processes - 1`` forked from it
    after matplotlib is imported (default: as :class:`FigureWorkers`, 2 on two or more cores with
    :data:`BUSY_FREE_CORES` free, ``UNIMARCH_FIGURE_WORKERS``); serially here with 0 or 1, or where ``fork``
    is unavailable."""
    ways = _worker_count() if processes is None else int(processes)
    if ways < 2 or not hasattr(os, "fork"):
        return _draw_serially(directory, makers, formats)
    _import_matplotlib()  # once, before forking
    return _draw_forked(directory, makers, formats, balanced_groups(list(makers), costs or {}, ways))


def _write_run_figures_forked(directory, result, robot, formats, ways: int) -> dict[str, list[Path]]:
    """Worker side of :class:`FigureWorkers`: every run figure, drawn by :func:`_draw_forked` from this
    (warm) process."""
    return _draw_forked(
        directory, run_figures(result, robot), formats, balanced_groups(list(RUN_FIGURES), RUN_FIGURE_COSTS, ways)
    )


def _draw_serially(directory, makers: dict, formats) -> dict[str, list[Path]]:
    """``makers`` drawn one after the other in this process, the cyclic collector paused as in
    :func:`_draw_forked` but without a full collection first (after a simulation, with numpy, scipy and
    numba loaded, one costs ~0.1 s): what is alive is frozen, and after each figure a collection, which
    scans only what was made since (the figure's garbage, modules imported meanwhile), frees the
    figure and freezes the survivors."""
    import gc

    enabled = gc.isenabled()
    gc.freeze()
    gc.disable()
    try:
        files = {}
        for stem, make in makers.items():
            files[stem] = save_figure(make(), directory, stem, formats)
            gc.collect()
            gc.freeze()
        return files
    finally:
        gc.unfreeze()
        if enabled:
            gc.enable()


def _draw_forked(directory, makers: dict, formats, groups: list[list[str]]) -> dict[str, list[Path]]:
    """``makers`` drawn in one process per group of stems: this one (the first group) and one forked per
    other group. A child that fails has its figures drawn again here, so its error surfaces with its own
    traceback."""
    import gc

    # Drawing makes many short-lived artists; the cyclic collector scanning them (and matplotlib's modules)
    # cost ~10 % of the drawing time. These processes draw a handful of figures: collect what earlier calls
    # left, freeze the survivors (matplotlib's modules, the result), draw with the collector off.
    gc.collect()
    gc.freeze()
    gc.disable()
    try:
        return _draw_groups(directory, makers, formats, groups)
    finally:
        gc.enable()
        gc.unfreeze()


def _draw_groups(directory, makers: dict, formats, groups) -> dict[str, list[Path]]:
    children = []
    for group in groups[1:]:
        parent = os.getpid()
        pid = os.fork()
        if pid == 0:  # child: draw, then leave without running the parent's clean-up
            code = 1
            try:
                die_with_parent(parent)
                for stem in group:
                    save_figure(makers[stem](), directory, stem, formats)
                code = 0
            finally:
                os._exit(code)
        children.append((pid, group))
    files = {stem: save_figure(makers[stem](), directory, stem, formats) for stem in groups[0]}
    for pid, group in children:
        _, status = os.waitpid(pid, 0)
        for stem in group:
            file_list = [Path(directory) / f"{stem}.{fmt}" for fmt in formats]
            if status != 0 or not all(f.exists() for f in file_list):
                file_list = save_figure(makers[stem](), directory, stem, formats)
            files[stem] = file_list
    return {stem: files[stem] for stem in makers}


def _import_matplotlib() -> None:
    import matplotlib.backends.backend_agg  # noqa: F401 - what the figures need, imported before forking
    import matplotlib.figure  # noqa: F401


def warm_up(formats: Sequence[str] = DEFAULT_FORMATS) -> None:
    """Import matplotlib and draw a small figure with Unicode symbols, a log axis and a figure legend in
    each of ``formats`` (loads the fonts, their glyphs and the backends)."""
    import io

    fig, ax = subplots(figsize=(2, 1.5))
    place_grid(fig, 1, 1)
    ax.plot([0.0, 1.0], [0.1, 1.0], label="η₄")
    ax.set_ylabel("u₁ (m/s²)")
    set_log_scale(ax)
    ax.legend()
    fig.legend(handles=ax.get_lines(), loc="lower center")
    suptitle(fig, "t_f = 20 s")
    for fmt in formats:
        fig.savefig(io.BytesIO(), format=fmt)


def _warm_worker(formats: Sequence[str]) -> None:
    """The warm worker's first task: :func:`warm_up`, then collect and freeze what survives (matplotlib's
    modules and caches), so that :func:`_draw_forked` finds little to collect when the result arrives
    (its ``gc.collect()`` took ~40 ms in the critical path otherwise)."""
    import gc

    warm_up(formats)
    gc.collect()
    gc.freeze()


#: major ticks made ahead on each axis of the prepared run figures: the time axes of a run have five
#: (0, 5, .. 20 s for the paper's), their y axes five to eleven
PREPARED_TICKS = 5


def _prepare_run_figures(n: int) -> None:
    """The warm worker's second task: make the figures and axes of the run figures of ``n`` robots that do
    not depend on the result (:func:`~unimarch.viz.figures.run_figure_frames`), so that drawing begins
    with them made; then collect and freeze again (as :func:`_warm_worker`)."""
    import gc

    from .figures import run_figure_frames
    from .style import prepare_subplots

    prepare_subplots(run_figure_frames(n), ticks=PREPARED_TICKS)
    gc.collect()
    gc.freeze()


def die_with_parent(parent: int) -> None:
    """Make this (forked) process end when ``parent`` does, even if the parent is killed with SIGKILL, and
    leave SIGINT (Ctrl-C) to the parent.

    A worker blocked on its pipe would otherwise wait for good after its parent died (it holds both ends
    of the pipe itself). Linux: ``prctl(PR_SET_PDEATHSIG, SIGKILL)``; elsewhere a thread that watches the
    parent's pid.
    """
    import signal

    # Ctrl-C reaches the whole process group: the caller handles it (and ends its workers); a worker that
    # took it too would print a traceback from inside concurrent.futures
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(1, signal.SIGKILL, 0, 0, 0) != 0:  # 1 = PR_SET_PDEATHSIG
            raise OSError(ctypes.get_errno(), "prctl")
    except (OSError, AttributeError):
        import threading
        import time

        def watch():
            while os.getppid() == parent:
                time.sleep(0.5)
            os._exit(1)

        threading.Thread(target=watch, daemon=True).start()
    if os.getppid() != parent:  # the parent died before the signal was armed
        os._exit(1)


class FigureWorkers:
    """Processes that draw run figures in parallel with each other and with the caller.

    Started before the simulation (``with FigureWorkers(): ...``), one worker imports matplotlib and warms
    its caches while the caller simulates (and, after :meth:`prepare`, makes the figures that do not
    depend on the result); :meth:`write_run_figures` hands it the result, and it forks
    into ``processes`` drawing processes (largest figures first, dealt in turn) and waits for all of them.
    Processes are forked (POSIX ``fork``), so nothing is imported twice; where ``fork`` is unavailable,
    on one core, when the load average leaves less than :data:`BUSY_FREE_CORES` of a core free (unless
    ``UNIMARCH_FIGURE_WORKERS`` sets the count), or with ``UNIMARCH_FIGURE_WORKERS=0``, ``parallel`` is
    False and figures are drawn in the calling process. Files are written by the workers into the caller's
    directory, each atomically (temporary file + rename), so a directory made by
    :func:`unimarch.study.output.atomic_directory` is complete when it is renamed into place.
    """

    def __init__(
        self, processes: int | None = None, *, formats: Sequence[str] = DEFAULT_FORMATS, robots: int | None = None
    ):
        self.processes = _worker_count() if processes is None else int(processes)
        self.formats = tuple(formats)  # the formats to warm up for
        self.robots = robots  # given: the run figures' frames are made on entry (:meth:`prepare`)
        self._pool = None
        self._warm, self._pending = [], {}

    @property
    def parallel(self) -> bool:
        return self._pool is not None

    def __enter__(self) -> FigureWorkers:
        import multiprocessing

        if self.processes >= 1 and "fork" in multiprocessing.get_all_start_methods():
            from concurrent.futures import ProcessPoolExecutor

            # one warm worker; it forks the other drawing processes once matplotlib is imported (cheap)
            self._pool = ProcessPoolExecutor(
                1, mp_context=multiprocessing.get_context("fork"), initializer=die_with_parent, initargs=(os.getpid(),)
            )
            self._warm = [self._pool.submit(_warm_worker, self.formats)]
            if self.robots is not None:
                self.prepare(self.robots)
        return self

    def __exit__(self, kind, *exc) -> None:
        if self._pool is None:
            return
        if kind is not None:  # an error or Ctrl-C: the figures are not wanted, end the workers now
            for process in list(getattr(self._pool, "_processes", {}).values()):
                process.terminate()
            self._pool.shutdown(wait=False, cancel_futures=True)
        else:
            self._pool.shutdown(wait=True, cancel_futures=True)
        self._pool = None

    def prepare(self, robots: int) -> None:
        """Have the warm worker make, after its warm-up and before the result arrives, the figures and axes
        of the run figures of ``robots`` robots that do not depend on the result (the figures drawn are
        the same as without; a no-op when not :attr:`parallel`)."""
        if self._pool is not None:
            self._warm.append(self._pool.submit(_prepare_run_figures, int(robots)))

    def start_run_figures(self, directory, result, robot=None, formats=DEFAULT_FORMATS) -> None:
        """Hand out the figures of :func:`write_run_figures` now and return; that call then waits."""
        if self._pool is None:
            return
        key = (str(directory), tuple(formats))
        self._pending[key] = self._pool.submit(
            _write_run_figures_forked, Path(directory), result, robot, tuple(formats), self.processes
        )

    def write_run_figures(self, directory, result, robot=None, formats=DEFAULT_FORMATS) -> dict[str, list[Path]]:
        key = (str(directory), tuple(formats))
        if key not in self._pending:
            self.start_run_figures(directory, result, robot, formats)
        future = self._pending.pop(key)
        for f in self._warm:
            f.result()
        return future.result()


def _worker_count() -> int:
    env = os.environ.get("UNIMARCH_FIGURE_WORKERS", "").strip()
    if env.isdigit():  # drawing processes; 0 draws in the calling process
        return int(env)
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return 2 if cores >= 2 and _free_cores(cores) >= BUSY_FREE_CORES else 0


#: drawing processes are forked only when the 1-minute load average leaves at least this much of a core
#: free: on a loaded machine they find no free core and cost more than they save (docs/performance.md:
#: serial drawing was 0.91x the CPU seconds and 0.92x the wall time of the workers at load 9 on 2 cores;
#: at load 1.4 the workers saved 20 % of the wall time)
BUSY_FREE_CORES = 0.5


def _free_cores(cores: int) -> float:
    """Cores the 1-minute load average leaves free (``cores`` where the platform has no load average)."""
    try:
        return cores - os.getloadavg()[0]
    except (AttributeError, OSError):
        return float(cores)
