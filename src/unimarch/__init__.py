"""unimarch: formation tracking (marching control) of unicycle robots.

Implements Hernandez-Martinez et al., "Formation Tracking with Orientation Convergence for Groups of
Unicycles", IJARS 2013: the dynamic extension (3), the marching laws eta1-eta3 (7)-(9), the orientation
law eta4 (15) with the commutation rule (16)-(17), their simulation and the performance index J.

The public API is importable from here::

    from unimarch import load_preset, simulate, compute_metrics

    scenario = load_preset("paper-4.1").with_override("controller.law", "eta2")
    result = scenario.run()
    print(compute_metrics(result)["J_integral"])

Names are imported on first use (numpy-only modules; scipy, matplotlib and numba load only when a run
needs them), so ``import unimarch`` stays cheap.
"""

from __future__ import annotations

import importlib

from .errors import InputError, ScenarioError, SimulationError, UnimarchError

__version__ = "0.2.0"

#: public name -> the module that defines it
_EXPORTS = {
    # the model: eqs. (1)-(17)
    "DifferentialDrive": "model.unicycle",
    "wheel_speeds": "model.unicycle",
    "extended_rhs": "model.unicycle",
    "zoh_propagate": "model.unicycle",
    "Parabola": "model.paths",
    "Circle": "model.paths",
    "StraightLine": "model.paths",
    "Lemniscate": "model.paths",
    "Waypoints": "model.paths",
    "ExpressionPath": "model.paths",
    "path_from_spec": "model.paths",
    "Formation": "model.formation",
    "Law": "model.laws",
    "Gains": "model.laws",
    "Mode": "model.switching",
    "Commutation": "model.switching",
    "GroupController": "model.controller",
    "RobotAgent": "model.agent",
    "Avoidance": "model.avoidance",
    # the baselines: front point ([7]) and Kanayama tracking
    "BaselineController": "model.baselines",
    "FrontPointGains": "model.frontpoint",
    "TrackingGains": "model.tracking",
    # simulation and metrics
    "simulate": "sim.simulate",
    "SimulationSettings": "sim.settings",
    "SimulationResult": "sim.result",
    "MetricSamples": "sim.result",
    "SwitchEvent": "sim.result",
    "compute_metrics": "sim.metrics",
    "J_integral": "sim.metrics",
    "J_normalized": "sim.metrics",
    "Testbed": "sim.testbed",
    # Theorem 1 as a tool
    "derive_error_dynamics": "theory.error_dynamics",
    "stability": "theory.error_dynamics",
    "derive_frontpoint_dynamics": "theory.frontpoint_dynamics",
    # scenarios
    "Scenario": "config.scenario",
    "load_scenario": "config.scenario",
    "load_preset": "config.presets",
    "list_presets": "config.presets",
    # results on disk
    "load_result": "study.output",
    "ComparePlan": "study.compare",
    "run_compare": "study.compare",
}

__all__ = ["UnimarchError", "InputError", "ScenarioError", "SimulationError", "__version__", *_EXPORTS]


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'unimarch' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
