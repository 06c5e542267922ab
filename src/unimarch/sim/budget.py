"""Settings that cannot give a meaningful run, and runs too large to hold, refused before any work.

:func:`check_run` is called by :func:`unimarch.sim.simulate.simulate` before it allocates anything:

* steps, control periods and output intervals longer than the horizon;
* a fixed RK4 step beyond RK4's stability bound for the closed loop's error dynamics, and a sampled-data
  period beyond the bound of the linearised sampled loop (the eigenvalues are exact in the marching mode:
  eqs. (10)-(12) make the error dynamics linear, blocks ``s^2 + k1 s + k0``, ``s^2 + c1 s + c0``, and
  eta4's ``s + q0`` of Theorem 2);
* an estimate of the memory a run needs above :data:`DEFAULT_MEMORY_LIMIT_GB` (``simulation.memory_limit``).

The memory estimate (:func:`estimate_run_bytes`) is of the peak resident size, without the shared
libraries' file pages (which the page cache can drop), of the whole process that simulates a run,
computes its metrics and writes its data files: the interpreter with the libraries the engine loads,
numba compiling the kernels on a cache miss (:data:`COMPILE_BYTES`, counted unless told otherwise), the
kernels' recording (states and inputs at every output and metric point), the result's desired positions
and errors, the metric samples, the metrics' temporaries and the rows of
``timeseries.csv`` being formatted. Its coefficients were measured (peak RSS, n = 3 ... 1000 robots;
``tests/sim/test_budget_memory.py`` holds the estimate above the measured peak and within 2x of it, with
the kernels cached and with an empty kernel cache). :func:`estimate_output_bytes` is what the data files
will take on disk.

It returns notes for settings that were adjusted (a step that does not divide the horizon or the output
interval), which the command line prints.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np

from ..errors import InputError
from .settings import DEFAULT_MEMORY_LIMIT_GB, GRID_SLACK, SimulationSettings, step_count, with_overrides

__all__ = [
    "DEFAULT_MEMORY_LIMIT_GB",
    "check_run",
    "rk4_stable_step",
    "sampled_stable_period",
    "run_points",
    "estimate_run_bytes",
    "COMPILE_BYTES",
    "estimate_output_bytes",
    "format_bytes",
    "check_memory",
]

# Peak resident bytes of the process's own (anonymous) memory, measured (see the module docstring), with about
# 10 % margin; the shared libraries' file pages (another 30-150 MB, as many as the page cache holds) are not
# counted: the page cache can drop them.
#: the interpreter with numpy, scipy, numba and the package, the kernels loaded from the cache (~80 MB)
_BASE_COMPILED = 95e6
#: numba compiling the kernels a run calls, on a cache miss: measured +150 MB (rk4) and +162 MB (sampled) for
#: the paper's 3 robots, +124 and +137 MB for 100 robots (the *_swept kernels; +274 and +305 MB before they
#: were kernels of their own), 2026-12-25 (tests/sim/test_budget_memory.py); with about 20 % margin
COMPILE_BYTES = 200e6
#: the interpreter with numpy and scipy only (the numpy engine)
_BASE_NUMPY = 60e6
#: per robot and output point: states 4 + inputs 2 + desired 2 + errors 2 floats and a mode byte (81), the
#: desired positions' temporaries; the numpy engine also holds the per-step arrays it stacks
_BYTES_PER_OUTPUT = {"compiled": 100, "numpy": 160}
#: per robot and metric point: the compiled engine records states and inputs (48) and the metrics take
#: |u| and the two wheel speeds (24); the numpy engine stacks its per-step lists and forms the errors (6)
_BYTES_PER_METRIC = {"compiled": 85, "numpy": 320}
#: rows of timeseries.csv formatted at a time (study.output.CSV_CHUNK_ROWS) and their Python objects
_CSV_ROWS, _BYTES_PER_CSV_ROW = 50_000, 700
#: on disk: a timeseries.csv row (11 columns, floats with 12 digits) and result.npz per robot
_CSV_ROW_BYTES = 150
_NPZ_BYTES_PER_OUTPUT, _NPZ_BYTES_PER_METRIC = 81, 24


def _rk4_amplification(z: complex) -> float:
    return abs(1 + z + z * z / 2 + z**3 / 6 + z**4 / 24)


def _eigenvalues(gains) -> list[complex]:
    if hasattr(gains, "eigenvalues"):  # a baseline law's own rates (unimarch.model.frontpoint, .tracking)
        return list(gains.eigenvalues())
    lam = []
    for b, a in ((gains.k1, gains.k0), (gains.c1, gains.c0)):
        lam.extend(np.roots([1.0, b, a]).astype(complex).tolist())
    lam.append(complex(-gains.q0))
    return lam


def _design_gains(gains):
    """The design gains as a hashable namespace (None for a baseline law's own rates, which are not cached)."""
    if hasattr(gains, "eigenvalues"):
        return None
    return _Gains5(float(gains.k0), float(gains.k1), float(gains.c0), float(gains.c1), float(gains.q0))


class _Gains5(NamedTuple):
    k0: float
    k1: float
    c0: float
    c1: float
    q0: float


def _cached(kind: str, gains, compute) -> float:
    """``compute(gains)`` memoised on the design gains (the bisections, ~0.5 ms a call, are deterministic;
    sweeps ask the same again); ``functools.lru_cache`` keeps it bounded and thread-safe."""
    key = _design_gains(gains)
    return compute(gains) if key is None else _BOUND[kind](key)


def rk4_stable_step(gains) -> float:
    """The largest RK4 step (s) stable for every eigenvalue of the error dynamics (inf if none is stable)."""
    return _cached("rk4", gains, _rk4_bisect)


def _rk4_bisect(gains) -> float:
    """:func:`rk4_stable_step` computed (bisection on every eigenvalue)."""
    bound = math.inf
    for lam in _eigenvalues(gains):
        if lam.real >= 0:
            continue
        lo, hi = 0.0, 10.0 / abs(lam)  # |R(h lam)| <= 1 on a connected interval [0, h_max]
        for _ in range(80):
            mid = (lo + hi) / 2
            lo, hi = (mid, hi) if _rk4_amplification(mid * lam) <= 1.0 else (lo, mid)
        bound = min(bound, lo)
    return bound


def _sampled_radius(b: float, a: float, period: float) -> float:
    """Spectral radius of the error dynamics e'' = -b e' - a e with the acceleration held over a period."""
    T = period
    M = np.array([[1 - a * T * T / 2, T - b * T * T / 2], [-a * T, 1 - b * T]])
    return float(np.max(np.abs(np.linalg.eigvals(M))))


def sampled_stable_period(gains) -> float:
    """The largest control period (s) for which the linearised sampled loop is stable (bisection)."""
    return _cached("sampled", gains, _sampled_bisect)


def _sampled_bisect(gains) -> float:
    """:func:`sampled_stable_period` computed (bisection)."""
    if hasattr(gains, "eigenvalues"):  # first-order rates lam with the input held: |1 + lam T| < 1
        return min((2.0 / -lam.real for lam in gains.eigenvalues() if lam.real < 0), default=math.inf)

    def stable(T):
        return (
            all(_sampled_radius(b, a, T) < 1.0 for b, a in ((gains.k1, gains.k0), (gains.c1, gains.c0)))
            and abs(1 - gains.q0 * T) < 1.0
        )

    lo, hi = 0.0, 10.0 / max(gains.k1, gains.c1, gains.q0, math.sqrt(max(gains.k0, gains.c0)), 1e-9)
    if stable(hi):
        return math.inf
    for _ in range(80):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo


_BOUND = {
    "rk4": functools.lru_cache(maxsize=64)(lambda g: _rk4_bisect(g)),
    "sampled": functools.lru_cache(maxsize=64)(lambda g: _sampled_bisect(g)),
}


def _positive_gains(gains) -> bool:
    if hasattr(gains, "eigenvalues"):
        return all(lam.real < 0 for lam in gains.eigenvalues())
    return min(gains.k0, gains.k1, gains.c0, gains.c1, gains.q0) > 0


def format_bytes(n: float) -> str:
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n / 1e3:.3g} kB"


