"""``simulate``: the front door of the closed-loop simulation; it checks the input and dispatches.

Each method lives in its own module:

* ``"continuous"`` (default, :mod:`.continuous`): adaptive DOP853 with every switch of rule (16) located
  as an event, so the mode is piecewise constant between located switching times.
* ``"rk4"`` (:mod:`.rk4`): classical RK4 at a fixed step; rule (16) at the start of each step.
* ``"sampled"`` (:mod:`.sampled`): the experiment's sampled-data loop, zero-order hold at
  ``control_period``, the plant integrated exactly between samples; with a ``testbed``
  (:mod:`.testbed_loop`) camera, radio link and wheel limits too.

The numpy implementations are the reference; the compiled engine (:mod:`.batch` driving :mod:`.kernels`,
numba) runs ``rk4`` and ``sampled`` and supplies ``continuous`` with a compiled right-hand side.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..errors import InputError
from ..model.avoidance import encounters
from ..model.controller import GroupController
from ..model.paths import ReferencePath
from .budget import check_run
from .continuous import simulate_continuous
from .result import DIVERGENCE_BOUND, SimulationResult
from .rk4 import simulate_rk4
from .sampled import simulate_sampled
from .settings import DEFAULTS, ENGINES, METHODS, step_count

__all__ = ["simulate", "METHODS", "ENGINES", "resolve_engine", "check_initial_state", "step_rate_chatter",
           "output_spacing", "output_grid_note"]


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
        raise InputError(f"robots[{k + 1}].{field} = {float(x0[k, c])!r} must be finite and below "
                         f"{DIVERGENCE_BOUND:g} in magnitude (the bound beyond which a run counts as diverged)")
    return x0


def simulate(controller: GroupController, path: ReferencePath, x0, t_final: float, *,
             method: str = DEFAULTS.method, output_dt: float = DEFAULTS.output_dt, dt: float = DEFAULTS.dt,
             control_period: float = DEFAULTS.control_period, rtol: float = DEFAULTS.rtol,
             atol: float = DEFAULTS.atol, max_switches: int = 100_000, testbed=None,
             engine: str = DEFAULTS.engine, memory_limit: float = DEFAULTS.memory_limit,
             wheel_limit=None) -> SimulationResult:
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
    t_final : float
        Horizon (s, > 0); the run covers ``[0, t_final]``.
    method : {"continuous", "rk4", "sampled"}
        See the module docstring.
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
    testbed : unimarch.sim.testbed.Testbed, optional
        Only with ``method="sampled"``: simulate a realistic testbed (camera noise, rate, latency and
        drops; packet loss; velocity-loop lag; wheel limits) with :mod:`unimarch.sim.testbed_loop`, which
        returns a :class:`~unimarch.sim.testbed_loop.TestbedResult`. ``None`` (default): the ideal loop.
    engine : {"auto", "numpy", "numba"}
        Who computes ``"rk4"`` and ``"sampled"``: the numpy reference or the compiled kernels
        (same answer to rounding). ``"auto"`` picks numba when it is installed. ``"continuous"`` always
        integrates with scipy; with numba its right-hand side is compiled (analytic paths; others use the
        numpy one). A testbed is always simulated by the numpy testbed loop. A formation that is not a
        tree runs on the numpy reference (``"auto"`` says so in ``notes``; ``"numba"`` raises).
    wheel_limit : unimarch.sim.testbed.WheelLimit, optional
        The robots' wheel limit, the same saturation under every method: ``"rk4"`` and ``"continuous"``
        integrate the saturated model (continuous locates every crossing of the limit as an event),
        ``"sampled"`` runs the testbed loop with this limit (the testbed's own result and metrics). The
        compiled kernels have no saturation: ``"auto"`` runs such a run on the numpy reference (a note says
        so), ``"numba"`` is refused. Not together with ``testbed`` (give the limit in its ``limits``).
    memory_limit : float
        A run estimated to need more memory (GB) is refused before it starts
        (:mod:`unimarch.sim.budget`, which also refuses steps, periods or output intervals longer than the
        horizon or beyond the stability bound of the method for the gains).

    Returns
    -------
    SimulationResult
        Trajectories, inputs and modes on the output grid, the exact switching log, the metric samples
        and ``notes`` on settings that were adjusted (e.g. a step that does not divide the horizon). With a
        ``testbed``, a :class:`~unimarch.sim.testbed_loop.TestbedResult` (a subclass).

    Raises
    ------
    InputError
        A wrong ``x0`` shape or a non-finite entry, ``t_final`` not > 0, an unknown method or engine, a
        testbed without ``"sampled"``, settings refused by :mod:`unimarch.sim.budget`.
    SimulationError
        The closed loop diverged, or ``"continuous"`` met more than ``max_switches`` switches (chattering).
    """
    x0 = check_initial_state(controller, x0)
    if not (isinstance(t_final, (int, float)) and math.isfinite(t_final) and t_final > 0):
        raise InputError(f"simulation.t_final must be a finite number > 0 (seconds); got {t_final!r}")
    if method not in METHODS:
        raise InputError(f"simulation.method must be one of {', '.join(METHODS)}; got {method!r}")
    notes = check_run(controller, float(t_final), method=method, dt=dt, output_dt=output_dt,
                      control_period=control_period, memory_limit=memory_limit)
    if wheel_limit is not None:
        from .testbed import RobotLimits, Testbed, WheelLimit

        if not isinstance(wheel_limit, WheelLimit):
            raise InputError(f"wheel_limit must be a WheelLimit; got {wheel_limit!r}")
        if testbed is not None:
            raise InputError("give a testbed's wheel limit in its limits, not also as wheel_limit")
        if method == "sampled":   # the sampled-data loop's saturation is the testbed's: one model, one code
            testbed = Testbed(robot=wheel_limit.robot,
                              limits=RobotLimits(max_wheel_speed=wheel_limit.max_wheel_speed))
            wheel_limit = None
    result = _dispatch(controller, path, x0, float(t_final), method=method, output_dt=output_dt, dt=dt,
                       control_period=control_period, rtol=rtol, atol=atol, max_switches=max_switches,
                       testbed=testbed, engine=engine, wheel_limit=wheel_limit)
    notes += _limit_notes(engine, wheel_limit, controller)
    notes += output_grid_note(result, output_dt, notes)
    if method == "rk4":
        notes += step_rate_chatter(result, float(t_final) / step_count(float(t_final), dt),
                                   controller.commutation.delta)
    notes += _graph_notes(controller, engine, testbed)
    if controller.avoidance is not None:
        notes += _avoidance_notes(engine, testbed) + encounters(
            result.t, result.states[..., :2], result.modes, controller.avoidance)
    return dataclasses.replace(result, notes=tuple(notes)) if notes else result


