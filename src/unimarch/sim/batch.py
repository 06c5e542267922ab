"""The Python side of the compiled engine: time grids, path tables, batches of runs and their results.

:func:`run_batch` runs ``R`` independent closed loops with the kernels of :mod:`unimarch.sim.kernels`
(chosen by ``kernel="auto"``: scalar, SIMD blocks or robot lanes), :func:`simulate_engine` one recorded
run as a :class:`~unimarch.sim.result.SimulationResult`, and :func:`compiled_rhs` the right-hand side of
the continuous solver. Kernels are compiled on first use into a cache keyed by their sources
(:mod:`unimarch.sim.kernels.cache`).

Divergence is the reference's: a state component non-finite or beyond
:data:`unimarch.sim.result.DIVERGENCE_BOUND` stops the run (:class:`SimulationError` for one run, a
status per run in a batch).
"""

from __future__ import annotations

import functools
import json
import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..model.switching import Mode, heading_reference
from ..model.unicycle import XI, ZOH_QUADRATURE_NODES, ZOH_QUADRATURE_WEIGHTS
from .buffers import packed_zeros
from .kernels.layout import (
    BODY_COLUMNS,
    C0,
    C1,
    CODE,
    CONTACT_DISTANCE,
    CONTACT_PAIR_I,
    CONTACT_PAIR_J,
    CONTACT_TIME,
    DDM_X,
    DDM_Y,
    DELTA,
    DELTA_EXIT,
    DM_X,
    DM_Y,
    FAIL_ROBOT,
    FAIL_STEP,
    FF_THETA,
    FF_XI,
    FINAL_ERROR,
    FIRST_CONTACT_T,
    GAIN_COLUMNS,
    HALF_AXLE,
    J_INTEGRAL,
    K0,
    K1,
    LAW_CODES,
    LOG_FIELDS,
    LOG_FULL,
    LOG_LENGTH,
    M_X,
    M_Y,
    MAX_ERROR,
    MIN_DISTANCE,
    MIN_DISTANCE_T,
    MIN_PAIR_I,
    MIN_PAIR_J,
    NONFINITE,
    OK,
    PEAK_ABS_U,
    PEAK_ABS_W,
    PEAK_ABS_XI,
    PEAK_WHEEL_LEFT,
    PEAK_WHEEL_RIGHT,
    Q0,
    ROBOT_METRICS,
    RUN_METRICS,
    SETTLING_TIME,
    STATUS_FIELDS,
    TABLE_COLUMNS,
    THETA_D,
    THRESHOLD_COLUMNS,
    TIME_IN_ETA4,
    WHEEL_RADIUS,
    XI_D,
    Formation,
    GraphFormation,
    LawParams,
    Outcome,
    RK4Grid,
)
from .result import METRIC_SUBSTEPS, MetricSamples, SimulationResult, SwitchEvent, divergence_error, trapezoid_weights
from .settings import SimulationSettings, step_count, with_overrides

__all__ = [
    "Grid",
    "BatchResult",
    "path_table",
    "run_batch",
    "simulate_engine",
    "compiled_rhs",
    "PATH_CODES",
    "KERNELS",
    "OK",
    "NONFINITE",
    "graph_formation",
    "compiled_graph",
    "wheel_speed_peaks",
]

#: what ``run_batch(kernel=...)`` accepts
KERNELS = ("auto", "scalar", "simd", "lanes")
#: robots from which ``kernel="auto"`` runs a single RK4 run on the robot lanes
LANES_FROM = 32


def path_table(path, times: np.ndarray, theta_reading: str, eta4_reading: str) -> np.ndarray:
    """The path table ``(G, TABLE_COLUMNS)`` at ``times``: m, m', m'', eq. (17)'s ``h_d`` and (15)'s feed-forward.

    Computed by the reference functions themselves, so both engines see the same numbers; columns as named
    in :mod:`unimarch.sim.kernels.layout`.
    """
    m, dm, ddm = path.evaluate(np.asarray(times, dtype=float))
    ref = heading_reference(dm, ddm, theta_reading)
    if eta4_reading == "derivative":
        ff_xi, ff_th = ref.xi_dot, ref.theta_dot
    else:
        ff_xi, ff_th = ref.xi, ref.theta
    tab = np.empty((len(times), TABLE_COLUMNS))
    tab[:, M_X], tab[:, M_Y], tab[:, DM_X], tab[:, DM_Y] = m[:, 0], m[:, 1], dm[:, 0], dm[:, 1]
    tab[:, DDM_X], tab[:, DDM_Y] = ddm[:, 0], ddm[:, 1]
    tab[:, XI_D], tab[:, THETA_D], tab[:, FF_XI], tab[:, FF_THETA] = ref.xi, ref.theta, ff_xi, ff_th
    return tab


_TABLES: dict = {}
_TABLES_MAX = 8


def _cached_table(path, grid, theta_reading, eta4_reading) -> np.ndarray:
    """:func:`path_table` at ``grid.table_times()``, memoised on the path's spec and the grid (sweeps and
    repeated runs reuse it; the times are computed only where the table is: 2 x 10^4 of them for 20 s at 1 ms)."""
    try:
        spec = json.dumps(path.to_spec(), sort_keys=True)
    except (AttributeError, TypeError, ValueError):
        return path_table(path, grid.table_times(), theta_reading, eta4_reading)
    key = (
        type(path).__name__,
        spec,
        grid.method,
        grid.t_final,
        grid.h,
        grid.steps,
        grid.every,
        theta_reading,
        eta4_reading,
    )
    tab = _TABLES.get(key)
    if tab is None:
        # shared: the kernels only read it; not marked read-only, which numba would type (and compile) apart
        tab = path_table(path, grid.table_times(), theta_reading, eta4_reading)
        if len(_TABLES) >= _TABLES_MAX:
            _TABLES.pop(next(iter(_TABLES)))
        _TABLES[key] = tab
    return tab


