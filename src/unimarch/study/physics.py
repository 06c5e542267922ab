"""A physics run beside the kinematic sampled-data run of the same scenario: J, final error, and why not.

The kinematic counterpart is the same scenario with ``simulation.method = "sampled"``: the same law code,
control period, camera, radio link, wheel-speed limit and seed, robots that realise every set-point
exactly. What differs between the two is what the rigid bodies add (inertia, the torque limit, slip,
skid drag, contacts), so the difference in J is theirs.
"""

from __future__ import annotations

import numpy as np

from ..sim.metrics import J_integral, total_error
from ..sim.physics.loop import PhysicsResult, physics_metrics

__all__ = ["physics_comparison", "CONVERGED_ERROR", "kinematic_counterpart"]

#: A physics run converges when its final formation error is below this (m).
CONVERGED_ERROR = 0.01


def kinematic_counterpart(scenario):
    """The same scenario on kinematic robots: ``simulation.method = "sampled"`` (every other field kept).

    Parameters
    ----------
    scenario : Scenario
        A scenario with ``simulation.method = "physics"``.

    Returns
    -------
    Scenario
    """
    return scenario.with_override("simulation.method", "sampled")


def _why_not(result: PhysicsResult, final: float) -> str | None:
    """Why the formation error did not fall below :data:`CONVERGED_ERROR`, from the last tenth of the run."""
    if final < CONVERGED_ERROR:
        return None
    t = result.sample_t
    late = t >= 0.9 * result.t_final
    reasons = []
    limit = result.physics.robot.max_torque * (1 - 1e-6)
    if result.period_torque.size and np.any(result.period_torque[late] >= limit):
        reasons.append("motors at their torque limit in the last tenth of the run")
    if result.period_slip.size and np.any(result.period_slip[late] > 0.005):
        reasons.append("wheels slipping in the last tenth of the run")
    if result.contacts:
        reasons.append("chassis in contact (MuJoCo's contact list)")
    if any(e.t >= 0.9 * result.t_final for e in result.switches):
        reasons.append("robots still switching between the marching law and eta4")
    if not reasons:
        reasons.append(
            "no torque limit, slip or contact near the end: the error is still decaying (a longer "
            "t_final), or the plant's lag against the law's gains"
        )
    return f"final formation error {final:.3g} m >= {CONVERGED_ERROR:g} m: " + "; ".join(reasons)


def physics_comparison(scenario, result: PhysicsResult) -> dict:
    """:func:`~unimarch.sim.physics.loop.physics_metrics` with J beside the kinematic run's, and a verdict.

    Parameters
    ----------
    scenario : Scenario
        The physics scenario that gave ``result``.
    result : PhysicsResult
        Its run.

    Returns
    -------
    dict
        The physics metrics plus ``J_integral``, ``final_formation_error`` (physics), ``kinematic_J_integral``,
        ``kinematic_final_formation_error``, ``J_ratio`` (physics / kinematic), ``converged`` (final error
        below :data:`CONVERGED_ERROR`) and ``why_not_converged`` (None or one line).
    """
    kinematic = kinematic_counterpart(scenario).run()
    out = physics_metrics(result)
    j, j_kin = J_integral(result), J_integral(kinematic)
    final = float(total_error(result)[-1])
    out.update(
        J_integral=j,
        final_formation_error=final,
        kinematic_J_integral=j_kin,
        kinematic_final_formation_error=float(total_error(kinematic)[-1]),
        J_ratio=j / j_kin if j_kin > 0 else None,
        converged=final < CONVERGED_ERROR,
        why_not_converged=_why_not(result, final),
    )
    return out
