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
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import threading
import tomllib
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from ..extras import require

__all__ = ["check_scheduler_address", "MAX_AXIS_VALUES", "MAX_RUNS", "Vary", "SweepPlan", "parse_vary", "run_chunk",
           "run_sweep", "summarize", "METRIC_COLUMNS", "PROXIMITY_COLUMNS"]

#: the closest approach (centre to centre, at the method's own points), its pair ("R1-R2") and time; with
#: the scenario's ``[robot] radius`` the time closer than 2 radius and the first contact (time, pair).
#: Null where there is none: no pair (one robot), no radius (contact columns), no contact, a diverged run.
PROXIMITY_COLUMNS = (
    "min_distance",
    "min_distance_pair",
    "min_distance_t",
    "time_in_contact",
    "first_contact_t",
    "first_contact_pair",
)
_STRING_COLUMNS = ("status", "min_distance_pair", "first_contact_pair")
METRIC_COLUMNS = (
    "J_integral",
    "J_normalized",
    "final_error",
    "max_formation_error",
    "settling_time_2pct",
    "time_in_eta4",
    "time_in_eta4_total",
    "peak_abs_w",
    "peak_abs_u",
    "mode_switches",
    "converged",
    "status",
    *PROXIMITY_COLUMNS,
)
PERTURB_KEYS = ("xy", "xi", "theta")
METHODS = ("rk4", "sampled", "continuous", "scenario")
PLAN_FILE = "sweep.json"
#: the columns of runs.parquet; a sweep directory of another format cannot be resumed (2: the proximity,
#: max formation error and settling time columns)
RUNS_FORMAT = 2


#: Values on one grid axis, and runs in one sweep, beyond which a sweep is refused before it starts.
MAX_AXIS_VALUES = 100_000
MAX_RUNS = 100_000_000
_ADDRESS = re.compile(r"^((tcp|tls|ucx|inproc|ws|wss)://)?[A-Za-z0-9_.\-\[\]:]+:\d{1,5}$|^inproc://.+$")


def check_scheduler_address(address: str) -> str:
    """A Dask scheduler address such as ``tcp://10.0.0.5:8786`` (or ``host:port``); InputError otherwise."""
    if not isinstance(address, str) or not _ADDRESS.match(address.strip()):
        raise InputError(f"--scheduler must be a Dask scheduler address such as tcp://host:8786 or host:8786; "
                         f"got {address!r}")
    return address.strip()


@dataclass(frozen=True)
class Vary:
    """One grid axis: a dotted scenario field and its values."""

    key: str
    values: tuple


def parse_vary(text: str) -> Vary:
    """``KEY=START:STOP:NUM`` (linear), ``KEY=START:STOP:NUM:log`` (geometric) or ``KEY=V1,V2,...``."""
    key, sep, spec = text.partition("=")
    key, spec = key.strip(), spec.strip()
    if not sep or not key or not spec:
        raise InputError(f"--vary expects KEY=START:STOP:NUM or KEY=V1,V2,...; got {text!r}")
    if ":" in spec:
        parts = spec.split(":")
        log = len(parts) == 4 and parts[3] == "log"
        try:
            start, stop, num = float(parts[0]), float(parts[1]), int(parts[2])
        except (ValueError, IndexError):
            num = None
        if len(parts) not in (3, 4) or num is None or (len(parts) == 4 and not log) or num < 1:
            raise InputError(
                f"--vary {key}: range must be START:STOP:NUM with NUM >= 1 (append :log for a "
                f"geometric range); got {spec!r}"
            )
        if log and (start <= 0 or stop <= 0):
            raise InputError(f"--vary {key}: a :log range needs START, STOP > 0; got {spec!r}")
        if num > MAX_AXIS_VALUES:
            raise InputError(f"--vary {key}: {num} values ({num * 8 / 1e9:.3g} GB for the values alone, and one "
                             f"run each) is more than {MAX_AXIS_VALUES}; use NUM <= {MAX_AXIS_VALUES}")
        values = np.geomspace(start, stop, num) if log else np.linspace(start, stop, num)
        return Vary(key, tuple(float(v) for v in values))
    values = []
    for item in spec.split(","):
        item = item.strip()
        try:
            values.append(tomllib.loads(f"v = {item}")["v"])
        except tomllib.TOMLDecodeError:
            values.append(item)  # a bare word is a string, e.g. eta2
    return Vary(key, tuple(values))