def _sub_points(period: float, t_final: float, samples: int, sub: int) -> np.ndarray:
    """``t_k + (j / sub) min(T, t_final - t_k)`` for every sample ``k`` and ``j < sub``, then ``t_final``:
    the same floats as the reference's loop (:mod:`unimarch.sim.sampled`), without a Python loop."""
    t = np.arange(samples) * period
    span = np.minimum(period, t_final - t)
    frac = np.arange(sub) / sub
    return np.append((t[:, None] + frac[None, :] * span[:, None]).reshape(-1), t_final)


@dataclass(frozen=True)
class Grid:
    """The fixed time grid of a method: steps, output spacing and the times the path table needs."""

    method: str
    t_final: float
    h: float  # RK4 step or control period
    steps: int  # RK4 steps or samples
    every: int  # RK4: output every `every` steps; sampled: outputs per sample

    @functools.cached_property
    def output_t(self) -> np.ndarray:
        """The output instants: RK4 every ``every``-th step and ``t_final``; sampled ``every`` points per
        sample and ``t_final``. Computed when first asked for: a metrics-only :func:`run_batch` does not ask (its
        :meth:`BatchResult.metrics` reads the last)."""
        if self.method == "rk4":
            ks = np.arange(0, self.steps + 1, self.every)
            if ks[-1] != self.steps:
                ks = np.append(ks, self.steps)
            return ks * self.h
        return _sub_points(self.h, self.t_final, self.steps, self.every)

    @classmethod
    def build(cls, method: str, t_final: float, *, dt: float, output_dt: float, control_period: float) -> Grid:
        """The grid of ``method`` ("rk4" or "sampled"), as :mod:`.rk4` and :mod:`.sampled` build it."""
        if method == "rk4":
            if not (math.isfinite(dt) and dt > 0):
                raise InputError(f"simulation.dt must be > 0 (seconds); got {dt!r}")
            steps = step_count(t_final, dt)
            h = t_final / steps
            every = max(1, int(round(output_dt / h))) if output_dt >= h else 1
            return cls(method, t_final, h, steps, every)
        if method == "sampled":
            if not (math.isfinite(control_period) and control_period > 0):
                raise InputError(f"simulation.control_period must be > 0 (seconds); got {control_period!r}")
            samples = step_count(t_final, control_period)
            sub = step_count(control_period, output_dt)
            return cls(method, t_final, control_period, samples, sub)
        raise InputError(
            f"the compiled engine runs simulation.method = 'rk4' or 'sampled'; got {method!r} "
            "(set simulation.engine = 'numpy' for the continuous solver)"
        )

    def table_times(self) -> np.ndarray:
        """Times of the path table's rows: RK4 ``t_k`` and ``t_k + h/2`` interleaved; sampled the sample
        instants, ``t_final``, the output instants, then the metric points but the last (``t_final``)."""
        if self.method == "rk4":
            k = np.arange(self.steps + 1) * self.h
            t = np.empty(2 * self.steps + 1)
            t[0::2] = k
            t[1::2] = k[:-1] + self.h / 2
            return t
        samples = np.arange(self.steps) * self.h
        return np.concatenate([samples, [self.t_final], self.output_t[:-1], self.metric_t()[:-1]])

    def metric_t(self) -> np.ndarray:
        """The metric points (:class:`~unimarch.sim.result.MetricSamples`), the same floats as the reference's:
        RK4 every step; sampled :data:`~unimarch.sim.result.METRIC_SUBSTEPS` per period and ``t_final``."""
        if self.method == "rk4":
            return np.arange(self.steps + 1) * self.h
        return _sub_points(self.h, self.t_final, self.steps, METRIC_SUBSTEPS)

    def output_rows(self) -> np.ndarray:
        """Rows of :meth:`table_times` that are the output instants ``output_t`` (the same floats)."""
        if self.method == "rk4":
            ks = np.arange(0, self.steps + 1, self.every)
            return 2 * (ks if ks[-1] == self.steps else np.append(ks, self.steps))
        inner = self.steps + 1 + np.arange(self.output_t.size - 1)
        return np.append(inner, self.steps)

    def output_table(self, table: np.ndarray) -> np.ndarray:
        """``table[self.output_rows()]`` by slicing (a fancy-index gather cost ~0.3 ms for 10^4 rows)."""
        if self.method == "rk4":
            picked = table[0 : 2 * self.steps + 1 : 2 * self.every]
            return picked if self.steps % self.every == 0 else np.concatenate([picked, table[2 * self.steps :]])
        return np.concatenate(
            [table[self.steps + 1 : self.steps + self.output_t.size], table[self.steps : self.steps + 1]]
        )

    def switch_time(self, step: int) -> float:
        """The time of a switch logged at ``step``."""
        if self.method == "sampled" and step == self.steps:
            return self.t_final
        return step * self.h


