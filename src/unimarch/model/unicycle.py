"""Unicycle kinematics (eq. 1), the dynamic extension (eq. 3), the decoupling matrix (eq. 4), wheel speeds.

Array convention, used throughout the package: robots first, coordinates last. A group state is
``(..., n, 4)`` with columns ``[x, y, xi, theta]`` (index constants :data:`X`, :data:`Y`, :data:`XI`,
:data:`THETA`); an input is ``(..., n, 2)`` with columns ``[u, w]`` (:data:`U`, :data:`W`). Leading axes
are batch axes (time samples, independent runs) and broadcast.

Units: metres, seconds, radians; ``xi`` (= v) in m/s, ``u`` in m/s^2, ``w`` in rad/s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError

__all__ = [
    "X",
    "Y",
    "XI",
    "THETA",
    "U",
    "W",
    "unicycle_rhs",
    "extended_rhs",
    "output_position",
    "output_velocity",
    "decoupling_matrix",
    "decoupling_inverse",
    "apply_decoupling",
    "apply_decoupling_inverse",
    "DifferentialDrive",
    "wheel_speeds",
    "body_velocities",
    "zoh_propagate",
    "ZOH_QUADRATURE_NODES",
    "ZOH_QUADRATURE_WEIGHTS",
]

X, Y, XI, THETA = 0, 1, 2, 3
U, W = 0, 1

#: Gauss-Legendre rule of :func:`zoh_propagate` for short arcs (8 points, exact to rounding there).
ZOH_QUADRATURE_NODES, ZOH_QUADRATURE_WEIGHTS = np.polynomial.legendre.leggauss(8)


def unicycle_rhs(pose: np.ndarray, v: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Eq. (1): ``d/dt [x, y, theta] = [v cos theta, v sin theta, w]`` for poses ``(..., n, 3)``."""
    pose = np.asarray(pose, dtype=float)
    theta = pose[..., 2]
    return np.stack([v * np.cos(theta), v * np.sin(theta), np.broadcast_to(w, theta.shape)], axis=-1)


def extended_rhs(state: np.ndarray, inputs: np.ndarray) -> np.ndarray:
    """Eq. (3), the dynamic extension of (1): ``d/dt [x, y, xi, theta] = [xi cos theta, xi sin theta, u, w]``.

    Parameters
    ----------
    state : array_like, shape (..., n, 4)
        ``[x, y, xi, theta]`` per robot: position (m), longitudinal speed ``xi = v`` (m/s), heading (rad).
    inputs : array_like, shape (..., n, 2)
        ``[u, w]`` per robot: longitudinal acceleration (m/s^2) and angular velocity (rad/s).

    Returns
    -------
    ndarray, shape (..., n, 4)
        The time derivative of ``state``.
    """
    state = np.asarray(state, dtype=float)
    inputs = np.asarray(inputs, dtype=float)
    xi, theta = state[..., XI], state[..., THETA]
    return np.stack([xi * np.cos(theta), xi * np.sin(theta), inputs[..., U], inputs[..., W]], axis=-1)


def output_position(state: np.ndarray) -> np.ndarray:
    """The controlled output ``z = [x, y]`` (midpoint of the wheel axis), ``(..., n, 2)``."""
    return np.asarray(state, dtype=float)[..., :2]


def output_velocity(state: np.ndarray) -> np.ndarray:
    """``z_dot = xi [cos theta, sin theta]``, ``(..., n, 2)``."""
    state = np.asarray(state, dtype=float)
    xi, theta = state[..., XI], state[..., THETA]
    return np.stack([xi * np.cos(theta), xi * np.sin(theta)], axis=-1)


def decoupling_matrix(theta: np.ndarray, xi: np.ndarray) -> np.ndarray:
    """Eq. (4): ``A(theta, xi) = [[cos, -xi sin], [sin, xi cos]]``, shape ``(..., 2, 2)``; det A = xi."""
    theta, xi = np.broadcast_arrays(np.asarray(theta, float), np.asarray(xi, float))
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([np.stack([c, -xi * s], -1), np.stack([s, xi * c], -1)], -2)


def decoupling_inverse(theta: np.ndarray, xi: np.ndarray) -> np.ndarray:
    """``A^{-1} = [[cos, sin], [-sin/xi, cos/xi]]``; raises :class:`InputError` where ``xi == 0``."""
    theta, xi = np.broadcast_arrays(np.asarray(theta, float), np.asarray(xi, float))
    if np.any(xi == 0.0):
        raise InputError("xi must be non-zero to invert the decoupling matrix (det A = xi); got xi = 0")
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([np.stack([c, s], -1), np.stack([-s / xi, c / xi], -1)], -2)


def apply_decoupling(state: np.ndarray, inputs: np.ndarray) -> np.ndarray:
    """Output acceleration ``z_ddot = A(theta, xi) [u, w]`` (eq. 4), ``(..., n, 2)``."""
    state = np.asarray(state, dtype=float)
    inputs = np.asarray(inputs, dtype=float)
    xi, theta = state[..., XI], state[..., THETA]
    c, s = np.cos(theta), np.sin(theta)
    u, w = inputs[..., U], inputs[..., W]
    return np.stack([c * u - xi * s * w, s * u + xi * c * w], axis=-1)