def _dispatch(controller, path, x0, t_final, *, method, output_dt, dt, control_period, rtol, atol,
              max_switches, testbed, engine, wheel_limit=None) -> SimulationResult:
    if testbed is not None:
        if method != "sampled":
            raise InputError(f"a testbed is simulated with simulation.method = 'sampled' only; "
                             f"got {method!r}")
        from .testbed_loop import simulate_testbed

        return simulate_testbed(controller, path, x0, float(t_final), control_period=control_period,
                                output_dt=output_dt, testbed=testbed)
    chosen = resolve_engine(engine, method, controller, wheel_limit)
    if chosen == "numba" and method != "continuous":
        from .batch import simulate_engine

        return simulate_engine(controller, path, x0, float(t_final), method=method, dt=dt,
                               output_dt=output_dt, control_period=control_period)
    fast_rhs = None
    if chosen == "numba":  # continuous: scipy's solver with the compiled right-hand side
        from .batch import PATH_CODES, compiled_rhs

        fast_rhs = compiled_rhs(controller, path)
        if fast_rhs is None and engine == "numba":
            raise InputError(f"simulation.engine = 'numba' with method 'continuous' needs a path of kind "
                             f"{', '.join(PATH_CODES)}; got {path.kind!r} (use engine = 'auto' or 'numpy')")
    if method == "continuous":
        return simulate_continuous(controller, path, x0, float(t_final), output_dt, rtol, atol, max_switches,
                                    fast_rhs, wheel_limit)
    if method == "rk4":
        return simulate_rk4(controller, path, x0, float(t_final), dt, output_dt, wheel_limit)
    if method == "sampled":
        return simulate_sampled(controller, path, x0, float(t_final), control_period, output_dt)
    raise InputError(f"simulation.method must be one of {', '.join(METHODS)}; got {method!r}")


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
    return [f"outputs every {used:.6g} s, not simulation.output_dt = {output_dt:g} s: {result.method} outputs fall on "
            f"its {where} (scenario.toml records output_dt = {used:.6g})"]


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
    return [f"rule (16) chatters at the step rate ({step:g} s) for {', '.join(who)}: with one threshold it has "
            "no continuous-time solution there (a sliding motion, docs/readings.md), which this fixed-step run "
            "approximates; for an answer that does not depend on the step set controller.delta_exit > "
            f"controller.delta (hysteresis, e.g. --set controller.delta_exit={hysteresis_fix(delta):g})"]