@dataclass(frozen=True, kw_only=True, eq=False)
class BatchResult:
    """Per-run outcome of :func:`run_batch` (run axis first).

    The metrics come from the method's own metric points (:meth:`Grid.metric_t`, the reference's
    :class:`~unimarch.sim.result.MetricSamples`), whatever ``output_dt``: ``J_integral (R,)`` (Sec. 4.2,
    without 1/t_f), ``final_error (R,)``, ``max_error (R,)``, ``settling_time (R,)`` (2 %, nan where the
    error never settles), ``time_in_eta4``, ``peak_abs_w``, ``peak_abs_u``, ``peak_abs_xi``,
    ``peak_wheel_right``, ``peak_wheel_left`` (nan without a robot geometry), ``switch_counts`` ``(R, n)``;
    the closest approach ``min_distance (R,)`` (centre to centre; inf for one robot), ``min_distance_t``,
    ``min_distance_pair (R, 2)`` (array indices, -1 for one robot), and with a robot ``radius (R,)`` (nan
    where unknown) the time closer than ``2 radius`` ``time_in_contact (R,)`` and the first contact
    ``first_contact_t (R,)``, ``first_contact_pair (R, 2)`` (nan and -1 where none, nan without a radius);
    ``initial_modes (R, n)``, ``status (R,)`` (:data:`OK`, or :data:`NONFINITE`: a state left the
    divergence bound), ``fail_step (R,)``/``fail_robot (R,)`` where it did, and the recorded trajectories
    (``states (R, T, n, 4)``, ``inputs (R, T, n, 2)``, ``modes (R, T, n)`` on ``grid.output_t``, and the
    states and inputs at the metric points ``sample_states (R, K, n, 4)``, ``sample_inputs (R, K, n, 2)``,
    there the formation error and the closest distance ``sample_figures (R, K, 2)`` and which two robots
    ``sample_pairs (R, K, 2)``)
    when ``record=True``, else ``None``; ``switch_log`` per run ``(k, 3)`` = ``(step, robot, new mode)``.
    A diverged run's metrics are those up to where it stopped.
    """

    grid: Grid
    J_integral: np.ndarray
    final_error: np.ndarray
    max_error: np.ndarray
    settling_time: np.ndarray
    time_in_eta4: np.ndarray
    peak_abs_w: np.ndarray
    peak_abs_u: np.ndarray
    peak_abs_xi: np.ndarray
    peak_wheel_right: np.ndarray
    peak_wheel_left: np.ndarray
    min_distance: np.ndarray
    min_distance_t: np.ndarray
    min_distance_pair: np.ndarray
    radius: np.ndarray
    time_in_contact: np.ndarray
    first_contact_t: np.ndarray
    first_contact_pair: np.ndarray
    switch_counts: np.ndarray
    initial_modes: np.ndarray
    status: np.ndarray
    fail_step: np.ndarray
    fail_robot: np.ndarray
    switch_log: list
    states: np.ndarray | None = None
    inputs: np.ndarray | None = None
    modes: np.ndarray | None = None
    sample_states: np.ndarray | None = None
    sample_inputs: np.ndarray | None = None
    sample_figures: np.ndarray | None = None
    sample_pairs: np.ndarray | None = None
    #: with ``record``: the first run's path table (rows of :meth:`Grid.table_times`, see :func:`path_table`)
    path_table: np.ndarray | None = None

    #: the keys of :func:`unimarch.sim.metrics.compute_metrics` that the kernels accumulate (what :meth:`metrics`
    #: gives; the per-robot final errors, the orientation spread and the names of robots and law are not kept)
    METRIC_KEYS = (
        "method",
        "t_final",
        "J_integral",
        "J_normalized",
        "final_formation_error",
        "max_formation_error",
        "settling_time_2pct",
        "time_in_eta4",
        "starts_in_eta4",
        "mode_switches",
        "peak_abs_u",
        "peak_abs_w",
        "peak_abs_xi",
        "proximity",
        "peak_wheel_speed_right",
        "peak_wheel_speed_left",
    )

    def metrics(self, r: int) -> dict:
        """Run ``r``'s metrics under the names, units and shapes of :func:`unimarch.sim.metrics.compute_metrics`
        (per-robot lists in array order; the wheel peaks only where the run has a robot geometry).

        Parameters
        ----------
        r : int
            The run (index along the run axis).

        Returns
        -------
        dict
            The keys of :attr:`METRIC_KEYS` (a diverged run's figures are those up to where it stopped).
        """
        t_final = float(self.grid.output_t[-1])
        settle = float(self.settling_time[r])
        out = {
            "method": self.grid.method,
            "t_final": t_final,
            "J_integral": float(self.J_integral[r]),
            "J_normalized": float(self.J_integral[r]) / t_final,
            "final_formation_error": float(self.final_error[r]),
            "max_formation_error": float(self.max_error[r]),
            "settling_time_2pct": None if math.isnan(settle) else settle,
            "time_in_eta4": self.time_in_eta4[r].tolist(),
            "starts_in_eta4": (self.initial_modes[r] == int(Mode.ETA4)).tolist(),
            "mode_switches": self.switch_counts[r].tolist(),
            "peak_abs_u": self.peak_abs_u[r].tolist(),
            "peak_abs_w": self.peak_abs_w[r].tolist(),
            "peak_abs_xi": self.peak_abs_xi[r].tolist(),
            "proximity": self.proximity(r),
        }
        if np.all(np.isfinite(self.peak_wheel_right[r])):
            out["peak_wheel_speed_right"] = self.peak_wheel_right[r].tolist()
            out["peak_wheel_speed_left"] = self.peak_wheel_left[r].tolist()
        return out

    def proximity(self, r: int) -> dict:
        """Run ``r``'s closest approach and contacts as :func:`unimarch.sim.metrics.proximity` reports them
        (robots by paper number; the contact entries only where the run has a robot radius)."""

        def names(pair):
            return [f"R{int(p) + 1}" for p in pair]

        out: dict = {"min_distance": None, "min_distance_pair": None, "min_distance_t": None}
        if np.isfinite(self.min_distance[r]):
            out.update(
                min_distance=float(self.min_distance[r]),
                min_distance_pair=names(self.min_distance_pair[r]),
                min_distance_t=float(self.min_distance_t[r]),
            )
        radius = float(self.radius[r])
        if math.isnan(radius):
            return out
        first = float(self.first_contact_t[r])
        contact = not math.isnan(first)
        out.update(
            radius=radius,
            contact_distance=2.0 * radius,
            time_in_contact=float(self.time_in_contact[r]),
            first_contact_t=first if contact else None,
            first_contact_pair=names(self.first_contact_pair[r]) if contact else None,
            contact=contact,
        )
        return out