@dataclass(frozen=True, kw_only=True)
class SweepPlan:
    """Everything that determines a sweep's runs; saved as ``DIR/sweep.json`` and compared on resume."""

    base: dict
    varies: tuple[Vary, ...] = ()
    runs: int = 1
    seed: int = 0
    perturb: dict = field(default_factory=lambda: {"xy": 0.0, "xi": 0.0, "theta": 0.0})
    method: str = "rk4"
    engine: str = "auto"
    chunk_size: int = 512
    converged_tol: float = 0.01
    trajectories: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.runs, int) or self.runs < 1:
            raise InputError(
                f"--runs must be a whole number >= 1 (Monte-Carlo runs per grid point); got {self.runs!r}"
            )
        if not isinstance(self.chunk_size, int) or self.chunk_size < 1:
            raise InputError(f"--chunk-size must be a whole number >= 1; got {self.chunk_size!r}")
        if self.method not in METHODS:
            raise InputError(f"--method must be one of {', '.join(METHODS)}; got {self.method!r}")
        for k in PERTURB_KEYS:
            v = self.perturb.get(k, 0.0)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise InputError(f"--perturb-{k} must be a finite standard deviation >= 0; got {v!r}")
        if not (math.isfinite(self.converged_tol) and self.converged_tol > 0):
            raise InputError(f"--converged-tol must be > 0 (metres); got {self.converged_tol!r}")
        keys = [v.key for v in self.varies]
        if len(set(keys)) != len(keys):
            raise InputError(f"--vary names a field twice: {keys}; give each field once")
        if self.total > MAX_RUNS:
            raise InputError(f"this sweep has {self.total:.3g} runs ({self.grid_size} grid points x {self.runs}), "
                             f"more than {MAX_RUNS:g} (runs.parquet alone would need about "
                             f"{self.total * 100 / 1e9:.3g} GB); use fewer --vary values or --runs")

    # ------------------------------------------------------------------ geometry of the sweep
    @property
    def grid_size(self) -> int:
        return math.prod(len(v.values) for v in self.varies)

    @property
    def total(self) -> int:
        return self.grid_size * self.runs

    def grid_point(self, g: int) -> dict[str, Any]:
        out, rest = {}, g
        for v in reversed(self.varies):
            rest, i = divmod(rest, len(v.values))
            out[v.key] = v.values[i]
        return {v.key: out[v.key] for v in self.varies}

    def chunks(self) -> list[tuple[int, int]]:
        size = 16 if self.trajectories else self.chunk_size
        return [(a, min(a + size, self.total)) for a in range(0, self.total, size)]

    def to_json(self) -> dict:
        d = asdict(self)
        d["varies"] = [{"key": v.key, "values": list(v.values)} for v in self.varies]
        d["runs_format"] = RUNS_FORMAT
        return d

    @classmethod
    def from_json(cls, d: dict) -> SweepPlan:
        d = dict(d)
        d.pop("runs_format", None)
        d["varies"] = tuple(Vary(v["key"], tuple(v["values"])) for v in d["varies"])
        return cls(**d)


def scenario_for(plan: SweepPlan, g: int):
    """The validated scenario of grid point ``g``."""
    from ..config.scenario import Scenario, apply_override

    data = plan.base
    point = plan.grid_point(g)
    for key, value in point.items():
        data = apply_override(data, key, value)
    if plan.method != "scenario":
        data = apply_override(data, "simulation.method", plan.method)
    data = apply_override(data, "simulation.engine", plan.engine)
    return Scenario.from_dict(data, origin=f"sweep grid point {g} ({point})")


