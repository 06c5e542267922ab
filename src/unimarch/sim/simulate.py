"""``simulate``: the front door of the closed-loop simulation; it checks the input and dispatches.

Each method is an entry of the one table :data:`unimarch.sim.methods.METHODS` (as SciPy's ``solve_ivp``
keeps its methods): ``"continuous"`` (adaptive DOP853, switches of rule (16) located), ``"rk4"`` and
``"sampled"`` (the experiment's sampled-data loop, with a ``testbed`` its camera, link and wheel limits),
``"physics"`` (that loop against MuJoCo robots, :mod:`.physics`).
How to simulate is one value, :class:`~unimarch.sim.settings.SimulationSettings` (a scenario's
``[simulation]`` table), passed whole; keywords replace single fields of it.

The numpy implementations are the reference; the compiled engine (:mod:`.batch` driving :mod:`.kernels`,
numba) runs ``rk4`` and ``sampled`` and supplies ``continuous`` with a compiled right-hand side.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..errors import InputError
from ..model.avoidance import encounters
from ..model.baselines import BaselineController
from ..model.controller import GroupController
from ..model.paths import ReferencePath
from .budget import check_run
from .methods import METHODS, method_named
from .result import DIVERGENCE_BOUND, SimulationResult
from .settings import DEFAULTS, ENGINES, SimulationSettings, step_count, with_overrides

__all__ = [
    "simulate",
    "METHODS",
    "ENGINES",
    "resolve_engine",
    "check_initial_state",
    "step_rate_chatter",
    "output_spacing",
    "output_grid_note",
]


def check_initial_state(controller: GroupController, x0) -> np.ndarray:
    """``x0`` as a float array ``(n, 4)``; raises :class:`InputError` on a wrong shape or a non-finite entry."""
    x0 = np.array(x0, dtype=float)
    if x0.shape != (controller.n, 4):
        raise InputError(
            f"initial state must have shape ({controller.n}, 4) [x, y, xi, theta] per robot to match the "
            f"formation's {controller.n} robots; got {x0.shape}"
        )
    bad = np.argwhere(~(np.isfinite(x0) & (np.abs(x0) < DIVERGENCE_BOUND)))
    if bad.size:
        k, c = bad[0]
        field = ("x", "y", "xi", "theta")[c]
        raise InputError(
            f"robots[{k + 1}].{field} = {float(x0[k, c])!r} must be finite and below "
            f"{DIVERGENCE_BOUND:g} in magnitude (the bound beyond which a run counts as diverged)"
        )
    return x0


def simulate(
    controller: GroupController,
    path: ReferencePath,
    x0,
    t_final: float | None = None,
    *,
    settings: SimulationSettings = DEFAULTS,
    testbed=None,
    wheel_limit=None,
    **overrides,
) -> SimulationResult:
    """Simulate the closed loop (3) under the controller's law, (7), (8) or (9) with eta4 (15) by rule (16).

    Parameters
    ----------
    controller : GroupController
        Law, formation, gains, commutation (and optional avoidance).
    path : ReferencePath
        The marching path ``m(t)``, e.g. :class:`~unimarch.model.paths.Parabola`.
    x0 : array_like, shape (n, 4)
        Initial ``[x, y, xi, theta]`` per robot (m, m, m/s, rad), array order (the leader is the formation's
        ``leader``, index ``n - 1`` in the paper's chain).
    t_final : float, optional
        Horizon (s, > 0); the run covers ``[0, t_final]``. Default ``settings.t_final``.
    settings : SimulationSettings
        How to simulate (a scenario's ``simulation``); the fields are described here:
    method : {"continuous", "rk4", "sampled", "physics"}
        A name of :data:`unimarch.sim.methods.METHODS`; see the module docstring. ``"physics"``: the
        sampled loop (with ``testbed``, if given) against MuJoCo robots, which needs ``physics``
        (:func:`unimarch.sim.physics.loop.simulate_physics`; a ``PhysicsResult``).
    physics : unimarch.sim.physics.loop.PhysicsSettings
        The rigid-body robot and the physics rate of ``"physics"``.
    output_dt : float
        Spacing of the output grid (s) for ``"continuous"``; for ``"rk4"`` and ``"sampled"`` outputs fall on
        steps (every step, or every sub-step of a control period no longer than ``output_dt``).
    dt : float
        RK4 step (s).
    control_period : float
        Sampling period ``T_s`` of ``"sampled"`` (s).
    rtol : float
        Relative tolerance of the adaptive solver (``"continuous"``).
    atol : float
        Absolute tolerance of the adaptive solver; it also sets how closely a switching event of rule (16)
        is located.
    max_switches : int
        Safety limit on the number of mode switches of ``"continuous"`` (a Zeno-like chattering commutation
        raises).
    engine : {"auto", "numpy", "numba"}
        Who computes ``"rk4"`` and ``"sampled"``: the numpy reference or the compiled kernels
        (same answer to rounding). ``"auto"`` picks numba when it is installed. ``"continuous"`` always
        integrates with scipy; with numba its right-hand side is compiled (analytic paths; others use the
        numpy one). A testbed is always simulated by the numpy testbed loop. A formation graph runs
        compiled with ``"rk4"`` and ``"sampled"``; under ``"continuous"``, and with eta2 around a directed
        cycle, it runs on the numpy reference (``"auto"`` says so in ``notes``; ``"numba"`` raises), as
        does collision avoidance. A numpy-reference run reports its progress through
        :func:`unimarch.sim.progress.run_progress` when a caller listens.
    memory_limit : float
        A run estimated to need more memory (GB) is refused before it starts
        (:mod:`unimarch.sim.budget`, which also refuses steps, periods or output intervals longer than the
        horizon or beyond the stability bound of the method for the gains).
    testbed : unimarch.sim.testbed.Testbed, optional
        Only with ``method="sampled"``: simulate a realistic testbed (camera noise, rate, latency and
        drops; packet loss; velocity-loop lag; wheel limits) with :mod:`unimarch.sim.testbed_loop`, which
        returns a :class:`~unimarch.sim.testbed_loop.TestbedResult`. ``None`` (default): the ideal loop.
    wheel_limit : unimarch.sim.testbed.WheelLimit, optional
        The robots' wheel limit, the same saturation under every method: ``"rk4"`` and ``"continuous"``
        integrate the saturated model (continuous locates every crossing of the limit as an event),
        ``"sampled"`` runs the testbed loop with this limit. The compiled kernels have no saturation:
        ``"auto"`` runs such a run on the numpy reference (a note says so), ``"numba"`` is refused. Not
        together with ``testbed`` (give the limit in its ``limits``).
    **overrides
        Fields of ``settings`` to replace for this run (``method``, ``output_dt``, ``dt``,
        ``control_period``, ``rtol``, ``atol``, ``max_switches``, ``engine``, ``memory_limit``; the
        keywords of the earlier signature).

    Returns
    -------
    SimulationResult
        Trajectories, inputs and modes on the output grid, the exact switching log, the metric samples
        and ``notes`` on settings that were adjusted (e.g. a step that does not divide the horizon). With a
        ``testbed``, a :class:`~unimarch.sim.testbed_loop.TestbedResult` (a subclass). A sampled run whose
        held input turns a robot more than a radian in one period says so in ``warnings``
        (:mod:`unimarch.sim.held_input`).

    Raises
    ------
    InputError
        A wrong ``x0`` shape or a non-finite entry, ``t_final`` not > 0, an unknown method or engine, a
        testbed without ``"sampled"``, settings refused by :mod:`unimarch.sim.budget`.
    SimulationError
        The closed loop diverged, or ``"continuous"`` met more than ``max_switches`` switches (chattering).
    """
    settings = with_overrides(settings, "simulate", t_final, **overrides)
    x0 = check_initial_state(controller, x0)
    t_final = settings.t_final
    if not (isinstance(t_final, (int, float)) and math.isfinite(t_final) and t_final > 0):
        raise InputError(f"simulation.t_final must be a finite number > 0 (seconds); got {t_final!r}")
    settings = dataclasses.replace(settings, t_final=float(t_final))
    method = method_named(settings.method)
    if wheel_limit is not None:
        from .testbed import RobotLimits, Testbed, WheelLimit

        if not isinstance(wheel_limit, WheelLimit):
            raise InputError(f"wheel_limit must be a WheelLimit; got {wheel_limit!r}")
        if testbed is not None:
            raise InputError("give a testbed's wheel limit in its limits, not also as wheel_limit")
        if method.testbed:  # the sampled-data loop's saturation is the testbed's: one model, one code
            testbed = Testbed(robot=wheel_limit.robot, limits=RobotLimits(max_wheel_speed=wheel_limit.max_wheel_speed))
            wheel_limit = None
    if testbed is not None:  # a testbed is always simulated by the numpy testbed loop
        if not method.testbed:
            raise InputError(
                f"a testbed is simulated with simulation.method = "
                f"{' or '.join(repr(m.name) for m in METHODS.values() if m.testbed)} only; "
                f"got {method.name!r}"
            )
        engine = "numpy"
    else:
        engine = resolve_engine(settings.engine, method.name, controller, wheel_limit)
    notes = check_run(controller, settings, compiled=engine == "numba")
    result = method.run(
        controller,
        path,
        x0,
        settings,
        engine=engine,
        testbed=testbed,
        **({"wheel_limit": wheel_limit} if wheel_limit is not None else {}),
    )
    notes += _limit_notes(settings.engine, wheel_limit, controller)
    notes += output_grid_note(result, settings.output_dt, notes)
    if method.name == "rk4" and controller.commutation is not None:
        notes += step_rate_chatter(result, t_final / step_count(t_final, settings.dt), controller.commutation.delta)
    notes += _graph_notes(controller, settings.engine, testbed, method.name) + _baseline_notes(
        controller, settings.engine, testbed
    )
    if controller.avoidance is not None:
        notes += _avoidance_notes(settings.engine, testbed) + encounters(
            result.t, result.states[..., :2], result.modes, controller.avoidance
        )
    warnings = []
    if method.name == "sampled":
        from .held_input import held_rotation_warning

        warnings = [w for w in [held_rotation_warning(result, settings.control_period)] if w]
    if notes or warnings:
        result = dataclasses.replace(
            result, notes=result.notes + tuple(notes), warnings=result.warnings + tuple(warnings)
        )
    return result


def output_spacing(result: SimulationResult) -> float:
    """The spacing of a result's output grid (s): its first interval (the last may be shorter)."""
    return float(result.t[1] - result.t[0]) if result.t.size > 1 else float(result.t_final)


def output_grid_note(result: SimulationResult, output_dt: float, notes=()) -> list[str]:
    """One note when the output grid is not ``output_dt`` (rk4 and sampled outputs fall on their steps or
    sub-steps of a control period), unless an earlier note already says so.

    Parameters
    ----------
    result : SimulationResult
        The run.
    output_dt : float
        The spacing asked for (s).
    notes : sequence of str
        The notes already made.

    Returns
    -------
    list of str
    """
    used = output_spacing(result)
    if result.method == "continuous" or abs(used - output_dt) <= 1e-6 * output_dt:
        return []
    if any("simulation.output_dt" in n for n in notes):
        return []
    where = "steps" if result.method == "rk4" else "sub-steps of the control period"
    return [
        f"outputs every {used:.6g} s, not simulation.output_dt = {output_dt:g} s: {result.method} outputs fall on "
        f"its {where} (scenario.toml records output_dt = {used:.6g})"
    ]


#: Switches of one robot at consecutive steps that make a run "chatter at the step rate".
CHATTER_RUN = 5


def step_rate_chatter(result: SimulationResult, step: float, delta: float) -> list[str]:
    """A note when robots switch rule (16) at (nearly) every step: with one threshold the rule slides there
    and a fixed-step method approximates the sliding motion by chattering at its step.

    Parameters
    ----------
    result : SimulationResult
        A fixed-step run.
    step : float
        Its step (s).
    delta : float
        The commutation threshold (m/s), for the suggested ``delta_exit``.

    Returns
    -------
    list of str
        One note naming the robots, their switch counts and the fix, or nothing.
    """
    from ..model.formation import paper_number
    from .continuous import hysteresis_fix

    who = []
    for k in range(result.n):
        t = np.array([ev.t for ev in result.switches if ev.robot == k])
        fast = int(np.sum(np.diff(t) <= 2.5 * step)) if t.size > 1 else 0
        if fast >= CHATTER_RUN:
            who.append(f"R{paper_number(k)} ({t.size} switches, {fast} within 2 steps of the previous)")
    if not who:
        return []
    return [
        f"rule (16) chatters at the step rate ({step:g} s) for {', '.join(who)}: with one threshold it has "
        "no continuous-time solution there (a sliding motion, docs/readings.md), which this fixed-step run "
        "approximates; for an answer that does not depend on the step set controller.delta_exit > "
        f"controller.delta (hysteresis, e.g. --set controller.delta_exit={hysteresis_fix(delta):g})"
    ]


def _limit_notes(engine: str, wheel_limit, controller) -> list[str]:
    """Say that "auto" did not take the compiled engine because of the wheel limit."""
    import importlib.util

    if (
        engine == "auto"
        and wheel_limit is not None
        and getattr(controller, "avoidance", None) is None
        and controller.formation.is_tree
        and importlib.util.find_spec("numba") is not None
    ):
        return [
            f"the compiled engine has no wheel saturation: this run with a wheel limit of "
            f"{wheel_limit.max_wheel_speed:g} rad/s ran on the numpy reference"
        ]
    return []


def _graph_compiled(controller, method: str) -> bool:
    """Whether the compiled engine can run this formation with ``method``: trees always; graphs with rk4 and
    sampled (:func:`unimarch.sim.batch.compiled_graph`: eta2 without a directed cycle)."""
    if controller.formation.is_tree:
        return True
    from .batch import compiled_graph

    return method != "continuous" and compiled_graph(controller)


def _graph_notes(controller, engine: str, testbed, method: str) -> list[str]:
    """Say that "auto" did not take the compiled engine for this formation graph, and why."""
    import importlib.util

    if (
        engine == "auto"
        and testbed is None
        and not _graph_compiled(controller, method)
        and importlib.util.find_spec("numba") is not None
    ):
        why = (
            "the continuous method's compiled right-hand side runs trees only"
            if method == "continuous"
            else "eta2's accelerations around a directed cycle are solved by the numpy reference only"
        )
        return [
            f"this formation graph ran on the numpy reference ({why}); rk4 and sampled runs of graphs "
            "without that take the compiled engine"
        ]
    return []


def _baseline_notes(controller, engine: str, testbed) -> list[str]:
    """Say that "auto" did not take the compiled engine because the law is a baseline."""
    import importlib.util

    if (
        engine == "auto"
        and testbed is None
        and isinstance(controller, BaselineController)
        and importlib.util.find_spec("numba") is not None
    ):
        return [f"the compiled engine runs eta1-eta3 only: law {controller.law} ran on the numpy reference"]
    return []


def _avoidance_notes(engine: str, testbed) -> list[str]:
    """Say that "auto" did not take the compiled engine because of avoidance."""
    import importlib.util

    if engine == "auto" and testbed is None and importlib.util.find_spec("numba") is not None:
        return ["avoidance: the compiled engine does not support it; this run used the numpy reference"]
    return []


def resolve_engine(engine: str, method: str, controller: GroupController | None = None, wheel_limit=None) -> str:
    """``"numpy"`` or ``"numba"``: the engine that will run ``method`` when ``engine`` is asked for.

    The compiled engine has no collision avoidance and no wheel saturation, and runs a formation graph with
    ``"rk4"`` and ``"sampled"`` unless eta2 runs around a directed cycle: otherwise (avoidance on, a
    ``wheel_limit``, or such a graph) ``"auto"`` runs on numpy and ``"numba"`` is refused.
    """
    import importlib.util

    if engine not in ENGINES:
        raise InputError(f"simulation.engine must be one of {', '.join(ENGINES)}; got {engine!r}")
    entry = method_named(method)
    if engine == "numpy":
        return "numpy"
    if wheel_limit is not None:
        if engine == "numba":
            raise InputError(
                "simulation.engine = 'numba' has no wheel saturation (robot.max_wheel_speed, or a "
                "robot preset's limit); set simulation.engine = 'auto' or 'numpy'"
            )
        return "numpy"
    if isinstance(controller, BaselineController):  # no kernels for the baselines: numpy only
        if engine == "numba":
            raise InputError(
                f"simulation.engine = 'numba' runs eta1-eta3 only; law {controller.law} runs on "
                "numpy: set simulation.engine = 'auto' or 'numpy'"
            )
        return "numpy"
    if controller is not None and controller.avoidance is not None:
        if engine == "numba":
            raise InputError(
                "simulation.engine = 'numba' does not support collision avoidance ([avoidance] "
                "enabled = true); set simulation.engine = 'auto' or 'numpy'"
            )
        return "numpy"
    if controller is not None and not _graph_compiled(controller, method):
        if engine == "numba":
            raise InputError(
                "simulation.engine = 'numba' runs formation graphs with method 'rk4' or 'sampled', and "
                "eta2 only without a directed cycle; set simulation.engine = 'auto' or 'numpy'"
            )
        return "numpy"
    if "numba" not in entry.engines:
        if engine == "numba":
            raise InputError(
                f"simulation.engine = 'numba' does not run method {method!r}; set simulation.engine = 'auto' or 'numpy'"
            )
        return "numpy"
    has_numba = importlib.util.find_spec("numba") is not None
    if engine == "auto":
        return "numba" if has_numba else "numpy"
    if not has_numba:
        raise InputError(
            "simulation.engine = 'numba' needs numba: pip install 'unimarch[fast]', or set simulation.engine = 'numpy'"
        )
    return "numba"
