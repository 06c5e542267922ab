"""The numpy closed loop shared by the reference methods: the controller's inputs at a time and state."""

from __future__ import annotations

from ..errors import SimulationError

__all__ = ["control_at", "limited_rhs"]


def control_at(controller, t, state, mode, m, dm, ddm):
    """``controller.control(...)`` with the time added to a divergence error (inputs, realised z'')."""
    try:
        return controller.control(state, mode, m, dm, ddm)
    except SimulationError as exc:
        raise SimulationError(f"at t = {float(t):.6g} s: {exc}") from None


def limited_rhs(state, inputs, wheel_limit, scale=None):
    """The extended model (3) with a wheel limit: ``x' = sigma xi cos(theta)``, ``y' = sigma xi sin(theta)``,
    ``xi' = u``, ``theta' = sigma w`` (:class:`~unimarch.sim.testbed.WheelLimit`); returns ``(rhs, sigma)``.

    Parameters
    ----------
    state : ndarray, shape (..., n, 4)
        ``[x, y, xi, theta]`` per robot.
    inputs : ndarray, shape (..., n, 2)
        The commanded ``[u, w]``.
    wheel_limit : WheelLimit
        Geometry and limit.
    scale : ndarray, shape (..., n), optional
        ``sigma`` to use (the saturated branch of a continuous run); default ``wheel_limit.scale(xi, w)``.

    Returns
    -------
    rhs : ndarray, shape (..., n, 4)
    sigma : ndarray, shape (..., n)
    """
    from ..model.unicycle import THETA, XI, X, Y, extended_rhs

    d = extended_rhs(state, inputs)
    sigma = wheel_limit.scale(state[..., XI], inputs[..., 1]) if scale is None else scale
    for c in (X, Y, THETA):
        d[..., c] *= sigma
    return d, sigma
