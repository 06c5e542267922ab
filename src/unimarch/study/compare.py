"""``unimarch compare``: several laws on one scenario, scored the same way, into one directory.

Every law runs the same scenario (its ``controller.law`` replaced; the baselines take their gains from
the scenario or their defaults, :mod:`unimarch.model.baselines`): one run each from the scenario's initial
state, or ``runs`` perturbed initial states drawn by the sweep's machinery
(:func:`unimarch.study.sweep.perturbed_state`, stream ``SeedSequence(seed, spawn_key=(replicate,))``).
Replicate ``r`` starts from the same state (and, on a testbed, the same noise seed) for every law, so the
laws are compared run by run (paired), not only by their medians.

Each run is a pure function of the plan, the law and the replicate (:func:`compare_run`), so a Dask cluster
can run them (``scheduler``). The directory (written atomically) holds ``compare.json`` (plan, per-run
rows, per-law medians and spreads, one sentence per metric), ``table.csv``, ``runs.csv``, the overlay
figures ``errors.png`` and ``orientation.png``, ``scenario.toml`` and ``report.html``.

Metrics per run (robots' midpoints, eq. 6, for every law):

* ``J_integral`` (Sec. 4.2 without 1/t_f), ``final_formation_error``, ``max_formation_error`` (m);
* ``orientation_disagreement_final``: ``max_ij |theta_i - theta_j|`` (wrapped) at ``t_f`` (rad), and
  ``orientation_settling_time``: the time after which it stays below ``orientation_tol`` (None: never);
* ``peak_wheel_speed`` (rad/s, either wheel, any robot) and ``time_at_wheel_limit`` (s, the robot that
  spends longest at or beyond ``max_wheel_speed``; on a testbed the control periods the limit scaled the
  set-point down); with no ``[robot]`` in the scenario the assumed preset ``ysr-a-assumed`` is used;
* ``min_distance``: the closest approach of two robots (m); ``time_in_eta4`` (s, the longest robot).
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import asdict, dataclass, field

import numpy as np

from ..errors import InputError, SimulationError
from ..model.baselines import ALL_LAWS, required_information
from ..validate import did_you_mean

__all__ = [
    "ComparePlan",
    "METRICS",
    "compare_run",
    "run_compare",
    "parse_laws",
    "summarise_runs",
    "orientation_disagreement",
]

#: (key, label, better): the table's metrics in order; ``better`` is "lower" or "higher".
METRICS = (
    ("J_integral", "J (m s)", "lower"),
    ("final_formation_error", "final formation error (m)", "lower"),
    ("max_formation_error", "max formation error (m)", "lower"),
    ("orientation_disagreement_final", "orientation disagreement at t_f (rad)", "lower"),
    ("orientation_settling_time", "orientation settling time (s)", "lower"),
    ("peak_wheel_speed", "peak wheel speed (rad/s)", "lower"),
    ("time_at_wheel_limit", "time at the wheel limit (s)", "lower"),
    ("min_distance", "closest approach (m)", "higher"),
    ("time_in_eta4", "time in eta4 (s)", "lower"),
)
#: Points per series kept for the figures.
SERIES_POINTS = 1000
_ASSUMED_ROBOT = "ysr-a-assumed"


def parse_laws(text: str) -> tuple[str, ...]:
    """``"eta1,eta2,frontpoint"`` -> the laws, each once; InputError naming a wrong one."""
    laws = tuple(x.strip() for x in str(text).split(",") if x.strip())
    if not laws:
        raise InputError(f"--laws must list one or more of {', '.join(ALL_LAWS)}, comma-separated; got {text!r}")
    for law in laws:
        if law not in ALL_LAWS:
            raise InputError(
                f"--laws: {law!r} is not a law; choose from {', '.join(ALL_LAWS)}{did_you_mean(law, ALL_LAWS)}"
            )
    if len(set(laws)) != len(laws):
        raise InputError(f"--laws names a law twice: {text!r}; give each law once")
    return laws


@dataclass(frozen=True, kw_only=True)
class ComparePlan:
    """What to compare: a scenario table, the laws and the runs.

    Parameters
    ----------
    base : dict
        The scenario's resolved table (:meth:`Scenario.to_dict`).
    laws : tuple of str
        Laws of :data:`unimarch.model.baselines.ALL_LAWS`.
    runs : int
        1: the scenario's own initial state; more: that many perturbed initial states per law.
    seed : int
        Seed of the perturbations (and of a testbed's noise per replicate).
    perturb : dict
        Standard deviations ``xy`` (m), ``xi`` (m/s), ``theta`` (rad) of the Gaussian perturbations.
    orientation_tol : float
        Band (rad) that defines ``orientation_settling_time``.

    Raises
    ------
    InputError
        No law, an unknown one, ``runs < 1``, a negative deviation, ``orientation_tol <= 0``, or a law
        whose scenario does not validate.
    """

    base: dict
    laws: tuple[str, ...]
    runs: int = 1
    seed: int = 0
    perturb: dict = field(default_factory=lambda: {"xy": 0.0, "xi": 0.0, "theta": 0.0})
    orientation_tol: float = 0.05

    def __post_init__(self) -> None:
        object.__setattr__(self, "laws", parse_laws(",".join(self.laws)))
        if not isinstance(self.runs, int) or isinstance(self.runs, bool) or self.runs < 1:
            raise InputError(f"--runs must be a whole number >= 1; got {self.runs!r}")
        if not (
            isinstance(self.orientation_tol, (int, float))
            and math.isfinite(self.orientation_tol)
            and self.orientation_tol > 0
        ):
            raise InputError(f"--orientation-tol must be > 0 (rad); got {self.orientation_tol!r}")
        for key in ("xy", "xi", "theta"):
            v = self.perturb.get(key, 0.0)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise InputError(f"--perturb-{key} must be a finite standard deviation >= 0; got {v!r}")
        for law in self.laws:  # every law's scenario validates before any work
            self.scenario(law).check()

    @property
    def total(self) -> int:
        """Runs in all (laws x runs)."""
        return len(self.laws) * self.runs

    def scenario(self, law: str):
        """The scenario with ``controller.law = law``.

        Parameters
        ----------
        law : str

        Returns
        -------
        Scenario
        """
        from ..config.scenario import Scenario, apply_override

        return Scenario.from_dict(apply_override(self.base, "controller.law", law), origin=f"compare, law {law}")

    def to_json(self) -> dict:
        """The plan as plain JSON data (what a Dask worker receives).

        Returns
        -------
        dict
        """
        d = asdict(self)
        d["laws"] = list(self.laws)
        return d

    @classmethod
    def from_json(cls, d: dict) -> ComparePlan:
        """The plan of :meth:`to_json`.

        Parameters
        ----------
        d : dict

        Returns
        -------
        ComparePlan
        """
        return cls(**{**d, "laws": tuple(d["laws"])})


def _initial_state(plan: ComparePlan, scenario, replicate: int) -> tuple[np.ndarray, int | None]:
    """The replicate's initial state and testbed seed: the scenario's own for one run, else the sweep's draw."""
    from .sweep_plan import SweepPlan, perturbed_state

    if plan.runs == 1:
        return scenario.initial_state, None
    sweep = SweepPlan(base=plan.base, runs=plan.runs, seed=plan.seed, perturb=dict(plan.perturb))
    return perturbed_state(sweep, scenario.initial_state, replicate)


def orientation_disagreement(theta: np.ndarray) -> np.ndarray:
    """The orientation disagreement ``max_ij |wrap(theta_i - theta_j)|`` over time (Theorem 1's claim).

    Parameters
    ----------
    theta : ndarray, shape (T, n)
        Headings (rad).

    Returns
    -------
    ndarray, shape (T,)
        Radians in [0, pi]; 0 for one robot.
    """
    from ..model.switching import wrap_angle

    n = theta.shape[-1]
    if n < 2:
        return np.zeros(theta.shape[0])
    i, j = np.triu_indices(n, 1)
    return np.max(np.abs(wrap_angle(theta[:, i] - theta[:, j])), axis=1)


def _stays_below_after(signal: np.ndarray, t: np.ndarray, tol: float) -> float | None:
    above = np.flatnonzero(signal > tol)
    if above.size == 0:
        return float(t[0])
    return None if above[-1] == signal.size - 1 else float(t[above[-1] + 1])


def _wheels(result, robot, limit: float | None) -> tuple[float, float | None]:
    """Peak wheel speed (rad/s) and the longest time a robot's wheels are at/beyond ``limit`` (s)."""
    from ..model.unicycle import wheel_speeds
    from ..sim.result import trapezoid_weights

    s = result.samples
    if s is not None:
        t, weight, xi, w = s.t, s.weight, s.xi, s.w
    else:
        t, xi, w = result.t, result.states[..., 2], result.inputs[..., 1]
        weight = trapezoid_weights(t)
    saturated = getattr(result, "saturated", None)
    if saturated is not None and result.testbed.robot is not None:  # testbed: the wheels as realised
        right, left = result.wheel_speeds()
    else:
        right, left = wheel_speeds(xi, w, robot)
    wheel = np.maximum(np.abs(right), np.abs(left))  # (T, n)
    peak = float(np.max(wheel))
    if saturated is not None and limit is not None:  # testbed: periods the limit scaled the set-point down
        period = float(np.median(np.diff(result.sample_t))) if result.sample_t.size > 1 else result.t_final
        return peak, float(np.max(saturated.sum(axis=0)) * period)
    if limit is None:
        return peak, None
    return peak, float(np.max(np.sum(weight[:, None] * (wheel >= limit), axis=0)))


def _wheel_limit(sc, assumed) -> float | None:
    """The wheel-speed limit (rad/s) the time at the limit is measured against: the testbed's, the scenario's
    ``robot.max_wheel_speed`` (or its robot preset's), else the assumed preset's."""
    from ..sim.testbed import ROBOT_PRESETS

    if sc.testbed is not None and sc.testbed.limits.max_wheel_speed is not None:
        return sc.testbed.limits.max_wheel_speed
    given = sc.data.get("robot", {})
    if "max_wheel_speed" in given:
        return float(given["max_wheel_speed"])
    if "preset" in given:
        return ROBOT_PRESETS[given["preset"]].max_wheel_speed
    return assumed.max_wheel_speed if sc.robot is None else None


def _decimate(t: np.ndarray, *ys: np.ndarray) -> tuple[np.ndarray, ...]:
    step = max(1, int(math.ceil(t.size / SERIES_POINTS)))
    idx = np.unique(np.r_[np.arange(0, t.size, step), t.size - 1])
    return (t[idx], *(y[idx] for y in ys))


def compare_run(plan_json: dict, law: str, replicate: int) -> dict:
    """One law on one replicate: its metrics row and its series (a pure function, safe on a Dask worker).

    Parameters
    ----------
    plan_json : dict
        :meth:`ComparePlan.to_json`.
    law : str
        One of the plan's laws.
    replicate : int
        ``0 .. runs - 1``.

    Returns
    -------
    dict
        ``law``, ``replicate``, ``status`` ("ok" or "diverged"), the :data:`METRICS` values (None where
        undefined), ``notes``, and ``series``: ``t``, ``error``, ``orientation`` lists (decimated).
    """
    from ..model.unicycle import DifferentialDrive
    from ..sim.metrics import total_error
    from ..sim.testbed import ROBOT_PRESETS
    from .run import run_scenario

    plan = ComparePlan.from_json(plan_json)
    sc = plan.scenario(law)
    x0, seed = _initial_state(plan, sc, replicate)
    row = {"law": law, "replicate": int(replicate), "status": "ok", "notes": []}
    try:  # the study-level run; compare=False: no ideal twin of a testbed run (compare's metrics need none)
        run = run_scenario(sc, initial_state=x0, testbed_seed=seed, compare=False)
    except SimulationError as exc:
        row.update({key: None for key, _, _ in METRICS}, status="diverged", notes=[str(exc)], series=None)
        return row
    res, m = run.result, run.metrics
    preset = ROBOT_PRESETS[_ASSUMED_ROBOT]
    robot = sc.robot or DifferentialDrive(
        wheel_radius=preset.wheel_radius, axle_length=preset.axle_length, radius=preset.radius
    )
    limit = _wheel_limit(sc, preset)
    theta_gap = orientation_disagreement(res.states[..., 3])
    peak, at_limit = _wheels(res, robot, limit)
    row.update(
        {
            "J_integral": m["J_integral"],
            "final_formation_error": m["final_formation_error"],
            "max_formation_error": m["max_formation_error"],
            "orientation_disagreement_final": float(theta_gap[-1]),
            "orientation_settling_time": _stays_below_after(theta_gap, res.t, plan.orientation_tol),
            "peak_wheel_speed": peak,
            "time_at_wheel_limit": at_limit,
            "min_distance": m["proximity"].get("min_distance"),
            "time_in_eta4": float(max(m["time_in_eta4"], default=0.0)),
            "notes": list(res.notes),
        }
    )
    t, err, gap = _decimate(res.t, total_error(res), theta_gap)
    row["series"] = {"t": t.tolist(), "error": err.tolist(), "orientation": gap.tolist()}
    return row


def _value(row: dict, key: str) -> float:
    """A row's metric as a float: nan for a diverged run; a settling time that never came is +inf."""
    v = row.get(key)
    if row["status"] != "ok":
        return math.nan
    if v is None:
        return math.inf if key == "orientation_settling_time" else math.nan
    return float(v)


def summarise_runs(plan: ComparePlan, rows: list[dict]) -> dict:
    """Per-law medians and 5-95 % spreads, and one sentence per metric saying which law wins and by how much.

    Parameters
    ----------
    plan : ComparePlan
    rows : list of dict
        :func:`compare_run` results (any order).

    Returns
    -------
    dict
        ``laws`` (per law: ``runs``, ``diverged``, ``information`` and per metric ``median``, ``p05``,
        ``p95``), ``verdicts`` (per metric: ``winner``, ``sentence``, ``paired_win_fraction``).
    """
    by_law = {law: sorted((r for r in rows if r["law"] == law), key=lambda r: r["replicate"]) for law in plan.laws}
    laws = {}
    values = {}
    for law, rs in by_law.items():
        entry = {
            "runs": len(rs),
            "diverged": sum(r["status"] != "ok" for r in rs),
            "information": {role: sorted(required_information(law, role)) for role in ("leader", "follower")},
        }
        for key, _, _ in METRICS:
            x = np.array([_value(r, key) for r in rs])
            values[(law, key)] = x
            ok = x[~np.isnan(x)]
            # not interpolated ("lower"/"higher"): a settling time that never came (inf) stays inf, not nan
            entry[key] = {
                "median": _num(np.median(ok)) if ok.size else None,
                "p05": _num(np.percentile(ok, 5, method="lower")) if ok.size else None,
                "p95": _num(np.percentile(ok, 95, method="higher")) if ok.size else None,
            }
        laws[law] = entry
    verdicts = {key: _verdict(plan, key, label, better, laws, values) for key, label, better in METRICS}
    return {"laws": laws, "verdicts": verdicts}


def _num(x) -> float | None:
    """JSON-safe: inf (a settling that never came) as None."""
    x = float(x)
    return x if math.isfinite(x) else None


def _show(x: float | None, unit: str) -> str:
    return "never" if x is None else f"{x:.4g}{unit}"


def _verdict(plan: ComparePlan, key: str, label: str, better: str, laws: dict, values: dict) -> dict:
    unit = label[label.rfind("(") + 1 : -1] if label.endswith(")") else ""
    unit = f" {unit}" if unit else ""
    name = label.rsplit(" (", 1)[0]
    med = {}
    for law in plan.laws:
        x = values[(law, key)]
        x = x[~np.isnan(x)]
        if x.size:
            med[law] = float(np.median(x))
    if len(med) < 1:
        return {"winner": None, "sentence": f"{name}: no law has a value (every run diverged or it is undefined)."}
    sign = 1.0 if better == "lower" else -1.0
    ranked = sorted(med, key=lambda law: sign * med[law])
    best, a = ranked[0], med[ranked[0]]
    tied = [law for law in ranked if math.isclose(med[law], a, rel_tol=1e-9, abs_tol=1e-12)]
    if len(tied) == len(ranked):
        text = (
            f"{name}: every law gives {_show(_num(a), unit)}; no winner."
            if len(ranked) > 1
            else f"{name}: only {best} has a value ({_show(_num(a), unit)})."
        )
        return {"winner": None, "sentence": text}
    second = ranked[len(tied)]
    b = med[second]
    if math.isinf(b):
        how = f"{second} (next best) never gets there"
    else:
        diff = abs(b - a)
        rel = f", {100 * diff / abs(b):.3g} % {'lower' if better == 'lower' else 'higher'}" if b != 0 else ""
        how = f"{_show(_num(diff), unit)} better than {second} ({_show(_num(b), unit)}{rel})"
    who = f"{best} wins" if len(tied) == 1 else f"{', '.join(tied[:-1])} and {tied[-1]} tie"
    text = f"{name}: {who} with {'a median of ' if plan.runs > 1 else ''}{_show(_num(a), unit)}, {how}"
    out = {"winner": best if len(tied) == 1 else None, "tied": tied, "runner_up": second}
    if plan.runs > 1:  # paired: replicate r started from the same state for every law
        fractions = []
        for other in plan.laws:
            if other in tied:
                continue
            x, y = values[(best, key)], values[(other, key)]
            both = ~(np.isnan(x) | np.isnan(y))
            if both.any():
                fractions.append(float(np.mean((sign * x[both]) < (sign * y[both]))))
        if fractions:
            out["paired_win_fraction"] = min(fractions)
            text += (
                f"; {'it beats' if len(tied) == 1 else f'{best} beats'} every law outside the lead in at "
                f"least {100 * min(fractions):.0f} % of the {plan.runs} paired runs"
            )
    out["sentence"] = text + "."
    return out


def _csv(rows: list[dict], columns: list[str]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow(["" if r.get(c) is None else r.get(c) for c in columns])
    return buf.getvalue()


def _table_rows(plan: ComparePlan, summary: dict) -> list[dict]:
    out = []
    for law in plan.laws:
        e = summary["laws"][law]
        row = {"law": law, "runs": e["runs"], "diverged": e["diverged"]}
        for key, _, _ in METRICS:
            row[f"{key}_median"] = e[key]["median"]
            row[f"{key}_p05"] = e[key]["p05"]
            row[f"{key}_p95"] = e[key]["p95"]
        row["leader_information"] = " ".join(e["information"]["leader"])
        row["follower_information"] = " ".join(e["information"]["follower"])
        out.append(row)
    return out


def _series(plan: ComparePlan, rows: list[dict], which: str) -> dict:
    out = {}
    for law in plan.laws:
        ok = [r for r in rows if r["law"] == law and r["status"] == "ok"]
        if not ok:
            continue
        t = np.array(ok[0]["series"]["t"])
        runs = [np.interp(t, r["series"]["t"], r["series"][which]) for r in ok]
        out[law] = (t, np.array(runs))
    return out


def run_compare(
    plan: ComparePlan, out, *, force: bool = False, scheduler: str | None = None, say=None, figures: bool = True
) -> dict:
    """Run every law of ``plan`` into directory ``out`` (atomically); returns the summary.

    Parameters
    ----------
    plan : ComparePlan
    out : str or Path
        The output directory (refused if it exists, unless ``force``).
    force : bool
        Replace an existing directory.
    scheduler : str, optional
        A Dask scheduler address: the runs go to its workers.
    say : callable, optional
        Progress lines (``say(text)``), one per finished run.
    figures : bool
        Draw the overlay figures (``report.html`` is written either way).

    Returns
    -------
    dict
        What ``compare.json`` holds.
    """
    from pathlib import Path

    import tomli_w

    from .output import atomic_directory, check_target, dumps
    from .sweep import check_scheduler_address, connect_scheduler

    out = Path(out)
    check_target(out, force)
    client = connect_scheduler(check_scheduler_address(scheduler)) if scheduler is not None else None
    tasks = [(law, r) for law in plan.laws for r in range(plan.runs)]
    rows: list[dict] = []
    plan_json = plan.to_json()

    def done(row):
        rows.append(row)
        if say is not None:
            tail = "" if row["status"] == "ok" else " (diverged)"
            say(f"{len(rows)}/{len(tasks)} runs: {row['law']} run {row['replicate'] + 1}{tail}")

    try:
        if client is not None:
            from distributed import as_completed

            futures = [client.submit(compare_run, plan_json, law, r, pure=False) for law, r in tasks]
            for fut in as_completed(futures):
                done(fut.result())
        else:
            for law, r in tasks:
                done(compare_run(plan_json, law, r))
    finally:
        if client is not None:
            client.close()
    summary = summarise_runs(plan, rows)
    rows.sort(key=lambda r: (plan.laws.index(r["law"]), r["replicate"]))
    base = plan.scenario(plan.laws[0])
    robot = "the scenario's [robot]" if base.robot is not None else f"{_ASSUMED_ROBOT} (ASSUMED: no [robot] given)"
    result = {
        "scenario": base.name,
        "method": base.simulation.method,
        "t_final": base.simulation.t_final,
        "robot": robot,
        "plan": {k: v for k, v in plan_json.items() if k != "base"},
        "metrics": [{"key": k, "label": label, "better": b} for k, label, b in METRICS],
        **summary,
        "runs": [{k: v for k, v in r.items() if k != "series"} for r in rows],
    }
    with atomic_directory(out, force=force) as tmp:
        (tmp / "scenario.toml").write_text(tomli_w.dumps(plan.base), encoding="utf-8")
        (tmp / "compare.json").write_text(dumps(result), encoding="utf-8")
        table = _table_rows(plan, summary)
        (tmp / "table.csv").write_text(_csv(table, list(table[0])), encoding="utf-8")
        cols = ["law", "replicate", "status", *(k for k, _, _ in METRICS)]
        (tmp / "runs.csv").write_text(_csv(rows, cols), encoding="utf-8")
        if figures:
            _figures(tmp, plan, rows, base.name)
        from ..viz.compare_report import write_compare_report

        write_compare_report(tmp, result)
    return json.loads(dumps(result))


def _figures(directory, plan: ComparePlan, rows: list[dict], name: str) -> None:
    from ..viz.compare_figures import fig_compare_errors, fig_compare_orientation
    from ..viz.files import save_figure

    errors, orientation = _series(plan, rows, "error"), _series(plan, rows, "orientation")
    if errors:
        save_figure(
            fig_compare_errors(errors, runs=plan.runs, title=f"{name}: formation error by law"), directory, "errors"
        )
        save_figure(
            fig_compare_orientation(orientation, runs=plan.runs, title=f"{name}: orientation disagreement by law"),
            directory,
            "orientation",
        )
