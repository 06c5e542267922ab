"""How a run is simulated: the method, its steps and tolerances, with the package's one set of defaults."""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["METHODS", "ENGINES", "SimulationSettings", "DEFAULTS", "GRID_SLACK", "step_count",
           "DEFAULT_MEMORY_LIMIT_GB"]

#: Runs estimated to need more memory than this (GB) are refused; ``simulation.memory_limit`` overrides it.
DEFAULT_MEMORY_LIMIT_GB = 4.0

#: Relative slack when a step should divide a span: 20 / 0.001 is 19999.999999999996 in floating point.
GRID_SLACK = 1e-9


def step_count(span: float, step: float) -> int:
    """The number of steps of at most ``step`` that cover ``span`` (at least one)."""
    return max(1, math.ceil(span / step - GRID_SLACK))


METHODS = ("continuous", "rk4", "sampled", "physics")
ENGINES = ("auto", "numpy", "numba")


@dataclass(frozen=True, kw_only=True)
class SimulationSettings:
    """The ``[simulation]`` table of a scenario; every default of the package's simulations is here.

    Parameters
    ----------
    method : {"continuous", "rk4", "sampled", "physics"}
        Adaptive DOP853 with the switches of rule (16) located; fixed-step RK4; the experiment's
        sampled-data loop (zero-order hold at ``control_period``, the plant (3) integrated exactly); the
        same loop against rigid-body robots in MuJoCo (:mod:`unimarch.sim.physics`).
    t_final : float
        Horizon (s).
    output_dt : float
        Spacing of the saved output grid (s); the metrics do not depend on it.
    dt : float
        RK4 step (s).
    control_period : float
        Sampling period of ``"sampled"`` (s); the paper's experiment used 0.02.
    rtol : float
        Relative tolerance of the adaptive solver (``"continuous"``).
    atol : float
        Absolute tolerance of the adaptive solver; it also sets how closely a switch of rule (16) is located.
    seed : int, optional
        Seed of a testbed's noise and losses.
    engine : {"auto", "numpy", "numba"}
        Who computes the run (see :func:`unimarch.sim.simulate.simulate`).
    memory_limit : float
        Runs estimated to need more memory (GB) are refused before they start.
    physics_rate : float
        Physics steps per second of ``"physics"`` (Hz).
    """

    method: str = "continuous"
    t_final: float = 20.0
    output_dt: float = 0.002
    dt: float = 0.001
    control_period: float = 0.02
    rtol: float = 1e-9
    atol: float = 1e-11
    seed: int | None = None
    engine: str = "auto"
    memory_limit: float = DEFAULT_MEMORY_LIMIT_GB
    physics_rate: float = 500.0


DEFAULTS = SimulationSettings()