def run_seed(seed: int, run_id: int) -> np.random.SeedSequence:
    return np.random.SeedSequence(seed, spawn_key=(run_id,))


def perturbed_state(plan: SweepPlan, x0: np.ndarray, run_id: int) -> tuple[np.ndarray, int]:
    ss = run_seed(plan.seed, run_id)
    rng = np.random.default_rng(ss)
    sigma = np.array(
        [
            plan.perturb.get("xy", 0.0),
            plan.perturb.get("xy", 0.0),
            plan.perturb.get("xi", 0.0),
            plan.perturb.get("theta", 0.0),
        ]
    )
    return x0 + rng.standard_normal(x0.shape) * sigma, int(ss.generate_state(1)[0])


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

    def put(self, i, j_int, t_f, final, eta4, peak_w, peak_u, switches, ok, max_error=math.nan, settling=None,
            proximity=None) -> None:
        """Row ``i`` from one run's figures (per-robot ones are reduced); a failed run (``ok`` false) gets NaN."""
        metrics = self.columns
        metrics["J_integral"][i] = float(j_int) if ok else math.nan
        metrics["J_normalized"][i] = float(j_int) / t_f if ok else math.nan
        metrics["final_error"][i] = float(final) if ok else math.nan
        metrics["max_formation_error"][i] = float(max_error) if ok else math.nan
        metrics["settling_time_2pct"][i] = settling if ok else None
        for column, value in _proximity_columns(proximity if ok else None).items():
            metrics[column][i] = value
        metrics["time_in_eta4"][i] = float(np.max(eta4)) if ok else math.nan
        metrics["time_in_eta4_total"][i] = float(np.sum(eta4)) if ok else math.nan
        metrics["peak_abs_w"][i] = float(np.max(peak_w)) if ok else math.nan
        metrics["peak_abs_u"][i] = float(np.max(peak_u)) if ok else math.nan
        metrics["mode_switches"][i] = int(np.sum(switches)) if ok else -1
        metrics["converged"][i] = bool(ok and math.isfinite(final) and final < self.converged_tol)
        metrics["status"][i] = "ok" if ok else "diverged"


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
            # a testbed (noise, latency, ...) is simulated run by run by unimarch.realistic
            "testbed" if getattr(sc, "testbed", None) is not None
            else resolve_engine(s.engine, s.method, sc.controller),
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
            method=s.method,
            t_final=s.t_final,
            dt=s.dt,
            output_dt=s.output_dt,
            control_period=s.control_period,
            robots=[c.robot for c in scs],
        )
    for j, i in enumerate(members):
        settle = float(b.settling_time[j])
        put(
            i,
            b.J_integral[j],
            b.grid.output_t[-1],
            b.final_error[j],
            b.time_in_eta4[j],
            b.peak_abs_w[j],
            b.peak_abs_u[j],
            b.switch_counts[j],
            b.status[j] == OK,
            b.max_error[j],
            None if math.isnan(settle) else settle,
            b.proximity(j),
        )


def _run_each(scs: list, members: list[int], ids: np.ndarray, x0s: list, seeds: list, traj_dir: str | None,
              put) -> None:
    """One group run by run through :func:`_run_one` (the numpy engine, continuous runs, testbeds)."""
    for j, i in enumerate(members):
        _run_one(scs[j], x0s[i], int(ids[i]), traj_dir, put, i, seeds[i])


