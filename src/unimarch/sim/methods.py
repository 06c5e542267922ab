"""The simulation methods, one table (as SciPy's ``solve_ivp`` keeps its ``METHODS``).

Each entry of :data:`METHODS` is a :class:`Method`: a name, the function that runs it and what it supports.
:func:`unimarch.sim.simulate.simulate` checks the input, resolves the engine and calls the entry's ``run``;
the scenario schema takes its ``simulation.method`` choices from the same table, so a new method is one
:func:`register_method` call (its module imported lazily inside ``run`` when it needs a heavy package).

* ``"continuous"`` (default, :mod:`.continuous`): adaptive DOP853 with every switch of rule (16) located
  as an event, so the mode is piecewise constant between located switching times.
* ``"rk4"`` (:mod:`.rk4`): classical RK4 at a fixed step; rule (16) at the start of each step.
* ``"sampled"`` (:mod:`.sampled`): the experiment's sampled-data loop, zero-order hold at
  ``control_period``, the plant integrated exactly between samples; with a ``testbed``
  (:mod:`.testbed_loop`) camera, radio link and wheel limits too.
* ``"physics"`` (:mod:`.physics`): that loop against rigid-body robots in MuJoCo (``settings.physics``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .result import SimulationResult
from .settings import SimulationSettings

__all__ = ["Method", "METHODS", "register_method", "method_named"]


@dataclass(frozen=True)
class Method:
    """One simulation method of :data:`METHODS`.

    Parameters
    ----------
    name : str
        The ``simulation.method`` value.
    run : callable
        ``run(controller, path, x0, settings, *, engine, testbed[, wheel_limit]) -> SimulationResult``
        (``wheel_limit``, a :class:`~unimarch.sim.testbed.WheelLimit`, is passed only when given): ``x0`` checked
        ``(n, 4)``, ``settings`` a :class:`~unimarch.sim.settings.SimulationSettings` already checked by
        :func:`unimarch.sim.budget.check_run`, ``engine`` the resolved ``"numpy"`` or ``"numba"``
        (``settings.engine`` is what was asked for), ``testbed`` None unless ``testbed`` below is true.
    engines : tuple of str
        The engines that compute it; ``"auto"`` takes ``"numba"`` when it is listed and installed.
    testbed : bool
        Whether it simulates a :class:`~unimarch.sim.testbed.Testbed`.
    """

    name: str
    run: Callable[..., SimulationResult]
    engines: tuple[str, ...] = ("numpy",)
    testbed: bool = False


#: name -> :class:`Method`; the order is the one messages list them in.
METHODS: dict[str, Method] = {}


def register_method(method: Method) -> Method:
    """Add ``method`` to :data:`METHODS` (a name already there is refused).

    Parameters
    ----------
    method : Method
        The entry.

    Returns
    -------
    Method
        ``method``.
    """
    if method.name in METHODS:
        raise ValueError(f"simulation method {method.name!r} is already registered")
    METHODS[method.name] = method
    return method


def method_named(name: str) -> Method:
    """The entry of :data:`METHODS` called ``name``; raises :class:`InputError` naming the choices."""
    if name not in METHODS:
        raise InputError(f"simulation.method must be one of {', '.join(METHODS)}; got {name!r}")
    return METHODS[name]


def _run_continuous(
    controller, path, x0: np.ndarray, settings: SimulationSettings, *, engine: str, testbed=None, wheel_limit=None
) -> SimulationResult:
    from .continuous import simulate_continuous

    fast_rhs = None
    if engine == "numba":  # scipy's solver with the compiled right-hand side
        from .batch import PATH_CODES, compiled_rhs

        fast_rhs = compiled_rhs(controller, path)
        if fast_rhs is None and settings.engine == "numba":
            raise InputError(
                f"simulation.engine = 'numba' with method 'continuous' needs a path of kind "
                f"{', '.join(PATH_CODES)}; got {path.kind!r} (use engine = 'auto' or 'numpy')"
            )
    s = settings
    return simulate_continuous(
        controller, path, x0, float(s.t_final), s.output_dt, s.rtol, s.atol, s.max_switches, fast_rhs, wheel_limit
    )


def _run_rk4(
    controller, path, x0: np.ndarray, settings: SimulationSettings, *, engine: str, testbed=None, wheel_limit=None
) -> SimulationResult:
    if engine == "numba":
        from .batch import simulate_engine

        return simulate_engine(controller, path, x0, settings)
    from .rk4 import simulate_rk4

    return simulate_rk4(controller, path, x0, float(settings.t_final), settings.dt, settings.output_dt, wheel_limit)


def _run_sampled(
    controller, path, x0: np.ndarray, settings: SimulationSettings, *, engine: str, testbed=None
) -> SimulationResult:
    s = settings
    if testbed is not None:  # always the numpy testbed loop
        from .testbed_loop import simulate_testbed

        return simulate_testbed(
            controller,
            path,
            x0,
            float(s.t_final),
            control_period=s.control_period,
            output_dt=s.output_dt,
            testbed=testbed,
        )
    if engine == "numba":
        from .batch import simulate_engine

        return simulate_engine(controller, path, x0, s)
    from .sampled import simulate_sampled

    return simulate_sampled(controller, path, x0, float(s.t_final), s.control_period, s.output_dt)


def _run_physics(
    controller, path, x0: np.ndarray, settings: SimulationSettings, *, engine: str, testbed=None
) -> SimulationResult:
    """The sampled loop against MuJoCo robots (:mod:`.physics.loop`; MuJoCo imported by the plant only)."""
    from .physics.loop import simulate_physics

    if settings.physics is None:
        raise InputError(
            "simulation.method = 'physics' needs the robots' physical parameters: a [robot] table "
            "(robot.preset = 'ysr-a-assumed', or docs/physics.md), or simulate(..., physics=...)"
        )
    s = settings
    # the loop is the numpy testbed loop (engine is "numpy" for every testbed); its law runs compiled as the
    # engine asked for allows (simulation.engine)
    return simulate_physics(
        controller,
        path,
        x0,
        float(s.t_final),
        control_period=s.control_period,
        output_dt=s.output_dt,
        testbed=testbed,
        physics=s.physics,
        engine=s.engine,
    )


register_method(Method("continuous", _run_continuous, engines=("numpy", "numba")))
register_method(Method("rk4", _run_rk4, engines=("numpy", "numba")))
register_method(Method("sampled", _run_sampled, engines=("numpy", "numba"), testbed=True))
register_method(Method("physics", _run_physics, testbed=True))
