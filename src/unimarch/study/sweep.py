"""Monte-Carlo runs and parameter grids over a scenario, streamed to Parquet and resumable.

A sweep is a :class:`SweepPlan`: a base scenario, a grid (the Cartesian product of ``--vary`` axes over
dotted scenario fields, e.g. ``controller.k0``), ``runs`` Monte-Carlo replicates per grid point with the
initial state perturbed by Gaussian noise, and a seed. A scenario with a testbed (measurement noise,
latency, ...) is run by :mod:`unimarch.sim.testbed_loop` with the run's seed as its noise seed. Everything
about a run is a pure function of the plan and its run id:

* ``run_id = grid_index * runs + replicate`` (grid in row-major order of the ``--vary`` axes);
* the run's random stream is ``numpy.random.SeedSequence(seed, spawn_key=(run_id,))``, so any run can
  be recomputed alone, in any order, on any machine, with the same result.

Runs are grouped in chunks of consecutive ids. A chunk is computed by :func:`run_chunk` (a pure
module-level function, so a Dask worker can run it), in one compiled batch when the engine applies. Each
finished chunk is journalled atomically to ``DIR/parts/chunk-<first id>.parquet`` and appended as a row
group to ``DIR/runs.parquet.partial`` (a live view, valid after an interrupt); a sweep started again
with the same plan skips the journalled chunks. At the end ``DIR/runs.parquet`` is rebuilt from the
journal in run-id order (so it does not depend on which chunk finished first), atomically, and the
summary and figures are written. Memory is bounded by one chunk.

The plan is :mod:`unimarch.study.sweep_plan`, the summary :mod:`unimarch.study.sweep_summary`; this module
runs the chunks and keeps the journal, its columns the declared reductions :data:`SWEEP_COLUMNS`.
"""

from __future__ import annotations

import json
import math
import re
import shutil
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..atomic import atomic_file, save_npz_atomic, write_text_atomic
from ..errors import InputError
from ..extras import require
from .sweep_plan import (
    MAX_AXIS_VALUES,
    MAX_RUNS,
    PLAN_FILE,
    RUNS_FORMAT,
    SweepPlan,
    Vary,
    parse_vary,
    perturbed_state,
    scenario_for,
)
from .sweep_summary import summarize

__all__ = [
    "check_scheduler_address",
    "connect_scheduler",
    "MAX_AXIS_VALUES",
    "MAX_RUNS",
    "Vary",
    "SweepPlan",
    "parse_vary",
    "run_chunk",
    "run_sweep",
    "summarize",
    "Column",
    "SWEEP_COLUMNS",
    "METRIC_COLUMNS",
    "PROXIMITY_COLUMNS",
]


@dataclass(frozen=True)
class Column:
    """A column of ``runs.parquet``: a reduction of one key of the metrics vocabulary
    (:data:`unimarch.sim.metrics.METRIC_DESCRIPTIONS`, the keys of
    :func:`~unimarch.sim.metrics.compute_metrics` and :meth:`unimarch.sim.batch.BatchResult.metrics`)."""

    name: str
    key: str
    reduce: Callable[[Any], Any]
    failed: Any = math.nan  # the value of a diverged run
    kind: str = "float"  # "float", "int" or "string"

    def value(self, metrics: dict | None):
        """This column's value for a run's ``metrics`` (None: the run diverged)."""
        return self.failed if metrics is None else self.reduce(metrics[self.key])


def _pair(names) -> str | None:
    return None if names is None else "-".join(names)


def _proximity(field: str, reduce=lambda x: x) -> Callable[[dict], Any]:
    return lambda p: reduce((p or {}).get(field))


