"""One run of a scenario at study level: the simulation and its metrics, what every command reports.

:func:`run_scenario` is the one answer to "what is a run?": ``unimarch run``, ``reproduce`` and ``sweep`` take it,
and so can a Python user. :func:`run_metrics` is the only place that adds a testbed's comparison with the
ideal run (the ``testbed`` entry of :func:`unimarch.sim.testbed_loop.testbed_metrics`) and replaces the
peak wheel speeds by the realised ones. :func:`live_run` scores a recorded live run (the result and
statistics :func:`unimarch.live.score.read_run` read from its bag) with the same metrics, beside the
sampled-data simulation of the same scenario (:func:`simulated_counterpart`, itself a :func:`run_scenario`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..config.scenario import Scenario
from ..sim.metrics import compute_metrics
from ..sim.result import SimulationResult

__all__ = ["Run", "run_scenario", "run_metrics", "live_run", "simulated_counterpart"]


@dataclass(frozen=True, eq=False)
class Run:
    """A simulated scenario: what was run, what came out and its metrics.

    Parameters
    ----------
    scenario : Scenario
        The scenario (its initial state and testbed seed as given to :func:`run_scenario`).
    result : SimulationResult
        The simulation (a :class:`~unimarch.sim.testbed_loop.TestbedResult` with a testbed).
    metrics : dict
        :func:`run_metrics` of the result.
    """

    scenario: Scenario
    result: SimulationResult
    metrics: dict


def run_metrics(scenario: Scenario, result: SimulationResult, *, compare: bool = True) -> dict:
    """The metrics of a run of ``scenario``: :func:`~unimarch.sim.metrics.compute_metrics` with the robot's
    geometry and, for a testbed, its comparison with the ideal run.

    Parameters
    ----------
    scenario : Scenario
        The scenario that gave ``result`` (its robot, testbed and :meth:`~Scenario.ideal`).
    result : SimulationResult
        The run.
    compare : bool
        With ``simulation.method = "physics"``: simulate the kinematic counterpart and add ``physics``
        (:func:`unimarch.study.physics.physics_comparison`). Else with a testbed: simulate the ideal run
        (:meth:`Scenario.ideal`) and add ``testbed``
        (:func:`unimarch.sim.testbed_loop.testbed_metrics`); the peak wheel speeds become the realised ones
        (``compute_metrics`` pairs the realised speed with the commanded turn rate). False: the metrics
        of the run alone (a sweep, whose columns use none of it, saves the ideal run).

    Returns
    -------
    dict
        JSON-ready metrics (see :data:`unimarch.sim.metrics.METRIC_DESCRIPTIONS`).
    """
    metrics = compute_metrics(result, scenario.robot)
    if compare and scenario.physics is not None:  # what only physics shows, beside the kinematic run
        from .physics import physics_comparison

        metrics["physics"] = physics_comparison(scenario, result)
    elif compare and scenario.testbed is not None:
        from ..sim.testbed_loop import testbed_metrics

        metrics["testbed"] = testbed_metrics(result, scenario.ideal().run())
        for side in ("right", "left"):
            if f"peak_wheel_speed_{side}" in metrics["testbed"]:
                metrics[f"peak_wheel_speed_{side}"] = metrics["testbed"][f"peak_wheel_speed_{side}"]
    return metrics


def run_scenario(
    scenario: Scenario, *, initial_state=None, testbed_seed: int | None = None, compare: bool = True
) -> Run:
    """Simulate ``scenario`` with its ``[simulation]`` settings and compute its metrics (:func:`run_metrics`).

    Parameters
    ----------
    scenario : Scenario
        What to run.
    initial_state : array_like, shape (n, 4), optional
        Instead of the scenario's ``[[robots]]`` (a sweep's perturbed start).
    testbed_seed : int, optional
        Instead of the testbed's seed (``simulation.seed``): the noise and losses of this run.
    compare : bool
        See :func:`run_metrics`.

    Returns
    -------
    Run
        The scenario, the result and the metrics.

    Raises
    ------
    InputError
        Settings refused before the run (:meth:`Scenario.check`).
    SimulationError
        The closed loop diverged or chattered.
    """
    if initial_state is None and testbed_seed is None:
        result = scenario.run()
    else:
        from ..sim.simulate import simulate

        testbed = scenario.testbed
        if testbed is not None and testbed_seed is not None:
            testbed = dataclasses.replace(testbed, seed=int(testbed_seed))
        x0 = scenario.initial_state if initial_state is None else np.asarray(initial_state, dtype=float)
        result = simulate(
            scenario.controller,
            scenario.path,
            x0,
            settings=scenario.simulation,
            testbed=testbed,
            wheel_limit=scenario.wheel_limit,
        )
    return Run(scenario, result, run_metrics(scenario, result, compare=compare))


def simulated_counterpart(scenario: Scenario, t_final: float) -> Scenario:
    """The sampled-data simulation of a live run of ``scenario`` (testbed included) over ``t_final``, on the
    control grid, with the numpy engine (no compilation); on the physics plant when the scenario's robots
    are MuJoCo bodies (``simulation.method = "physics"``, what ``--plant physics`` emulates), else on
    unicycles."""
    period = scenario.simulation.control_period
    method = "physics" if scenario.simulation.method == "physics" else "sampled"
    return scenario.with_overrides(
        [
            ("simulation.method", method),
            ("simulation.engine", "numpy"),
            ("simulation.t_final", t_final),
            ("simulation.output_dt", period),
        ]
    )


def live_run(scenario: Scenario, result: SimulationResult, live_stats: dict, *, simulate: bool = True) -> Run:
    """A recorded live run scored as a run: :func:`run_metrics`, its ``live_*`` statistics and, with
    ``simulate``, the J and final error of :func:`simulated_counterpart` (``live_J_ratio``).

    Parameters
    ----------
    scenario : Scenario
        The scenario that ran.
    result : SimulationResult
        The recording on the control grid (:func:`unimarch.live.score.read_run`).
    live_stats : dict
        Its ``live_*`` statistics (:data:`unimarch.live.score.LIVE_METRIC_DESCRIPTIONS`).
    simulate : bool
        Also run the sampled-data simulation of the scenario and report its J beside the live one.

    Returns
    -------
    Run
        The scenario, the recording and its metrics. The recording has no testbed's own records (the
        set-points, the saturated periods), so its metrics are those of the run alone (``compare=False``);
        the simulated counterpart is what it is compared with.
    """
    metrics = run_metrics(scenario, result, compare=False)
    metrics.update(live_stats)
    if simulate:
        sim = run_scenario(simulated_counterpart(scenario, float(result.t[-1])), compare=False).metrics
        j_sim = sim["J_integral"]
        metrics["live_J_integral_simulated"] = j_sim
        metrics["live_J_ratio"] = metrics["J_integral"] / j_sim if j_sim > 0 else None
        metrics["live_final_formation_error_simulated"] = sim["final_formation_error"]
    return Run(scenario, result, metrics)