def _run_one(sc, x0, run_id, traj_dir, put, i, seed) -> None:
    """One run through :func:`unimarch.simulate.simulate`; a testbed's noise is seeded with the run seed."""
    import dataclasses

    from ..errors import SimulationError
    from ..sim.metrics import compute_metrics
    from ..sim.simulate import simulate

    s = sc.simulation
    testbed = getattr(sc, "testbed", None)
    if testbed is not None:
        testbed = dataclasses.replace(testbed, seed=int(seed))
    try:
        with _KERNEL_LOCK:
            res = simulate(
                sc.controller,
                sc.path,
                x0,
                s.t_final,
                method=s.method,
                output_dt=s.output_dt,
                dt=s.dt,
                control_period=s.control_period,
                rtol=s.rtol,
                atol=s.atol,
                engine=s.engine,
                testbed=testbed,
            )
    except SimulationError:
        put(i, math.nan, s.t_final, math.nan, 0, 0, 0, 0, False)
        return
    m = compute_metrics(res, sc.robot)
    put(
        i,
        m["J_integral"],
        res.t_final,
        m["final_formation_error"],
        m["time_in_eta4"],
        m["peak_abs_w"],
        m["peak_abs_u"],
        m["mode_switches"],
        True,
        m["max_formation_error"],
        m["settling_time_2pct"],
        m["proximity"],
    )
    if traj_dir is not None:
        target = Path(traj_dir) / f"run-{run_id:09d}.npz"
        tmp = target.with_suffix(".tmp.npz")
        np.savez_compressed(
            tmp, t=res.t, states=res.states, inputs=res.inputs, modes=res.modes, errors=res.errors
        )
        os.replace(tmp, target)