#: the metric columns, each the reduction of a metrics key over the robots (max, sum) or as it is.
#: The proximity columns: the closest approach (centre to centre, at the method's own points), its pair
#: ("R1-R2") and time; with the scenario's ``[robot] radius`` the time closer than 2 radius and the first
#: contact (time, pair). Null where there is none: no pair (one robot), no radius (contact columns), no
#: contact, a diverged run.
SWEEP_COLUMNS = (
    Column("J_integral", "J_integral", float),
    Column("J_normalized", "J_normalized", float),
    Column("final_formation_error", "final_formation_error", float),
    Column("max_formation_error", "max_formation_error", float),
    Column("settling_time_2pct", "settling_time_2pct", lambda x: x, None),
    Column("time_in_eta4", "time_in_eta4", lambda x: float(np.max(x))),  # the longest of one robot
    Column("time_in_eta4_total", "time_in_eta4", lambda x: float(np.sum(x))),
    Column("peak_abs_w", "peak_abs_w", lambda x: float(np.max(x))),
    Column("peak_abs_u", "peak_abs_u", lambda x: float(np.max(x))),
    Column("mode_switches", "mode_switches", lambda x: int(np.sum(x)), -1, "int"),
    Column("min_distance", "proximity", _proximity("min_distance"), None),
    Column("min_distance_pair", "proximity", _proximity("min_distance_pair", _pair), None, "string"),
    Column("min_distance_t", "proximity", _proximity("min_distance_t"), None),
    Column("time_in_contact", "proximity", _proximity("time_in_contact"), None),
    Column("first_contact_t", "proximity", _proximity("first_contact_t"), None),
    Column("first_contact_pair", "proximity", _proximity("first_contact_pair", _pair), None, "string"),
)
PROXIMITY_COLUMNS = tuple(c.name for c in SWEEP_COLUMNS if c.key == "proximity")
#: every metric column in file order: the reductions, then whether the run converged and its status
METRIC_COLUMNS = (*(c.name for c in SWEEP_COLUMNS if c.key != "proximity"), "converged", "status", *PROXIMITY_COLUMNS)
_COLUMN_KINDS = {**{c.name: c.kind for c in SWEEP_COLUMNS}, "converged": "bool", "status": "string"}
_ADDRESS = re.compile(r"^((tcp|tls|ucx|inproc|ws|wss)://)?[A-Za-z0-9_.\-\[\]:]+:\d{1,5}$|^inproc://.+$")


def check_scheduler_address(address: str) -> str:
    """A Dask scheduler address such as ``tcp://10.0.0.5:8786`` (or ``host:port``); InputError otherwise."""
    if not isinstance(address, str) or not _ADDRESS.match(address.strip()):
        raise InputError(
            f"--scheduler must be a Dask scheduler address such as tcp://host:8786 or host:8786; got {address!r}"
        )
    return address.strip()


_KERNEL_LOCK = threading.Lock()  # numba's default threading layer must not be entered by two threads


def run_chunk(plan_json: dict, first: int, stop: int, traj_dir: str | None = None) -> dict[str, list]:
    """Compute runs ``first`` to ``stop - 1`` of a plan; returns the rows as columns (plain lists).

    Pure: the result depends only on the plan and the ids (safe to run anywhere, in any order).
    """
    plan = SweepPlan.from_json(plan_json)
    ids = np.arange(first, stop)
    grid_of = ids // plan.runs
    scenarios = {int(g): scenario_for(plan, int(g)) for g in np.unique(grid_of)}
    x0s, seeds = _initial_states(plan, scenarios, ids, grid_of)
    rows = _id_columns(plan, ids, grid_of, seeds)
    metrics = _MetricColumns(len(ids), plan.converged_tol)
    for key, members in _batch_groups(scenarios, grid_of).items():
        scs = [scenarios[int(grid_of[i])] for i in members]
        s = scs[0].simulation
        # the batch kernels run the fixed-step methods; continuous runs go one by one through simulate()
        # (scipy's solver; with numba its right-hand side is compiled)
        if key[-1] == "numba" and s.method != "continuous" and not plan.trajectories:
            _run_compiled(scs, members, x0s, metrics.put)
        else:
            _run_each(scs, members, ids, x0s, seeds, traj_dir, metrics.put)
    rows.update(metrics.columns)
    return rows


