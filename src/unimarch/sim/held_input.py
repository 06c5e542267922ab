"""How far a held input turns a robot in one control period: where the sampled loop stops approximating
the continuous design.

Under the zero-order hold a robot turns by ``w T`` between two samples. Near the commutation threshold
``w ~ 1/xi`` is large (eq. 4): on preset paper-4.3 (T = 20 ms) the peak |w| of 572 rad/s turns a robot
11 rad in one period, and J is 31 % above the rk4 run's (``unimarch reproduce`` tabulates J against the
period). Beyond about a radian per period the sampled run is a different closed loop, so it is said.
"""

from __future__ import annotations

import numpy as np

from ..model.formation import paper_number

__all__ = ["HELD_ROTATION_LIMIT", "peak_held_rotation", "held_rotation_warning"]

#: Commanded rotation per control period (rad) beyond which a sampled run warns.
HELD_ROTATION_LIMIT = 1.0


def peak_held_rotation(result, control_period: float) -> tuple[float, int, float]:
    """The largest commanded rotation per control period ``|w| T`` of a sampled run.

    Parameters
    ----------
    result : SimulationResult
        A sampled-data run (its metric samples hold every period's held input; without them, the outputs;
        a testbed run's realised ``w``, after the wheel limits).
    control_period : float
        ``T`` (s).

    Returns
    -------
    rotation : float
        ``max |w| T`` (rad) over robots and samples (0 for an empty run, nan where ``w`` is nan).
    robot : int
        Array index of the robot that reaches it.
    t : float
        When (s).
    """
    s = result.samples
    t, w = (s.t, s.w) if s is not None else (result.t, result.inputs[..., 1])
    realised = getattr(result, "realised", None)  # a testbed run: what the robot does after its wheel limits
    if realised is not None:
        t, w = result.t, realised[..., 1]
    if w.size == 0:
        return 0.0, 0, 0.0
    flat = int(np.nanargmax(np.abs(w))) if np.any(np.isfinite(w)) else 0
    k, robot = divmod(flat, w.shape[1])
    return float(abs(w[k, robot]) * control_period), int(robot), float(t[k])


def held_rotation_warning(result, control_period: float, limit: float = HELD_ROTATION_LIMIT) -> str | None:
    """One line when a held input turns a robot more than ``limit`` rad in one control period, else None.

    Parameters
    ----------
    result : SimulationResult
        A sampled-data run.
    control_period : float
        Its control period (s).
    limit : float
        The rotation (rad) beyond which it warns.

    Returns
    -------
    str or None
        Names the robot, the time, ``|w| T`` and ``|w|``, and what to do.
    """
    rotation, robot, t = peak_held_rotation(result, control_period)
    if not rotation > limit:
        return None
    return (
        f"R{paper_number(robot)}'s held input turns it {rotation:.3g} rad in one control period at "
        f"t = {t:.4g} s (|w| = {rotation / control_period:.4g} rad/s held {control_period * 1e3:g} ms; more than "
        f"{limit:g} rad per period): the sampled loop is far from the continuous design and J can differ a lot "
        "from an rk4 run's (unimarch reproduce tabulates J against the period); use a smaller "
        "simulation.control_period, or lower the peak |w| with wheel limits (robot.max_wheel_speed) or "
        "hysteresis (controller.delta_exit > delta) and compare J with simulation.method = 'rk4'"
    )