def apply_decoupling_inverse(state: np.ndarray, accel: np.ndarray) -> np.ndarray:
    """Input ``[u, w] = A^{-1}(theta, xi) a`` that realises output acceleration ``a`` (needs xi != 0).

    Where ``xi == 0`` the result is ``nan`` (no input realises an arbitrary acceleration at rest);
    callers select another law there (eq. 16) rather than divide by zero.
    """
    state = np.asarray(state, dtype=float)
    accel = np.asarray(accel, dtype=float)
    xi, theta = state[..., XI], state[..., THETA]
    c, s = np.cos(theta), np.sin(theta)
    ax, ay = accel[..., 0], accel[..., 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        w = np.where(xi != 0.0, (c * ay - s * ax) / np.where(xi != 0.0, xi, 1.0), np.nan)
    return np.stack([c * ax + s * ay, w], axis=-1)


@dataclass(frozen=True, kw_only=True)
class DifferentialDrive:
    """Geometry of a differential-drive robot.

    Parameters
    ----------
    wheel_radius : float
        Wheel radius r in metres (> 0).
    axle_length : float
        Distance L between the two wheel contact points in metres (> 0).
    radius : float, optional
        Radius of the disc that holds the robot's body (m): two robots closer than ``2 radius`` (centre to
        centre, the output point z being the wheel axis' midpoint) touch. None: unknown.

    Raises
    ------
    InputError
        A dimension that is not a finite number > 0.
    """

    wheel_radius: float
    axle_length: float
    radius: float | None = None

    def __post_init__(self) -> None:
        for name in ("wheel_radius", "axle_length", "radius"):
            value = getattr(self, name)
            if name == "radius" and value is None:
                continue
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
                raise InputError(f"robot.{name} must be a finite number > 0 (metres); got {value!r}")


def wheel_speeds(v: np.ndarray, w: np.ndarray, robot: DifferentialDrive) -> tuple[np.ndarray, np.ndarray]:
    """Right and left wheel angular speeds of the unicycle (1)'s inputs ``v, w``.

    Parameters
    ----------
    v : array_like
        Longitudinal speed (m/s); in the extended model (3) this is ``xi``.
    w : array_like
        Angular velocity (rad/s), broadcast against ``v``.
    robot : DifferentialDrive
        Wheel radius ``r`` and axle length ``L``.

    Returns
    -------
    omega_right, omega_left : ndarray
        ``(v + w L/2) / r`` and ``(v - w L/2) / r`` (rad/s), of the broadcast shape of ``v`` and ``w``.

    See Also
    --------
    body_velocities : the inverse map.
    """
    v = np.asarray(v, dtype=float)
    w = np.asarray(w, dtype=float)
    half = 0.5 * robot.axle_length
    return (v + w * half) / robot.wheel_radius, (v - w * half) / robot.wheel_radius


def body_velocities(
    omega_right: np.ndarray, omega_left: np.ndarray, robot: DifferentialDrive
) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`wheel_speeds`: ``v = r (wR + wL) / 2``, ``w = r (wR - wL) / L``."""
    r = robot.wheel_radius
    wr = np.asarray(omega_right, dtype=float)
    wl = np.asarray(omega_left, dtype=float)
    return 0.5 * r * (wr + wl), r * (wr - wl) / robot.axle_length


def zoh_propagate(state: np.ndarray, inputs: np.ndarray, tau) -> np.ndarray:
    """Exact solution of (3) after time ``tau`` under inputs ``[u, w]`` held constant (zero-order hold).

    ``xi`` and ``theta`` are linear in time; ``x + i y`` is the integral of ``(xi0 + u s) e^{i(theta0 + w s)}``,
    taken in closed form where ``|w tau| > 1`` and by 8-point Gauss-Legendre quadrature otherwise (exact to
    rounding there: the quadrature error is below 1e-20 relative, and the closed form would cancel).

    Parameters
    ----------
    state : array_like, shape (..., n, 4)
        ``[x, y, xi, theta]`` at the start of the hold (m, m, m/s, rad).
    inputs : array_like, shape (..., n, 2)
        ``[u, w]`` held over the interval (m/s^2, rad/s).
    tau : float or array_like
        Hold duration (s), a scalar or broadcastable to ``(..., n)``; the experiment's sampled loop uses the
        control period (0.02 s in Sec. 4.3).

    Returns
    -------
    ndarray, shape (..., n, 4)
        The state after ``tau``; ``theta`` is not wrapped.
    """
    state = np.asarray(state, dtype=float)
    u, w = inputs[..., 0], inputs[..., 1]
    xi0, th0 = state[..., XI], state[..., THETA]
    tau = np.asarray(tau, dtype=float)
    wt = w * tau
    # Quadrature on [0, tau].
    s = 0.5 * tau[..., None] * (ZOH_QUADRATURE_NODES + 1.0) if tau.ndim else 0.5 * tau * (ZOH_QUADRATURE_NODES + 1.0)
    integrand = (xi0[..., None] + u[..., None] * s) * np.exp(1j * (th0[..., None] + w[..., None] * s))
    quad = 0.5 * tau * np.sum(ZOH_QUADRATURE_WEIGHTS * integrand, axis=-1)
    # Closed form: [(a + b s) E/(i w) + b E / w^2]_0^tau with E = e^{i(c + w s)}.
    big = np.abs(wt) > 1.0
    ws = np.where(big, w, 1.0)
    e0, e1 = np.exp(1j * th0), np.exp(1j * (th0 + ws * tau))
    closed = ((xi0 + u * tau) * e1 - xi0 * e0) / (1j * ws) + u * (e1 - e0) / ws**2
    disp = np.where(big, closed, quad)
    out = np.empty(np.broadcast_shapes(state.shape, wt.shape + (4,)))
    out[..., 0] = state[..., 0] + disp.real
    out[..., 1] = state[..., 1] + disp.imag
    out[..., XI] = xi0 + u * tau
    out[..., THETA] = th0 + wt
    return out
