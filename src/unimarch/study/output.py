"""Writing results: one output directory per run, created atomically.

A run writes into a hidden temporary directory beside the target and renames it into place only when
everything is written, so a failed run leaves nothing half-written, and an existing directory is replaced
only with ``force``.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import tomli_w

from ..errors import InputError
from ..model.formation import paper_number
from ..model.switching import Mode
from ..sim.result import MetricSamples, SimulationResult, SwitchEvent

__all__ = [
    "RESULTS",
    "default_directory",
    "atomic_directory",
    "check_target",
    "remove_stale_temporaries",
    "write_json",
    "write_timeseries_csv",
    "save_run",
    "load_result",
    "LARGE_OUTPUT_BYTES",
    "large_output_note",
]

#: data files above this many bytes in all are announced before the run starts
LARGE_OUTPUT_BYTES = 100e6

_SAMPLE_FIELDS = ("t", "weight", "total_error", "xi", "u", "w", "min_distance", "closest", "scale")
CSV_COLUMNS = ("t", "robot", "x", "y", "xi", "theta", "u", "w", "mode", "ex", "ey")


#: Where a command writes when given no ``--out`` (relative to the working directory).
RESULTS = Path("results")


def default_directory(label: str, *parts: str, when: float | None = None) -> Path:
    """``results/<slug of label>-<parts>-<time>``: the default output directory of a run.

    ``label`` is text from a scenario (its name), so it only names: :func:`unimarch.validate.slug` keeps
    letters, digits, ``-``, ``_`` and ``.``, so the directory always lies directly inside ``results/``,
    whatever the name says (``../x``, ``/etc/x``, empty, thousands of characters).

    Parameters
    ----------
    label : str
        The scenario's name.
    *parts : str
        What follows the name (a law), also slugged.
    when : float, optional
        The time stamp's epoch seconds (default: now).

    Returns
    -------
    Path
        A relative path, one level below :data:`RESULTS`.
    """
    import time

    from ..validate import slug

    stamp = time.strftime("%Y%m%d-%H%M%S", time.localtime(when))
    name = "-".join([slug(label), *(slug(p, fallback="x") for p in parts), stamp])
    target = RESULTS / name
    if target.parent != RESULTS or name.startswith(("-", ".")):  # the slug's promise, checked where it matters
        raise AssertionError(f"default output directory {str(target)!r} is not directly inside {RESULTS}/")
    return target


def large_output_note(scenario, *, timeseries: bool = True) -> str | None:
    """The line a run prints before it starts when its data files will take more than
    :data:`LARGE_OUTPUT_BYTES` (``result.npz`` and, with ``timeseries``, ``timeseries.csv``; estimated), else
    None."""
    from ..sim.budget import estimate_output_bytes, format_bytes, run_points

    s = scenario.simulation
    points = run_points(s.method, s.t_final, dt=s.dt, output_dt=s.output_dt, control_period=s.control_period)
    sizes = estimate_output_bytes(scenario.controller.n, *points)
    if not timeseries:
        sizes.pop("timeseries.csv")
    total = sum(sizes.values())
    if total <= LARGE_OUTPUT_BYTES:
        return None
    parts = ", ".join(f"{name} {format_bytes(size)}" for name, size in sizes.items())
    return (
        f"this run will write about {format_bytes(total)} of data ({parts}; {scenario.controller.n} robots x "
        f"{points[0]} output points); raise simulation.output_dt to write less"
    )


def check_target(path: Path, force: bool) -> None:
    """Refuse early (before any work) an output directory that exists without ``force`` or cannot be made."""
    path = Path(path)
    if path.exists() and not force:
        raise InputError(f"output directory {str(path)!r} exists; choose another --out or pass --force to replace it")
    if path.exists() and not path.is_dir():
        raise InputError(f"output path {str(path)!r} exists and is not a directory; choose another --out")
    ancestor = path.absolute().parent
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise InputError(
            f"output directory {str(path)!r} cannot be created: {str(ancestor)!r} is a file; choose another --out"
        )
    try:  # the only reliable test of writability (root, read-only mounts, /proc): make and remove a directory
        os.rmdir(tempfile.mkdtemp(prefix=".unimarch-probe-", dir=ancestor))
    except OSError as exc:
        raise InputError(
            f"output directory {str(path)!r} cannot be created in {str(ancestor)!r}: "
            f"{exc.strerror}; choose another --out"
        ) from None


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale_temporaries(path: Path) -> list[Path]:
    """Remove the temporary directories that killed runs into ``path`` left beside it; returns them."""
    removed = []
    for prefix in (f".{path.name}.tmp-", f".{path.name}.old-"):
        for stale in path.parent.glob(f"{prefix}*"):
            pid = stale.name[len(prefix) :].split("-", 1)[0]
            if pid.isdigit() and not _pid_alive(int(pid)):
                shutil.rmtree(stale, ignore_errors=True)
                removed.append(stale)
    return removed


@contextlib.contextmanager
def atomic_directory(path: str | Path, *, force: bool = False) -> Iterator[Path]:
    """Yield a temporary directory that becomes ``path`` when the block completes without error.

    The temporary directory is named after this process (``.NAME.tmp-PID-...``), so that one left by a
    killed run is recognised and removed by the next run into the same place.
    """
    path = Path(path)
    check_target(path, force)
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(path)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.tmp-{os.getpid()}-", dir=path.parent))
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o777 & ~umask)  # mkdtemp makes it 0700; the result should look like any new directory
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    old = None
    if path.exists():
        old = path.parent / f".{path.name}.old-{os.getpid()}"
        os.replace(path, old)
    os.replace(tmp, path)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def _json_default(obj):
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def dumps(obj) -> str:
    return json.dumps(obj, indent=2, default=_json_default, allow_nan=False) + "\n"


def write_json(obj, file: Path) -> None:
    file.write_text(dumps(obj), encoding="utf-8")


#: rows of timeseries.csv formatted at a time (Python objects of ~0.4 kB per row while formatting)
CSV_CHUNK_ROWS = 50_000


def write_timeseries_csv(result: SimulationResult, file: Path, *, chunk: int = CSV_CHUNK_ROWS) -> None:
    """One row per time sample and robot: t, robot (paper number), x, y, xi, theta, u, w, mode, ex, ey.

    Written about ``chunk`` rows (whole time samples) at a time, so that memory stays bounded for long
    outputs and large groups alike."""
    T, n = result.modes.shape
    step = max(1, chunk // max(n, 1))
    with file.open("w", encoding="utf-8", newline="\n") as fh:
        fh.write(",".join(CSV_COLUMNS) + "\n")
        for a in range(0, T, step):
            b = min(T, a + step)
            names = np.where(result.modes[a:b] == Mode.ETA4, "eta4", result.law).reshape(-1)
            robot = np.tile(np.arange(1, n + 1), b - a)
            t = np.repeat(result.t[a:b], n)
            num = np.concatenate([result.states[a:b].reshape(-1, 4), result.inputs[a:b].reshape(-1, 2)], axis=1)
            err = result.errors[a:b].reshape(-1, 2)
            # Python floats and ints (tolist) format like numpy's scalars, several times faster
            rows = zip(t.tolist(), robot.tolist(), num.tolist(), names.tolist(), err.tolist(), strict=True)
            fh.writelines(
                f"{ti:.10g},{ri},{s[0]:.12g},{s[1]:.12g},{s[2]:.12g},{s[3]:.12g},"
                f"{s[4]:.12g},{s[5]:.12g},{name},{e[0]:.12g},{e[1]:.12g}\n"
                for ti, ri, s, name, e in rows
            )


def save_result_arrays(result: SimulationResult, file: Path) -> None:
    """Exact arrays of a result (``result.npz``), so figures can be redrawn without simulating again.

    Uncompressed: float arrays deflate by 20 % (the paper run, 3.0 -> 2.4 MB) to 45 % (a long rk4 run of
    8 robots, 21 -> 12 MB), and compressing cost ~0.1 s per 3 MB, more than the rest of writing a run."""
    switches = np.array([tuple(ev) for ev in result.switches], dtype=float).reshape(-1, 4)
    np.savez(
        file,
        t=result.t,
        states=result.states,
        inputs=result.inputs,
        modes=result.modes,
        path=result.path,
        desired=result.desired,
        errors=result.errors,
        initial_modes=result.initial_modes,
        switches=switches,
        **result.formation.to_arrays(),
        law=np.array(result.law),
        method=np.array(result.method),
        **({"realised": result.realised} if result.realised is not None else {}),
        **(
            {
                f"samples_{k}": getattr(result.samples, k)
                for k in _SAMPLE_FIELDS
                if getattr(result.samples, k) is not None
            }
            if result.samples
            else {}
        ),
    )


def load_result(file: str | Path) -> SimulationResult:
    """Read back what :func:`save_result_arrays` wrote (a run directory's ``result.npz``).

    Parameters
    ----------
    file : str or Path
        The ``.npz`` file.

    Returns
    -------
    SimulationResult
        The arrays, formation, law, method, switching log and (if saved) metric samples as written; ``notes``
        and a testbed run's extra fields are not stored, so they come back empty / as a plain result.

    Raises
    ------
    OSError
        The file cannot be read.
    KeyError
        An ``.npz`` that :func:`save_result_arrays` did not write.
    """
    from ..model.formation import Formation

    with np.load(file) as data:
        formation = Formation.from_arrays(data)
        switches = tuple(SwitchEvent(float(a), int(b), int(c), int(d)) for a, b, c, d in data["switches"])
        samples = (
            MetricSamples(**{k: data[f"samples_{k}"] for k in _SAMPLE_FIELDS if f"samples_{k}" in data.files})
            if "samples_t" in data.files
            else None
        )
        return SimulationResult(
            samples=samples,
            t=data["t"],
            states=data["states"],
            inputs=data["inputs"],
            modes=data["modes"],
            path=data["path"],
            desired=data["desired"],
            errors=data["errors"],
            initial_modes=data["initial_modes"],
            switches=switches,
            formation=formation,
            law=str(data["law"]),
            method=str(data["method"]),
            realised=data["realised"] if "realised" in data.files else None,
        )


def save_run(
    directory: Path, scenario_data: dict, result: SimulationResult, metrics: dict, *, timeseries: bool = False
) -> None:
    """Write ``scenario.toml``, ``metrics.json``, ``switches.csv`` and ``result.npz`` (which holds every
    trajectory), and ``timeseries.csv`` (the same trajectories as text) where ``timeseries`` is True."""
    (directory / "scenario.toml").write_text(tomli_w.dumps(scenario_data), encoding="utf-8")
    if timeseries:
        write_timeseries_csv(result, directory / "timeseries.csv")
    write_json(metrics, directory / "metrics.json")
    with (directory / "switches.csv").open("w", encoding="utf-8") as fh:
        fh.write("t,robot,from,to\n")
        for ev in result.switches:
            fh.write(f"{ev.t:.12g},{paper_number(ev.robot)},{Mode(ev.old).name.lower()},{Mode(ev.new).name.lower()}\n")
    save_result_arrays(result, directory / "result.npz")