def _proximity_columns(proximity: dict | None) -> dict:
    """The :data:`PROXIMITY_COLUMNS` of a run from its proximity report (:func:`unimarch.sim.metrics.proximity`,
    or :meth:`unimarch.sim.batch.BatchResult.proximity`, the same keys); all null for None."""
    p = proximity or {}

    def pair(names):
        return None if names is None else "-".join(names)

    return {"min_distance": p.get("min_distance"), "min_distance_pair": pair(p.get("min_distance_pair")),
            "min_distance_t": p.get("min_distance_t"), "time_in_contact": p.get("time_in_contact"),
            "first_contact_t": p.get("first_contact_t"), "first_contact_pair": pair(p.get("first_contact_pair"))}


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
    for c in METRIC_COLUMNS:
        typ = {"converged": pa.bool_(), "mode_switches": pa.int64(), **dict.fromkeys(_STRING_COLUMNS, pa.string())}.get(
            c, pa.float64()
        )
        fields.append(pa.field(c, typ))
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

    tmp = target.with_name(target.name + ".tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, target)


def _write_text_atomic(target: Path, text: str) -> None:
    tmp = target.with_name(target.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, target)


def _prepare(plan: SweepPlan, out: Path, force: bool) -> set[int]:
    """Create or reopen ``out``; returns the first ids of journalled chunks."""
    manifest = out / PLAN_FILE
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {str(out)!r} exists and is not a directory; choose another --out")
    if out.exists() and force:
        shutil.rmtree(out)
    if out.exists() and any(out.iterdir()):
        if not manifest.exists():
            raise InputError(
                f"--out {str(out)!r} exists and holds no sweep; choose another --out or pass --force"
            )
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
    _write_text_atomic(manifest, json.dumps(plan.to_json(), indent=2, sort_keys=True) + "\n")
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
    client = _connect(scheduler) if scheduler is not None else None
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
        tmp = out / "runs.parquet.tmp"
        with pq.ParquetWriter(tmp, schema) as w:
            for p in parts:
                w.write_table(pq.read_table(p, schema=schema))
        os.replace(tmp, final)
        shutil.rmtree(out / "parts")
        (out / "parts").mkdir()
        if partial.exists():
            partial.unlink()
    summary = summarize(plan, out, figures=figures)
    return summary


def _progress(enabled: bool, total: int, finished: int):
    if not enabled:
        return None
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    prog = Progress(
        TextColumn("sweep"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(), transient=False
    )
    task = prog.add_task("runs", total=total, completed=finished)
    return prog, task


def _connect(address: str):
    """A client of the Dask scheduler at ``address``; raises InputError when there is none."""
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


# ---------------------------------------------------------------------------------------------- summary
def summarize(plan: SweepPlan, out: Path, *, figures: bool = True) -> dict:
    """Per-grid-point statistics (``summary.json``, ``summary.csv``) and the figures."""
    import pyarrow.parquet as pq

    out = Path(out)
    cols = ["grid_index", "J_integral", "final_error", "time_in_eta4", "peak_abs_w", "converged"]
    names = set(pq.read_schema(out / "runs.parquet").names)
    proximity = ("min_distance", "time_in_contact", "first_contact_t")
    cols += [c for c in proximity if c in names]   # format 2 on
    table = pq.read_table(out / "runs.parquet", columns=cols)
    # nulls (no closest pair: one robot; no radius; no contact) as nan
    data = {c: np.asarray(table.column(c).to_numpy(zero_copy_only=False), dtype=float if c in proximity else None)
            for c in cols}
    assessed = "time_in_contact" in data and bool(np.any(np.isfinite(data["time_in_contact"])))   # a radius
    grid = data["grid_index"].astype(int)
    rows = []
    for g in range(plan.grid_size):
        sel = grid == g
        J = data["J_integral"][sel]
        row = {
            "grid_index": g,
            **plan.grid_point(g),
            "runs": int(sel.sum()),
            "converged_fraction": float(np.mean(data["converged"][sel])) if sel.any() else math.nan,
        }
        for name in ("J_integral", "final_error", "time_in_eta4", "peak_abs_w"):
            x = data[name][sel]
            x = x[np.isfinite(x)]
            row[f"{name}_median"] = float(np.median(x)) if x.size else math.nan
            row[f"{name}_mean"] = float(np.mean(x)) if x.size else math.nan
        if "min_distance" in data:   # the closest two robots came over the runs, and how many runs touched
            d = data["min_distance"][sel]
            d = d[np.isfinite(d)]
            row["min_distance_min"] = float(np.min(d)) if d.size else math.nan
            row["min_distance_median"] = float(np.median(d)) if d.size else math.nan
        if assessed:
            row["touching_fraction"] = float(np.mean(np.isfinite(data["first_contact_t"][sel]))) if sel.any() \
                else math.nan
        finite = J[np.isfinite(J)]
        row["J_integral_std"] = float(np.std(finite)) if finite.size else math.nan
        row["J_integral_p05"] = float(np.percentile(finite, 5)) if finite.size else math.nan
        row["J_integral_p95"] = float(np.percentile(finite, 95)) if finite.size else math.nan
        rows.append(row)
    summary = {
        "runs": int(grid.size),
        "grid_size": plan.grid_size,
        "replicates": plan.runs,
        "converged_fraction": float(np.mean(data["converged"])),
        "diverged": int(np.sum(~np.isfinite(data["J_integral"]))),
        **({"touching_runs": int(np.sum(np.isfinite(data["first_contact_t"])))} if assessed else {}),
        "varied": [v.key for v in plan.varies],
        "grid": rows,
    }
    _write_text_atomic(out / "summary.json", json.dumps(summary, indent=2, allow_nan=True) + "\n")
    keys = list(rows[0].keys())
    lines = [",".join(keys)] + [",".join(str(r[k]) for k in keys) for r in rows]
    _write_text_atomic(out / "summary.csv", "\n".join(lines) + "\n")
    if figures:
        summary["figures"] = write_figures(plan, out, data, rows)
    return summary


def write_figures(plan: SweepPlan, out: Path, data: dict, rows: list[dict]) -> list[str]:
    """Histograms, J against a swept parameter, a heat map for two; returns the file names.

    Drawn by :func:`unimarch.viz.sweep_figures.write_sweep_figures` (only viz/ imports matplotlib).
    """
    from ..viz.sweep_figures import write_sweep_figures

    return write_sweep_figures(plan, out, data, rows)