def _initial_states(plan: SweepPlan, scenarios: dict, ids: np.ndarray, grid_of: np.ndarray) -> tuple[list, list]:
    """Each run's perturbed initial state and its seed, in ``ids`` order."""
    x0s, seeds = [], []
    for rid, g in zip(ids, grid_of, strict=True):
        x, s = perturbed_state(plan, scenarios[int(g)].initial_state, int(rid))
        x0s.append(x)
        seeds.append(s)
    return x0s, seeds


def _id_columns(plan: SweepPlan, ids: np.ndarray, grid_of: np.ndarray, seeds: list) -> dict[str, list]:
    """The columns that identify each run: ids, grid point, replicate, seed and the varied values."""
    rows = {
        "run_id": ids.tolist(),
        "grid_index": grid_of.tolist(),
        "replicate": (ids % plan.runs).tolist(),
        "run_seed": seeds,
    }
    for v in plan.varies:
        rows[v.key] = [plan.grid_point(int(g))[v.key] for g in grid_of]
    return rows


class _MetricColumns:
    """The metric columns of a chunk, filled run by run through :meth:`put`."""

    def __init__(self, size: int, converged_tol: float) -> None:
        self.columns = {c: [None] * size for c in METRIC_COLUMNS}
        self.converged_tol = converged_tol

    def put(self, i: int, metrics: dict | None) -> None:
        """Row ``i`` from one run's metrics (the :data:`SWEEP_COLUMNS` reductions); None: the run diverged."""
        for column in SWEEP_COLUMNS:
            self.columns[column.name][i] = column.value(metrics)
        final = math.nan if metrics is None else float(metrics["final_formation_error"])
        self.columns["converged"][i] = bool(metrics is not None and math.isfinite(final) and final < self.converged_tol)
        self.columns["status"][i] = "ok" if metrics is not None else "diverged"


def _batch_groups(scenarios: dict, grid_of: np.ndarray) -> dict[tuple, list[int]]:
    """Row indices grouped so that one compiled batch can take a group: same structure, time grid and engine."""
    from ..sim.simulate import resolve_engine

    groups: dict[tuple, list[int]] = {}
    for i, g in enumerate(grid_of):
        sc = scenarios[int(g)]
        s = sc.simulation
        key = (
            sc.controller.formation.structure,
            s.method,
            s.t_final,
            s.dt,
            s.output_dt,
            s.control_period,
            # a testbed (noise, latency, ...) is simulated run by run by unimarch.sim.testbed_loop
            "testbed"
            if getattr(sc, "testbed", None) is not None or s.method == "physics"
            else resolve_engine(s.engine, s.method, sc.controller, sc.wheel_limit),
        )
        groups.setdefault(key, []).append(i)
    return groups


def _run_compiled(scs: list, members: list[int], x0s: list, put) -> None:
    """One group through the compiled batch kernels (:func:`unimarch.sim.batch.run_batch`); rows via ``put``."""
    from ..sim.batch import OK, run_batch

    s = scs[0].simulation
    with _KERNEL_LOCK:
        b = run_batch(
            [c.controller for c in scs],
            [c.path for c in scs],
            np.stack([x0s[i] for i in members]),
            settings=s,
            robots=[c.robot for c in scs],
        )
    for j, i in enumerate(members):
        put(i, b.metrics(j) if b.status[j] == OK else None)


def _run_each(
    scs: list, members: list[int], ids: np.ndarray, x0s: list, seeds: list, traj_dir: str | None, put
) -> None:
    """One group run by run through :func:`_run_one` (the numpy engine, continuous runs, testbeds)."""
    for j, i in enumerate(members):
        _run_one(scs[j], x0s[i], int(ids[i]), traj_dir, put, i, seeds[i])


def _run_one(sc, x0, run_id, traj_dir, put, i, seed) -> None:
    """One run through :func:`unimarch.study.run.run_scenario`; a testbed's noise is seeded with the run seed."""
    from ..errors import SimulationError
    from .run import run_scenario

    try:
        with _KERNEL_LOCK:
            run = run_scenario(sc, initial_state=x0, testbed_seed=seed, compare=False)
    except SimulationError:
        put(i, None)
        return
    put(i, run.metrics)
    res = run.result
    if traj_dir is not None:
        save_npz_atomic(
            Path(traj_dir) / f"run-{run_id:09d}.npz",
            compressed=True,
            t=res.t,
            states=res.states,
            inputs=res.inputs,
            modes=res.modes,
            errors=res.errors,
        )