def estimate_run_bytes(
    n: int, output_points: int, metric_points: int, *, compiled: bool = True, compiling: bool = True
) -> float:
    """Peak resident memory (bytes) of a process that simulates a run, computes its metrics and writes its
    data files (module docstring).

    Parameters
    ----------
    n : int
        Robots.
    output_points : int
        Points of the output grid.
    metric_points : int
        The method's own metric points (:class:`~unimarch.sim.result.MetricSamples`).
    compiled : bool
        The compiled engine (numba loaded) rather than the numpy reference.
    compiling : bool
        With the compiled engine, count numba compiling the kernels (:data:`COMPILE_BYTES`): the default,
        because whether the kernel cache holds a run's kernels is known only when they are called. False
        for a process whose kernels are cached (a warm run's peak is about half a cold one's at small n).

    Returns
    -------
    float
        Bytes.
    """
    kind = "compiled" if compiled else "numpy"
    rows = min(output_points * n, _CSV_ROWS)
    return (
        ((_BASE_COMPILED + (COMPILE_BYTES if compiling else 0.0)) if compiled else _BASE_NUMPY)
        + rows * _BYTES_PER_CSV_ROW
        + output_points * (n * _BYTES_PER_OUTPUT[kind] + 6 * 8)
        + metric_points * (n * _BYTES_PER_METRIC[kind] + 6 * 8)
    )