def wheel_speed_peaks(rim_peaks: np.ndarray, wheel_radius: np.ndarray) -> np.ndarray:
    """Peak wheel speeds (rad/s) of the kernels' peak rim speeds ``(R, n)`` (m/s,
    :func:`.kernels.metrics.robot_peaks`) and the runs' wheel radii ``(R,)``; nan where the radius is
    unknown. The same floats as the peak of the wheel speeds point by point (division rounds monotonically)."""
    r = np.asarray(wheel_radius, dtype=float)[:, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(np.isfinite(r), rim_peaks / r, np.nan)


def _result(grid, run_metrics, robot_metrics, counts, status, initial_modes, switch_log, body, **recorded):
    """A :class:`BatchResult` of the kernels' arrays, run axis first; ``body`` the runs' body rows."""
    radius = body[:, CONTACT_DISTANCE] / 2.0
    has_radius = np.isfinite(radius)
    return BatchResult(
        grid=grid,
        J_integral=run_metrics[:, J_INTEGRAL],
        final_error=run_metrics[:, FINAL_ERROR],
        max_error=run_metrics[:, MAX_ERROR],
        settling_time=run_metrics[:, SETTLING_TIME],
        time_in_eta4=robot_metrics[:, TIME_IN_ETA4],
        peak_abs_w=robot_metrics[:, PEAK_ABS_W],
        peak_abs_u=robot_metrics[:, PEAK_ABS_U],
        peak_abs_xi=robot_metrics[:, PEAK_ABS_XI],
        peak_wheel_right=wheel_speed_peaks(robot_metrics[:, PEAK_WHEEL_RIGHT], body[:, WHEEL_RADIUS]),
        peak_wheel_left=wheel_speed_peaks(robot_metrics[:, PEAK_WHEEL_LEFT], body[:, WHEEL_RADIUS]),
        min_distance=run_metrics[:, MIN_DISTANCE],
        min_distance_t=run_metrics[:, MIN_DISTANCE_T],
        min_distance_pair=run_metrics[:, [MIN_PAIR_I, MIN_PAIR_J]].astype(np.int64),
        radius=radius,
        time_in_contact=np.where(has_radius, run_metrics[:, CONTACT_TIME], np.nan),
        first_contact_t=np.where(has_radius, run_metrics[:, FIRST_CONTACT_T], np.nan),
        first_contact_pair=run_metrics[:, [CONTACT_PAIR_I, CONTACT_PAIR_J]].astype(np.int64),
        switch_counts=counts,
        initial_modes=initial_modes,
        status=status[:, CODE].copy(),
        fail_step=status[:, FAIL_STEP].copy(),
        fail_robot=status[:, FAIL_ROBOT].copy(),
        switch_log=switch_log,
        **recorded,
    )


def body_row(robot) -> np.ndarray:
    """A :class:`~unimarch.model.unicycle.DifferentialDrive` (or None) as the kernels' body row: wheel
    radius, half the axle length and the contact distance ``2 radius`` (nan where unknown)."""
    row = np.full(BODY_COLUMNS, np.nan)
    if robot is not None:
        row[WHEEL_RADIUS], row[HALF_AXLE] = robot.wheel_radius, 0.5 * robot.axle_length
        if robot.radius is not None:
            row[CONTACT_DISTANCE] = 2.0 * robot.radius
    return row


def gain_row(gains) -> np.ndarray:
    """A :class:`~unimarch.model.laws.Gains` as the kernels' gains row."""
    row = np.empty(GAIN_COLUMNS)
    row[K0], row[K1], row[C0], row[C1], row[Q0] = gains.k0, gains.k1, gains.c0, gains.c1, gains.q0
    return row


def threshold_row(commutation) -> np.ndarray:
    """A :class:`~unimarch.model.switching.Commutation`'s thresholds as the kernels' row."""
    row = np.empty(THRESHOLD_COLUMNS)
    row[DELTA], row[DELTA_EXIT] = commutation.delta, commutation.delta_exit
    return row


def kernel_formation(formation) -> Formation:
    """A :class:`~unimarch.model.formation.Formation` as the kernels' record (the leader its own parent)."""
    parents = np.array(formation.parents, dtype=np.int64)
    leader = parents < 0
    parents[leader] = np.flatnonzero(leader)
    return Formation(order=np.array(formation.order, dtype=np.uint64), parent=parents.astype(np.uint64), leader=leader)


def graph_formation(formation) -> GraphFormation:
    """A formation graph as the kernels' record (:class:`~unimarch.sim.kernels.layout.GraphFormation`)."""
    t = formation.table
    return GraphFormation(
        order=np.array(formation.order, dtype=np.uint64),
        leader=formation.leader_mask().copy(),
        index=np.ascontiguousarray(t.index, dtype=np.uint64),
        weight=np.ascontiguousarray(t.weight, dtype=float),
        normalised=np.ascontiguousarray(t.normalised, dtype=float),
        offset=np.ascontiguousarray(t.offset, dtype=float),
    )


def compiled_graph(controller) -> bool:
    """Whether the compiled engine runs this controller's formation graph: every law on an acyclic graph,
    eta1 and eta3 on any graph (eta2's accelerations around a directed cycle depend on each other; the numpy
    reference solves them, :class:`~unimarch.model.controller.GroupController`)."""
    return controller.formation.is_acyclic or str(controller.law) != "eta2"


def _check_batch(controllers, paths, x0s) -> np.ndarray:
    x0s = np.ascontiguousarray(x0s, dtype=float)
    R = x0s.shape[0]
    if R == 0:
        raise InputError("run_batch needs at least one run; got 0")
    if len(controllers) != R or len(paths) != R:
        raise InputError(
            f"run_batch needs one controller and one path per run ({R}); got {len(controllers)} and {len(paths)}"
        )
    first = controllers[0].formation
    if x0s.shape != (R, first.n, 4):
        raise InputError(f"initial states must have shape ({R}, {first.n}, 4); got {x0s.shape}")
    for c in controllers:
        if c.formation.is_tree != first.is_tree or c.formation.structure != first.structure:
            raise InputError(
                "run_batch: every run in a batch must have the same formation structure "
                "(formation.parents of a tree, the neighbours of a graph); split the batch by formation"
            )
        if not first.is_tree and not compiled_graph(c):
            raise InputError(
                "run_batch: eta2 on a formation graph with a directed cycle runs on the numpy "
                "reference only (simulation.engine = 'numpy')"
            )
    return x0s


def _tables(controllers, paths, grid):
    """The distinct path tables of a batch ``(G, rows, TABLE_COLUMNS)`` and each run's index into them."""
    tables, index, tab_idx = [], {}, np.empty(len(controllers), dtype=np.int64)
    for r, (c, p) in enumerate(zip(controllers, paths, strict=True)):
        key = (id(p), c.commutation.theta_reading, c.commutation.eta4_reading)
        if key not in index:
            index[key] = len(tables)
            tables.append(_cached_table(p, grid, key[1], key[2]))
        tab_idx[r] = index[key]
    tab = tables[0][None] if len(tables) == 1 else np.ascontiguousarray(np.stack(tables))
    return tab, tab_idx


def _bodies(robots, R: int) -> np.ndarray:
    """The body rows ``(R, BODY_COLUMNS)`` of ``robots``: None, one robot for all runs, or one per run."""
    if robots is None or not isinstance(robots, (list, tuple)):
        return np.tile(body_row(robots), (R, 1))
    if len(robots) != R:
        raise InputError(f"run_batch needs one robot geometry per run ({R}) or one for all; got {len(robots)}")
    return np.array([body_row(rb) for rb in robots]).reshape(R, BODY_COLUMNS)


def _runs(controllers, x0s, tab_idx, body):
    """What differs run to run: the scalar kernels' :class:`~unimarch.sim.kernels.scalar.Runs` and the law."""
    from .kernels.scalar import Runs

    thresholds = np.array([threshold_row(c.commutation) for c in controllers])
    offsets = [c.formation.offsets if c.formation.is_tree else np.zeros((c.n, 2)) for c in controllers]  # graph:
    law = LawParams(
        offsets=np.ascontiguousarray(np.stack(offsets)),  # each edge's offset is in its record
        gains=np.array([gain_row(c.gains) for c in controllers]),
        law=np.array([LAW_CODES[c.law] for c in controllers], dtype=np.int64),
        raw=np.array([c.commutation.angle_error == "raw" for c in controllers]),
    )
    modes = np.where(np.abs(x0s[..., XI]) < thresholds[:, DELTA, None], Mode.ETA4, Mode.MARCHING).astype(np.int8)
    return Runs(x0=x0s, modes=modes, thresholds=thresholds, table_index=tab_idx, body=body), law


def _kernel_for(kernel: str, R: int, n: int, method: str, metrics_only: bool) -> str:
    """The family that runs a batch: ``kernel`` (checked by :func:`run_batch`) or, for ``"auto"``, the fastest
    that can."""
    rk4_metrics = method == "rk4" and metrics_only
    if kernel in ("auto", "lanes") and R == 1 and rk4_metrics and (n >= LANES_FROM or kernel == "lanes"):
        return "lanes"
    if kernel == "lanes":
        raise InputError("kernel = 'lanes' runs one rk4 run (any law) without recording or switch log")
    if (kernel == "simd" or (kernel == "auto" and R >= 2)) and rk4_metrics:
        return "simd"
    if kernel == "simd":
        raise InputError("kernel = 'simd' runs method 'rk4' without recording; use kernel = 'scalar'")
    return "scalar"


def run_batch(
    controllers,
    paths,
    x0s,
    *,
    settings: SimulationSettings | None = None,
    record: bool = False,
    log_capacity: int = 0,
    kernel: str = "auto",
    block: int = 256,
    robots=None,
    **overrides,
) -> BatchResult:
    """Run ``R`` independent closed loops with the compiled kernels.

    ``settings`` is the value :func:`unimarch.sim.simulate.simulate` takes (its ``method``, ``t_final``,
    ``dt``, ``output_dt`` and ``control_period`` are used); ``overrides`` replace fields of it, e.g.
    ``method="rk4", t_final=5.0`` (default :data:`~unimarch.sim.settings.DEFAULTS`).

    ``controllers`` and ``paths`` are sequences of length ``R`` (:class:`GroupController`,
    :class:`ReferencePath`; the same object may repeat, its path table is computed once), ``x0s`` is
    ``(R, n, 4)``. All controllers must share the formation's structure (a tree's parent array, a
    graph's neighbours; offsets, weights, gains, law and the commutation may differ run to run). Formation
    graphs run one run at a time on the scalar graph kernels (not under eta2 around a directed cycle).
    ``log_capacity`` is the number of switch events kept per run
    (counts are always exact); a run whose log overflowed is re-run with a larger log when recording.
    ``robots``: the robot geometry (:class:`~unimarch.model.unicycle.DifferentialDrive`, one for all runs
    or a sequence of one per run, None where unknown) for the peak wheel speeds and the contacts.

    The metrics accumulate at the method's own points (every RK4 step; 10 points per control period of
    the sampled-data loop), as the numpy reference's :class:`~unimarch.sim.result.MetricSamples`, so they
    do not depend on ``output_dt``; ``output_dt`` only sets the recorded grid.

    ``kernel``: ``"scalar"`` runs one kernel call per run on numba's thread count
    (:func:`unimarch.sim.run_threads.run_each`); ``"simd"`` (RK4, metrics only) runs
    blocks of ``block`` runs in lock-step with the run axis vectorised; ``"auto"`` takes ``"simd"`` for
    RK4 batches of at least 2 runs without recording or switch log; ``"lanes"`` (one RK4 run of any law,
    metrics only, no switch log) puts the robots on the vector lanes, taken by ``"auto"`` from
    :data:`LANES_FROM` robots; otherwise ``"scalar"``.
    """
    settings = with_overrides(settings, "run_batch", **overrides)
    method = settings.method
    if kernel not in KERNELS:
        raise InputError(f"kernel must be one of {', '.join(KERNELS)}; got {kernel!r}")
    x0s = _check_batch(controllers, paths, x0s)
    R, n = x0s.shape[:2]
    grid = Grid.build(
        method,
        float(settings.t_final),
        dt=settings.dt,
        output_dt=settings.output_dt,
        control_period=settings.control_period,
    )
    tab, tab_idx = _tables(controllers, paths, grid)
    runs, law = _runs(controllers, x0s, tab_idx, _bodies(robots, R))
    if not controllers[0].formation.is_tree:
        if kernel not in ("auto", "scalar"):
            raise InputError(f"kernel = {kernel!r} runs tree formations; a formation graph runs on kernel = 'scalar'")
        result, needed = _run_scalar(
            grid, runs, law, [graph_formation(c.formation) for c in controllers], tab, record, max(int(log_capacity), 0)
        )
        if result is None:
            return run_batch(
                controllers, paths, x0s, settings=settings, record=record, log_capacity=needed, robots=robots
            )
        return result
    formation = kernel_formation(controllers[0].formation)
    family = _kernel_for(kernel, R, n, method, not record and log_capacity == 0)
    if family == "lanes":
        return _run_robot_lanes(grid, runs, law, formation, tab)
    if family == "simd":
        return _run_blocks(grid, runs, law, formation, tab, block)
    result, needed = _run_scalar(grid, runs, law, formation, tab, record, max(int(log_capacity), 0))
    if result is None:  # a switch log overflowed: again with room for the longest
        return run_batch(controllers, paths, x0s, settings=settings, record=record, log_capacity=needed, robots=robots)
    return result


def _run_scalar(grid, runs, law, formation, tab, record, cap):
    """The scalar kernels: ``(result, 0)``, or ``(None, capacity needed)`` where a switch log overflowed.

    ``formation``: the tree's record, or a list of each run's graph record (graphs run one run at a time)."""
    from .kernels.metrics import sweep_flag
    from .kernels.scalar import (
        Recording,
        SampledGrid,
        graph_rk4_run,
        graph_rk4_run_swept,
        graph_sampled_run,
        graph_sampled_run_swept,
        rk4_run,
        rk4_run_swept,
        sampled_run,
        sampled_run_swept,
    )
    from .run_threads import run_each

    R, n = runs.x0.shape[:2]
    T = grid.output_t.size if record else 0
    K = grid.metric_t().size if record else 0
    # one allocation (sim/buffers.py: a page fault per 2 MiB instead of one per 4 KiB where it is fresh)
    recording = Recording(
        *packed_zeros(
            ((R, T, n, 4), np.float64),  # states
            ((R, T, n, 2), np.float64),  # inputs
            ((R, T, n), np.int8),  # modes
            ((R, K, n, 4), np.float64),  # sample_states
            ((R, K, n, 2), np.float64),  # sample_inputs
            ((R, K, 2), np.float64),  # sample_figures
            ((R, K, 2), np.int64),  # sample_pairs
        )
    )
    outcome = _outcome((R,), n, cap)
    initial_modes = runs.modes.copy()
    swept = sweep_flag(n)  # the closest pair by the sweep (the *_swept kernels), else by all pairs
    if grid.method == "rk4":
        one = rk4_run_swept if swept else rk4_run
        kernel_grid = RK4Grid(h=grid.h, steps=grid.steps, every=grid.every)
    else:
        one = sampled_run_swept if swept else sampled_run
        kernel_grid = SampledGrid(
            period=grid.h,
            t_final=grid.t_final,
            samples=grid.steps,
            sub=grid.every,
            metric_sub=METRIC_SUBSTEPS,
            nodes=ZOH_QUADRATURE_NODES,
            weights=ZOH_QUADRATURE_WEIGHTS,
        )
    # one kernel call per run, on numba's thread count (one run: in the calling thread, no thread start-up)
    if isinstance(formation, list):  # graphs: each run its own record
        if grid.method == "rk4":
            one = graph_rk4_run_swept if swept else graph_rk4_run
        else:
            one = graph_sampled_run_swept if swept else graph_sampled_run
        run_each(lambda r: one(r, runs, law, formation[r], tab, kernel_grid, recording, outcome), R)
    else:
        run_each(lambda r: one(r, runs, law, formation, tab, kernel_grid, recording, outcome), R)
    run_metrics, status = outcome.run_metrics[..., 0], outcome.status[..., 0]
    full = status[:, CODE] == LOG_FULL
    if np.any(full) and cap > 0:
        return None, int(status[:, LOG_LENGTH].max()) + 1
    status[full, CODE] = OK
    # a diverged run's log stops where it diverged; it is not kept
    kept = np.where(status[:, CODE] == NONFINITE, 0, np.minimum(status[:, LOG_LENGTH], cap))
    recorded = {}
    if record:
        recorded = {
            "states": recording.states,
            "inputs": recording.inputs,
            "modes": recording.modes,
            "sample_states": recording.sample_states,
            "sample_inputs": recording.sample_inputs,
            "sample_figures": recording.sample_figures,
            "sample_pairs": recording.sample_pairs,
            "path_table": tab[runs.table_index[0]],
        }
    return _result(
        grid,
        run_metrics,
        outcome.robot_metrics,
        outcome.counts,
        status,
        initial_modes,
        [outcome.log[r, : kept[r]] for r in range(R)],
        runs.body,
        **recorded,
    ), 0


def _outcome(runs: tuple, n: int, log_capacity: int = 0, lanes: tuple = ()) -> Outcome:
    """Zeroed kernel outputs (:class:`~unimarch.sim.kernels.layout.Outcome`): ``runs`` leading axes, ``n``
    robots, ``lanes`` the SIMD blocks' trailing axis (else a lane axis of one on the per-run arrays)."""
    return Outcome(
        run_metrics=np.zeros((*runs, RUN_METRICS, *(lanes or (1,)))),
        robot_metrics=np.zeros((*runs, ROBOT_METRICS, n, *lanes)),
        status=np.zeros((*runs, STATUS_FIELDS, *(lanes or (1,))), dtype=np.int64),
        counts=np.zeros((*runs, n, *lanes), dtype=np.int64),
        log=np.zeros((*runs, log_capacity, LOG_FIELDS), dtype=np.int64),
    )


def _run_robot_lanes(grid, runs, law, formation, tab):
    from .kernels.lanes import LaneRun, robot_lanes_rk4

    n = runs.x0.shape[1]
    one = LawParams(
        offsets=np.ascontiguousarray(law.offsets[0].T),
        gains=law.gains[0].copy(),
        law=int(law.law[0]),
        raw=bool(law.raw[0]),
    )
    run = LaneRun(
        x0=np.ascontiguousarray(runs.x0[0].T),
        modes=runs.modes[0].astype(float),
        law=one,
        thresholds=runs.thresholds[0].copy(),
        table=tab[0],
        body=runs.body[0].copy(),
    )
    outcome = _outcome((), n)
    robot_lanes_rk4(run, formation, RK4Grid(h=grid.h, steps=grid.steps, every=grid.every), outcome)
    return _result(
        grid,
        outcome.run_metrics.T,
        outcome.robot_metrics[None],
        outcome.counts[None],
        outcome.status.T,
        runs.modes,
        [np.zeros((0, LOG_FIELDS), dtype=np.int64)],
        runs.body,
    )


def _lanes_of_blocks(tab_idx, R, block):
    """Runs of each block ``(NB, B)``, grouped by path table, padded with repeats of a real run."""
    import numba

    per_thread = -(-R // max(1, numba.get_num_threads()))
    B = max(1, min(int(block), -(-per_thread // 8) * 8, R))
    lanes = []
    for t in np.unique(tab_idx):
        members = np.flatnonzero(tab_idx == t)
        for a in range(0, members.size, B):
            chunk = members[a : a + B]
            lanes.append(np.concatenate([chunk, np.full(B - chunk.size, chunk[0])]))
    return np.array(lanes)


def _run_blocks(grid, runs, law, formation, tab, block):
    from .kernels.simd import Blocks, rk4_blocks

    R, n = runs.x0.shape[:2]
    lanes = _lanes_of_blocks(runs.table_index, R, block)
    NB, B = lanes.shape

    def lanes_last(a, axes):
        return np.ascontiguousarray(a[lanes].transpose(axes))

    lane_law = LawParams(
        offsets=lanes_last(law.offsets, (0, 2, 3, 1)),
        gains=lanes_last(law.gains, (0, 2, 1)),
        law=np.ascontiguousarray(law.law[lanes]),
        raw=np.ascontiguousarray(law.raw[lanes]),
    )
    blocks = Blocks(
        x0=lanes_last(runs.x0, (0, 2, 3, 1)),
        modes=lanes_last(runs.modes.astype(float), (0, 2, 1)),
        thresholds=lanes_last(runs.thresholds, (0, 2, 1)),
        table_index=runs.table_index[lanes[:, 0]],
        body=lanes_last(runs.body, (0, 2, 1)),
    )
    outcome = _outcome((NB,), n, lanes=(B,))
    rk4_blocks(blocks, lane_law, formation, tab, RK4Grid(h=grid.h, steps=grid.steps, every=grid.every), outcome)
    run_metrics = np.empty((R, RUN_METRICS))
    robot_metrics = np.empty((R, ROBOT_METRICS, n))
    status = np.empty((R, STATUS_FIELDS), dtype=np.int64)
    counts = np.empty((R, n), dtype=np.int64)
    for i in range(NB):  # a padding repeat of a run computed the same as the run
        run_metrics[lanes[i]] = outcome.run_metrics[i].T
        robot_metrics[lanes[i]] = outcome.robot_metrics[i].transpose(2, 0, 1)
        status[lanes[i]] = outcome.status[i].T
        counts[lanes[i]] = outcome.counts[i].T
    return _result(
        grid,
        run_metrics,
        robot_metrics,
        counts,
        status,
        runs.modes,
        [np.zeros((0, LOG_FIELDS), dtype=np.int64)] * R,
        runs.body,
    )


def simulate_engine(controller, path, x0, settings: SimulationSettings | None = None, **overrides) -> SimulationResult:
    """One run with the compiled engine, returned as the same :class:`SimulationResult` as the reference
    (``settings`` and ``overrides`` as :func:`run_batch` takes them)."""
    settings = with_overrides(settings, "simulate_engine", **overrides)
    method = settings.method
    batch = run_batch(
        [controller], [path], np.asarray(x0, dtype=float)[None], settings=settings, record=True, log_capacity=256
    )
    grid = batch.grid
    if batch.status[0] == NONFINITE:
        step, robot = int(batch.fail_step[0]), int(batch.fail_robot[0])
        raise divergence_error(min(step * grid.h, grid.t_final), robot)
    init = batch.initial_modes[0].copy()
    mode = init.copy()
    switches = []
    for step, robot, new in batch.switch_log[0]:
        t = float(grid.switch_time(int(step)))
        switches.append(SwitchEvent(t, int(robot), int(mode[robot]), int(new)))
        mode[robot] = new
    # m, m', m'' at output_t; a copy (one: the rows are strided): the table is shared by the cache of later runs
    path_terms = np.array(grid.output_table(batch.path_table)[:, M_X : DDM_Y + 1], order="C").reshape(-1, 3, 2)
    metric_t = grid.metric_t()
    # the kernel's own figures at its metric points: the same as MetricSamples.of would compute from them
    figures, pairs, inputs = batch.sample_figures[0], batch.sample_pairs[0], batch.sample_inputs[0]
    samples = MetricSamples(
        t=metric_t,
        weight=trapezoid_weights(metric_t),
        total_error=figures[:, 0],
        xi=batch.sample_states[0][..., XI],
        u=inputs[..., 0],
        w=inputs[..., 1],
        min_distance=figures[:, 1],
        closest=pairs,
    )
    return SimulationResult.assemble(
        controller,
        path,
        grid.output_t,
        batch.states[0],
        batch.inputs[0],
        batch.modes[0],
        init,
        switches,
        method,
        path_terms=path_terms,
        samples=samples,
    )


#: path kinds with compiled path terms for the continuous solver
PATH_CODES = {"parabola": 0, "circle": 1, "line": 2}


def _path_spec(path, commutation):
    from .kernels.continuous import CIRCLE, LINE, PARABOLA, PathSpec

    kind = getattr(path, "kind", None)
    if kind == "parabola":
        code, params = PARABOLA, [path.amplitude, 2.0 * math.pi / path.period]
    elif kind == "circle":
        om = (-1.0 if path.clockwise else 1.0) * 2.0 * math.pi / path.period
        code, params = CIRCLE, [path.radius, om, path.phase, path.center[0], path.center[1]]
    elif kind == "line":
        code, params = LINE, [path.start[0], path.start[1], path.velocity[0], path.velocity[1]]
    else:
        return None
    return PathSpec(
        kind=code,
        params=np.array(params, dtype=float),
        atan2=commutation.theta_reading == "atan2",
        derivative=commutation.eta4_reading == "derivative",
    )


def compiled_rhs(controller, path):
    """``rhs(t, y, mode) -> dy/dt`` (a flat float array) for ``solve_ivp``, or None when the path kind has
    no compiled path terms (see :data:`PATH_CODES`)."""
    from .kernels.continuous import closed_loop_rhs

    spec = _path_spec(path, controller.commutation)
    if spec is None:
        return None
    formation = kernel_formation(controller.formation)
    law = LawParams(
        offsets=np.ascontiguousarray(controller.formation.offsets, dtype=float),
        gains=gain_row(controller.gains),
        law=LAW_CODES[controller.law],
        raw=controller.commutation.angle_error == "raw",
    )

    def rhs(t, y, mode):
        return closed_loop_rhs(float(t), y, mode, formation, law, spec)

    return rhs