# ---------------------------------------------------------------------------------------------- driver
def _schema(plan: SweepPlan):
    import pyarrow as pa

    fields = [
        pa.field("run_id", pa.int64()),
        pa.field("grid_index", pa.int64()),
        pa.field("replicate", pa.int64()),
        pa.field("run_seed", pa.int64()),
    ]
    for v in plan.varies:
        kinds = {type(x) for x in v.values}
        typ = pa.float64() if kinds <= {int, float} else (pa.bool_() if kinds == {bool} else pa.string())
        fields.append(pa.field(v.key, typ))
    types = {"float": pa.float64(), "int": pa.int64(), "bool": pa.bool_(), "string": pa.string()}
    for c in METRIC_COLUMNS:
        fields.append(pa.field(c, types[_COLUMN_KINDS[c]]))
    return pa.schema(fields)


def _table(plan: SweepPlan, rows: dict):
    import pyarrow as pa

    schema = _schema(plan)
    cols = {}
    for f in schema:
        data = rows[f.name]
        if pa.types.is_string(f.type):
            data = [None if x is None else str(x) for x in data]
        elif pa.types.is_floating(f.type):
            data = [None if x is None else float(x) for x in data]
        cols[f.name] = pa.array(data, type=f.type)
    return pa.table(cols, schema=schema)


def _write_table_atomic(table, target: Path) -> None:
    import pyarrow.parquet as pq

    with atomic_file(target) as tmp:
        pq.write_table(table, tmp)


def _prepare(plan: SweepPlan, out: Path, force: bool) -> set[int]:
    """Create or reopen ``out``; returns the first ids of journalled chunks."""
    manifest = out / PLAN_FILE
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {str(out)!r} exists and is not a directory; choose another --out")
    if out.exists() and force:
        shutil.rmtree(out)
    if out.exists() and any(out.iterdir()):
        if not manifest.exists():
            raise InputError(f"--out {str(out)!r} exists and holds no sweep; choose another --out or pass --force")
        old = json.loads(manifest.read_text(encoding="utf-8"))
        if old.get("runs_format", 1) != RUNS_FORMAT:
            raise InputError(
                f"--out {str(out)!r} holds a sweep written by another unimarch version (runs.parquet format "
                f"{old.get('runs_format', 1)}, this version writes format {RUNS_FORMAT}); pass --force to redo it "
                "or choose another --out"
            )
        if old != json.loads(json.dumps(plan.to_json())):
            raise InputError(
                f"--out {str(out)!r} holds a different sweep (scenario, --vary, --runs, --seed or "
                "options differ); resume it with the same arguments, choose another --out, or pass --force"
            )
    (out / "parts").mkdir(parents=True, exist_ok=True)
    write_text_atomic(manifest, json.dumps(plan.to_json(), indent=2, sort_keys=True) + "\n")
    done = set()
    for p in (out / "parts").glob("chunk-*.parquet"):
        done.add(int(p.stem.split("-")[1]))
    return done


def run_sweep(
    plan: SweepPlan,
    out: str | Path,
    *,
    force: bool = False,
    scheduler: str | None = None,
    progress: bool = True,
    figures: bool = True,
    on_chunk=None,
) -> dict:
    """Run (or resume) a sweep into directory ``out``; returns the summary dict.

    ``scheduler`` is the address of a running Dask distributed scheduler (``tcp://host:8786``); without
    it chunks run in this process (each chunk a compiled batch over both cores). ``on_chunk(first)`` is
    called after each journalled chunk (used by tests to interrupt a sweep).
    """
    out = Path(out)
    if scheduler is not None:
        scheduler = check_scheduler_address(scheduler)
    # connect before anything is written: an unreachable scheduler leaves no directory behind
    client = connect_scheduler(scheduler) if scheduler is not None else None
    try:
        return _run_sweep(plan, out, force, client, progress, figures, on_chunk)
    finally:
        if client is not None:
            client.close()