def estimate_output_bytes(n: int, output_points: int, metric_points: int) -> dict[str, float]:
    """What a run's data files take on disk (bytes): ``timeseries.csv`` (one row per robot and output point)
    and ``result.npz`` (the output arrays and the metric samples)."""
    return {
        "timeseries.csv": float(output_points * n * _CSV_ROW_BYTES),
        "result.npz": float(
            output_points * (n * _NPZ_BYTES_PER_OUTPUT + 6 * 8) + metric_points * (n * _NPZ_BYTES_PER_METRIC + 4 * 8)
        ),
    }


def run_points(method: str, t_final: float, *, dt: float, output_dt: float, control_period: float) -> tuple[int, int]:
    """``(output points, metric points)`` of a run with valid settings (as the methods lay them out).

    For ``"continuous"`` the metric points are an estimate (5 Gauss-Legendre nodes per solver step, steps
    rarely shorter than ~1 ms on average).
    """
    if method == "rk4":
        steps = step_count(t_final, dt)
        h = t_final / steps
        every = max(1, int(round(output_dt / h))) if output_dt >= h else 1
        return steps // every + 2, steps + 1
    if method in ("sampled", "physics"):
        samples = step_count(t_final, control_period)
        return samples * step_count(control_period, output_dt) + 1, samples * 10 + 1
    return step_count(t_final, output_dt) + 1, int(5 * t_final / 1e-3) + 1


def check_memory(estimate: float, limit_gb: float, what: str, fix: str) -> None:
    """Refuse (InputError) when ``estimate`` bytes exceed ``limit_gb``."""
    if estimate > limit_gb * 1e9:
        raise InputError(
            f"{what} needs about {format_bytes(estimate)} of memory, above the limit of "
            f"{limit_gb:g} GB (simulation.memory_limit); {fix}"
        )


