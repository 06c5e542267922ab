"""How a run is simulated: the method, its steps and tolerances, with the package's one set of defaults."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

__all__ = [
    "ENGINES",
    "SimulationSettings",
    "DEFAULTS",
    "GRID_SLACK",
    "step_count",
    "DEFAULT_MEMORY_LIMIT_GB",
    "with_overrides",
]

#: Runs estimated to need more memory than this (GB) are refused; ``simulation.memory_limit`` overrides it.
DEFAULT_MEMORY_LIMIT_GB = 4.0

#: Relative slack when a step should divide a span: 20 / 0.001 is 19999.999999999996 in floating point.
GRID_SLACK = 1e-9


def step_count(span: float, step: float) -> int:
    """The number of steps of at most ``step`` that cover ``span`` (at least one)."""
    return max(1, math.ceil(span / step - GRID_SLACK))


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
    max_switches : int
        Safety limit on the number of mode switches of ``"continuous"`` (a Zeno-like chattering commutation
        raises); not a scenario field.
    physics_rate : float
        Physics steps per second of ``"physics"`` (Hz).
    physics : unimarch.sim.physics.loop.PhysicsSettings or None
        The rigid-body robot (and rate) of ``"physics"``, which needs it; not a scenario field (a scenario
        builds it from ``[robot]`` and ``physics_rate``).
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
    max_switches: int = 100_000
    physics_rate: float = 500.0
    physics: object = None


DEFAULTS = SimulationSettings()


def with_overrides(
    settings: SimulationSettings | None, where: str, t_final: float | None = None, **overrides
) -> SimulationSettings:
    """``settings`` (default :data:`DEFAULTS`) with ``t_final`` (when not None) and the named fields replaced.

    Parameters
    ----------
    settings : SimulationSettings or None
        The base value.
    where : str
        The function taking the overrides, named in the error.
    t_final : float, optional
        The horizon (s), replacing ``settings.t_final``.
    **overrides
        Fields of :class:`SimulationSettings`, e.g. ``method="rk4"``.

    Returns
    -------
    SimulationSettings
        ``settings`` itself when nothing is replaced.

    Raises
    ------
    TypeError
        A keyword that is no field (with the field it was probably meant to be).
    """
    from ..validate import did_you_mean

    settings = DEFAULTS if settings is None else settings
    if not isinstance(settings, SimulationSettings):
        raise TypeError(
            f"{where}: settings must be a unimarch.sim.settings.SimulationSettings; got {type(settings).__name__}"
        )
    names = [f.name for f in dataclasses.fields(SimulationSettings)]
    for key in overrides:
        if key not in names:
            raise TypeError(f"{where}() got an unexpected keyword argument {key!r}{did_you_mean(key, names)}")
    if t_final is not None:
        overrides["t_final"] = t_final
    return dataclasses.replace(settings, **overrides) if overrides else settings