def _run_sweep(plan: SweepPlan, out: Path, force: bool, client, progress: bool, figures: bool, on_chunk) -> dict:
    import pyarrow.parquet as pq

    done = _prepare(plan, out, force)
    chunks = plan.chunks()
    final = out / "runs.parquet"
    if final.exists() and len(done) == 0:
        pending = []  # a finished sweep: nothing to redo
    else:
        pending = [c for c in chunks if c[0] not in done]
    traj_dir = None
    if plan.trajectories:
        traj_dir = out / "trajectories"
        traj_dir.mkdir(exist_ok=True)
        traj_dir = str(traj_dir)
    schema = _schema(plan)
    partial = out / "runs.parquet.partial"
    plan_json = plan.to_json()
    finished = plan.total - sum(b - a for a, b in pending)
    bar = _progress(progress, plan.total, finished)
    if pending:
        writer = pq.ParquetWriter(partial, schema)
        try:
            for first in sorted(done):
                writer.write_table(pq.read_table(out / "parts" / f"chunk-{first:09d}.parquet", schema=schema))

            def record(rows):
                table = _table(plan, rows)
                first = int(rows["run_id"][0])
                _write_table_atomic(table, out / "parts" / f"chunk-{first:09d}.parquet")
                writer.write_table(table)
                if bar is not None:
                    bar[0].update(bar[1], advance=len(rows["run_id"]))
                if on_chunk is not None:
                    on_chunk(first)

            if bar is not None:
                bar[0].start()
            if client is not None:
                _run_dask(client, plan_json, pending, traj_dir, record)
            else:
                for a, b in pending:
                    record(run_chunk(plan_json, a, b, traj_dir))
        finally:
            writer.close()
            if bar is not None:
                bar[0].stop()
    # rebuild runs.parquet in run-id order from the journal, atomically
    parts = sorted((out / "parts").glob("chunk-*.parquet"))
    if parts:
        with atomic_file(final) as tmp, pq.ParquetWriter(tmp, schema) as w:
            for p in parts:
                w.write_table(pq.read_table(p, schema=schema))
        shutil.rmtree(out / "parts")
        if partial.exists():
            partial.unlink()
    if final.exists() and (out / "parts").is_dir() and not any((out / "parts").iterdir()):
        (out / "parts").rmdir()  # the journal of a finished sweep is runs.parquet itself
    summary = summarize(plan, out, figures=figures)
    return summary


def _progress(enabled: bool, total: int, finished: int):
    if not enabled:
        return None
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    prog = Progress(TextColumn("sweep"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(), transient=False)
    task = prog.add_task("runs", total=total, completed=finished)
    return prog, task


def connect_scheduler(address: str):
    """A client of the Dask scheduler at ``address`` (``distributed.Client``); raises InputError when there is
    none. Also used by :mod:`unimarch.study.compare`."""
    distributed = require("distributed", "--scheduler")
    try:
        return distributed.Client(address, timeout="10s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise InputError(
            f"--scheduler {address!r}: cannot connect to a Dask scheduler there ({exc}); "
            "start one with `dask scheduler` or check the address"
        ) from None


def _run_dask(client, plan_json: dict, pending, traj_dir, record) -> None:
    from distributed import as_completed

    workers = max(1, sum(client.nthreads().values()))
    window = 2 * workers  # bounded number of chunks in flight (bounded memory)
    queue = list(pending)
    futures = as_completed()
    for _ in range(min(window, len(queue))):
        a, b = queue.pop(0)
        futures.add(client.submit(run_chunk, plan_json, a, b, traj_dir, pure=False))
    for fut in futures:
        record(fut.result())
        fut.release()
        if queue:
            a, b = queue.pop(0)
            futures.add(client.submit(run_chunk, plan_json, a, b, traj_dir, pure=False))