def _limit_notes(engine: str, wheel_limit, controller) -> list[str]:
    """Say that "auto" did not take the compiled engine because of the wheel limit."""
    import importlib.util

    if (engine == "auto" and wheel_limit is not None and controller.avoidance is None
            and controller.formation.is_tree and importlib.util.find_spec("numba") is not None):
        return [f"the compiled engine has no wheel saturation: this run with a wheel limit of "
                f"{wheel_limit.max_wheel_speed:g} rad/s ran on the numpy reference"]
    return []


def _graph_notes(controller, engine: str, testbed) -> list[str]:
    """Say that "auto" did not take the compiled engine because the formation is not a tree."""
    import importlib.util

    if (engine == "auto" and testbed is None and not controller.formation.is_tree
            and importlib.util.find_spec("numba") is not None):
        return ["the compiled engine runs tree formations only: this graph formation ran on the numpy reference"]
    return []


def _avoidance_notes(engine: str, testbed) -> list[str]:
    """Say that "auto" did not take the compiled engine because of avoidance."""
    import importlib.util

    if engine == "auto" and testbed is None and importlib.util.find_spec("numba") is not None:
        return ["avoidance: the compiled engine does not support it; this run used the numpy reference"]
    return []


def resolve_engine(engine: str, method: str, controller: GroupController | None = None,
                   wheel_limit=None) -> str:
    """``"numpy"`` or ``"numba"``: the engine that will run ``method`` when ``engine`` is asked for.

    The compiled engine has no collision avoidance, no wheel saturation and runs trees only: with avoidance
    on (``controller.avoidance``), a ``wheel_limit`` or a formation that is not a tree, ``"auto"`` runs on
    numpy and ``"numba"`` is refused.
    """
    import importlib.util

    if engine not in ENGINES:
        raise InputError(f"simulation.engine must be one of {', '.join(ENGINES)}; got {engine!r}")
    if method not in METHODS:
        raise InputError(f"simulation.method must be one of {', '.join(METHODS)}; got {method!r}")
    if engine == "numpy":
        return "numpy"
    if wheel_limit is not None:
        if engine == "numba":
            raise InputError("simulation.engine = 'numba' has no wheel saturation (robot.max_wheel_speed, or a "
                             "robot preset's limit); set simulation.engine = 'auto' or 'numpy'")
        return "numpy"
    if controller is not None and controller.avoidance is not None:
        if engine == "numba":
            raise InputError("simulation.engine = 'numba' does not support collision avoidance ([avoidance] "
                             "enabled = true); set simulation.engine = 'auto' or 'numpy'")
        return "numpy"
    if controller is not None and not controller.formation.is_tree:   # the kernels take one parent per robot
        if engine == "numba":
            raise InputError("simulation.engine = 'numba' runs tree formations only (one neighbour per follower); "
                             "this formation has robots with several neighbours: set simulation.engine = 'auto' "
                             "or 'numpy'")
        return "numpy"
    has_numba = importlib.util.find_spec("numba") is not None
    if engine == "auto":
        return "numba" if has_numba else "numpy"
    if not has_numba:
        raise InputError("simulation.engine = 'numba' needs numba: pip install 'unimarch[fast]', "
                         "or set simulation.engine = 'numpy'")
    return "numba"


