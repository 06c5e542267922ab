"""A sweep's plan: the base scenario, the grid of ``--vary`` axes, the Monte-Carlo replicates and the seed.

Everything about a run is a pure function of the plan and its run id (:mod:`unimarch.study.sweep`): the grid
point's scenario (:func:`scenario_for`) and the run's perturbed initial state (:func:`perturbed_state`, from
``numpy.random.SeedSequence(seed, spawn_key=(run_id,))``).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from ..errors import InputError

__all__ = [
    "MAX_AXIS_VALUES",
    "MAX_RUNS",
    "METHODS",
    "PERTURB_KEYS",
    "PLAN_FILE",
    "RUNS_FORMAT",
    "Vary",
    "SweepPlan",
    "parse_vary",
    "scenario_for",
    "run_seed",
    "perturbed_state",
]

PERTURB_KEYS = ("xy", "xi", "theta")
METHODS = ("rk4", "sampled", "continuous", "physics", "scenario")
PLAN_FILE = "sweep.json"
#: the columns of runs.parquet; a sweep directory of another format cannot be resumed (2: the proximity,
#: max formation error and settling time columns; 3: final_error named final_formation_error, as in metrics.json)
RUNS_FORMAT = 3


#: Values on one grid axis, and runs in one sweep, beyond which a sweep is refused before it starts.
MAX_AXIS_VALUES = 100_000
MAX_RUNS = 100_000_000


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
            raise InputError(
                f"--vary {key}: {num} values ({num * 8 / 1e9:.3g} GB for the values alone, and one "
                f"run each) is more than {MAX_AXIS_VALUES}; use NUM <= {MAX_AXIS_VALUES}"
            )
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
            raise InputError(f"--runs must be a whole number >= 1 (Monte-Carlo runs per grid point); got {self.runs!r}")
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
            raise InputError(
                f"this sweep has {self.total:.3g} runs ({self.grid_size} grid points x {self.runs}), "
                f"more than {MAX_RUNS:g} (runs.parquet alone would need about "
                f"{self.total * 100 / 1e9:.3g} GB); use fewer --vary values or --runs"
            )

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