def check_run(
    controller, settings: SimulationSettings | None = None, *, compiled: bool = True, **overrides
) -> list[str]:
    """Refuse settings that cannot give a meaningful run; return notes on the adjusted ones.

    Parameters
    ----------
    controller : GroupController
        Its number of robots and gains set the memory estimate and the stability bounds.
    settings : SimulationSettings, optional
        The run's settings (default :data:`~unimarch.sim.settings.DEFAULTS`), the value
        :func:`unimarch.sim.simulate.simulate` takes.
    compiled : bool
        The run takes the compiled engine (the memory estimate's interpreter then loads numba).
    **overrides
        Fields of ``settings`` to replace, e.g. ``t_final=5.0``.

    Returns
    -------
    list of str
        Notes on settings that will be adjusted (a step that does not divide the horizon, ...).

    Raises
    ------
    InputError
        Steps, periods or output intervals longer than the horizon or beyond the method's stability bound,
        or a memory estimate above ``memory_limit``.
    """
    s = with_overrides(settings, "check_run", **overrides)
    t_final, method, dt, output_dt = s.t_final, s.method, s.dt, s.output_dt
    control_period, memory_limit = s.control_period, s.memory_limit
    notes: list[str] = []

    def positive(name, value):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise InputError(f"simulation.{name} must be a finite number > 0 (seconds); got {value!r}")

    def within_horizon(name, value, what):
        if value > t_final * (1 + GRID_SLACK):
            raise InputError(
                f"simulation.{name} = {value:g} s is longer than the horizon simulation.t_final = "
                f"{t_final:g} s ({what}); choose simulation.{name} <= {t_final:g}"
            )

    positive("output_dt", output_dt)
    within_horizon("output_dt", output_dt, "no output between the start and the end")
    n, gains = controller.n, controller.gains
    if method == "rk4":
        positive("dt", dt)
        within_horizon("dt", dt, "not a single step inside the run")
        steps = step_count(t_final, dt)
        h = t_final / steps
        if abs(h - dt) > GRID_SLACK * dt:
            notes.append(
                f"simulation.dt = {dt:g} s does not divide t_final = {t_final:g} s: the step is "
                f"{h:.6g} s ({steps} steps)"
            )
        if _positive_gains(gains):
            h_max = rk4_stable_step(gains)
            if h > h_max:
                raise InputError(
                    f"simulation.dt = {dt:g} s is beyond RK4's stability bound {h_max:.3g} s for these gains "
                    "(the error dynamics' eigenvalues of eqs. (10)-(12) and eta4's -q0); choose simulation.dt "
                    f"<= {h_max / 10:.2g} for an accurate run"
                )
        every = max(1, int(round(output_dt / h))) if output_dt >= h else 1
        if output_dt >= h and abs(every * h - output_dt) > 1e-6 * output_dt:
            notes.append(
                f"simulation.output_dt = {output_dt:g} s is not a multiple of the step {h:.6g} s: "
                f"outputs every {every} steps ({every * h:.6g} s)"
            )
    elif method in ("sampled", "physics"):
        positive("control_period", control_period)
        within_horizon("control_period", control_period, "not a single control period inside the run")
        if _positive_gains(gains):
            t_max = sampled_stable_period(gains)
            if control_period > t_max:
                raise InputError(
                    f"simulation.control_period = {control_period:g} s is beyond the stability bound {t_max:.3g} s "
                    "of the sampled loop for these gains (linearised error dynamics with the input held); choose "
                    f"simulation.control_period <= {t_max / 5:.2g}"
                )
        sub = step_count(control_period, output_dt)
        if abs(control_period / sub - output_dt) > 1e-6 * output_dt and output_dt < control_period:
            notes.append(
                f"simulation.output_dt = {output_dt:g} s does not divide the control period "
                f"{control_period:g} s: outputs every {control_period / sub:.6g} s ({sub} per period)"
            )
    output_points, metric_points = run_points(
        method, t_final, dt=dt, output_dt=output_dt, control_period=control_period
    )
    estimate = estimate_run_bytes(n, output_points, metric_points, compiled=compiled)
    check_memory(
        estimate,
        memory_limit,
        f"this run ({n} robots, {output_points} output points)",
        "raise simulation.output_dt, shorten simulation.t_final or raise simulation.memory_limit",
    )
    return notes
