"""The orientation law eta4 (eq. 15) and the commutation rule (16)-(17) near the singularity xi = 0.

The mode of every robot is explicit data (:class:`Mode`, an int array ``(..., n)``), part of the simulated
state and of every result, never a hidden flag.

Readings of the paper (see ``docs/readings.md``)
------------------------------------------------
* **theta_d in (17)** is printed as ``tan^-1(y_d'/x_d')``. ``theta_reading="atan"`` (default) takes it
  literally: theta_d stays in (-pi/2, pi/2) and xi_d = x_d' cos theta_d + y_d' sin theta_d changes sign
  when the path's velocity points to -x, so on the paper's parabola the robots reverse along the path
  instead of turning round. ``"atan2"`` gives the heading of the velocity in (-pi, pi], xi_d = |m'| >= 0.
  With ``"atan"`` theta_d jumps by pi wherever the path's velocity turns through the vertical with
  non-zero speed (never on the parabola, whose x- and y-velocity vanish together); prefer ``"atan2"``
  for such paths.
* **eta4 in (15)** is printed ``[u, w] = h_d - q0 (h - h_d)``. The default ``eta4_reading="derivative"``
  uses the derivative ``h_d'`` instead: only then does the closed loop give the error dynamics
  ``eps' = -q0 eps`` that the proof of Theorem 2 states. ``"printed"`` uses ``h_d`` as printed.
* The heading error ``theta - theta_d`` is wrapped to (-pi, pi] by default (``angle_error="wrapped"``)
  so that a robot never unwinds whole turns; ``"raw"`` uses the plain difference, as printed.
* At an instant where the path is at rest (m' = 0) the velocity direction is that of m'' (the limit of
  m'/|m'|), so theta_d is taken from m'' there and theta_d' = 0; if m'' = 0 too, theta_d = 0.
* Rule (16) has a single threshold delta. ``delta_exit >= delta`` adds optional hysteresis: a robot enters
  eta4 when ``|xi| < delta`` and leaves it when ``|xi| >= delta_exit`` (default ``delta_exit = delta``,
  the paper's rule).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import NamedTuple

import numpy as np

from .. import validate
from ..errors import InputError
from .unicycle import THETA, XI

__all__ = [
    "Mode",
    "Commutation",
    "HeadingReference",
    "heading_reference",
    "eta4_input",
    "initial_mode",
    "next_mode",
    "hold_min_dwell",
    "DWELL_SLACK",
    "wrap_angle",
]

#: Seconds of slack when a dwell is compared with the minimum dwell (a dwell of 0.1 s computed as 0.0999...).
DWELL_SLACK = 1e-9

THETA_READINGS = ("atan", "atan2")
ETA4_READINGS = ("derivative", "printed")
ANGLE_ERRORS = ("wrapped", "raw")


class Mode(IntEnum):
    """Which law drives a robot under rule (16): ``MARCHING`` (0, eta1-eta3 (7)-(9)) or ``ETA4`` (1, eq. (15))."""

    MARCHING = 0
    ETA4 = 1


@dataclass(frozen=True, kw_only=True)
class Commutation:
    """Parameters of the commutation rule (16) and of the reference (17) for eta4.

    Parameters
    ----------
    delta : float
        Threshold of rule (16), m/s: eta4 is used while ``|xi| < delta``. Must be > 0.
    delta_exit : float, optional
        Hysteresis: leave eta4 only once ``|xi| >= delta_exit`` (>= delta). Defaults to ``delta``.
    theta_reading : {"atan", "atan2"}
        How ``tan^-1(y_d'/x_d')`` in (17) is read; see the module docstring.
    eta4_reading : {"derivative", "printed"}
        Whether eq. (15) feeds forward ``h_d'`` (default) or ``h_d`` as printed.
    angle_error : {"wrapped", "raw"}
        Whether eta4's heading error is wrapped to (-pi, pi].

    Raises
    ------
    InputError
        ``delta`` not > 0, ``delta_exit < delta``, an unknown reading.
    """

    delta: float
    delta_exit: float | None = None
    theta_reading: str = "atan"
    eta4_reading: str = "derivative"
    angle_error: str = "wrapped"

    def __post_init__(self) -> None:
        validate.positive("controller.delta", self.delta, "the commutation threshold of eq. (16)")
        exit_ = self.delta if self.delta_exit is None else self.delta_exit
        validate.finite("controller.delta_exit", exit_)
        if exit_ < self.delta:
            raise InputError(
                f"controller.delta_exit must be >= controller.delta = {self.delta} (hysteresis only widens "
                f"the band); got {exit_!r}"
            )
        object.__setattr__(self, "delta_exit", float(exit_))
        validate.choice("controller.theta_reading", self.theta_reading, THETA_READINGS)
        validate.choice("controller.eta4_reading", self.eta4_reading, ETA4_READINGS)
        validate.choice("controller.angle_error", self.angle_error, ANGLE_ERRORS)


class HeadingReference(NamedTuple):
    """``h_d = [xi_d, theta_d]`` of eq. (17) and its time derivative; arrays of the path's batch shape."""

    xi: np.ndarray
    theta: np.ndarray
    xi_dot: np.ndarray
    theta_dot: np.ndarray


def wrap_angle(angle: np.ndarray) -> np.ndarray:
    """Wrap to (-pi, pi]."""
    return np.pi - np.mod(np.pi - np.asarray(angle, dtype=float), 2.0 * np.pi)


def heading_reference(dm: np.ndarray, ddm: np.ndarray, reading: str = "atan") -> HeadingReference:
    """Eq. (17) from the path velocity ``dm`` and acceleration ``ddm`` (``(..., 2)`` each)."""
    dm = np.asarray(dm, dtype=float)
    ddm = np.asarray(ddm, dtype=float)
    vx, vy, ax, ay = dm[..., 0], dm[..., 1], ddm[..., 0], ddm[..., 1]
    speed2 = vx * vx + vy * vy
    moving = speed2 > 0.0
    # At rest the direction of motion is the limit m'/|m'| -> m''/|m''|.
    dx, dy = np.where(moving, vx, ax), np.where(moving, vy, ay)
    if reading == "atan2":
        theta = np.arctan2(dy, dx)
    else:
        with np.errstate(divide="ignore", invalid="ignore"):
            theta = np.where(
                dx != 0.0,
                np.arctan(dy / np.where(dx != 0.0, dx, 1.0)),
                np.where(dy != 0.0, np.copysign(np.pi / 2, dy), 0.0),
            )
    with np.errstate(divide="ignore", invalid="ignore"):
        theta_dot = np.where(moving, (vx * ay - vy * ax) / np.where(moving, speed2, 1.0), 0.0)
    c, s = np.cos(theta), np.sin(theta)
    xi = vx * c + vy * s
    xi_dot = ax * c + ay * s + theta_dot * (vy * c - vx * s)
    return HeadingReference(xi, theta, xi_dot, theta_dot)


def eta4_input(state: np.ndarray, ref: HeadingReference, q0: float, commutation: Commutation) -> np.ndarray:
    """Eq. (15): ``[u, w] = h_d' - q0 (h - h_d)`` (or ``h_d - q0 (h - h_d)`` when read as printed).

    ``state`` is ``(..., n, 4)``; ``ref`` fields have the batch shape ``(...)`` (the same reference for
    every robot, as in the paper); returns ``(..., n, 2)``.
    """
    state = np.asarray(state, dtype=float)
    xi_d, th_d = ref.xi[..., None], ref.theta[..., None]
    err_xi = state[..., XI] - xi_d
    err_th = state[..., THETA] - th_d
    if commutation.angle_error == "wrapped":
        err_th = wrap_angle(err_th)
    if commutation.eta4_reading == "derivative":
        ff_xi, ff_th = ref.xi_dot[..., None], ref.theta_dot[..., None]
    else:
        ff_xi, ff_th = xi_d, th_d
    return np.stack(np.broadcast_arrays(ff_xi - q0 * err_xi, ff_th - q0 * err_th), axis=-1)


def initial_mode(xi: np.ndarray, commutation: Commutation | None) -> np.ndarray:
    """Mode at the start: eta4 where ``|xi| < delta`` (rule 16), else the marching law; always the marching
    law without a commutation (``None``: a law with no eta4, such as the baselines)."""
    if commutation is None:
        return np.zeros(np.shape(xi), dtype=np.int8)
    return np.where(np.abs(np.asarray(xi)) < commutation.delta, Mode.ETA4, Mode.MARCHING).astype(np.int8)


def next_mode(mode: np.ndarray, xi: np.ndarray, commutation: Commutation | None) -> np.ndarray:
    """Rule (16) with optional hysteresis: enter eta4 below ``delta``, leave at or above ``delta_exit``;
    no switch without a commutation (``None``)."""
    if commutation is None:
        return np.asarray(mode).astype(np.int8)
    speed = np.abs(np.asarray(xi))
    mode = np.asarray(mode)
    enter = (mode == Mode.MARCHING) & (speed < commutation.delta)
    leave = (mode == Mode.ETA4) & (speed >= commutation.delta_exit)
    return np.where(enter, Mode.ETA4, np.where(leave, Mode.MARCHING, mode)).astype(np.int8)


def hold_min_dwell(mode: np.ndarray, new: np.ndarray, t: float, eta4_since: np.ndarray, min_dwell: float) -> np.ndarray:
    """Rule (16)'s ``new`` modes with a minimum dwell in eta4 (the testbed's anti-chattering option).

    Parameters
    ----------
    mode : (n,) array
        The modes before this decision.
    new : (n,) array
        :func:`next_mode` of ``mode``.
    t : float
        The time of the decision (s).
    eta4_since : (n,) array
        When each robot last entered eta4 (s); updated in place for the robots entering it now.
    min_dwell : float
        A robot that entered eta4 less than this ago (s) stays there; 0: rule (16) alone.

    Returns
    -------
    (n,) array
        The modes after the decision.
    """
    if min_dwell > 0:
        young = (mode == Mode.ETA4) & (new == Mode.MARCHING) & (t - eta4_since < min_dwell - DWELL_SLACK)
        new = np.where(young, mode, new).astype(np.int8)
    eta4_since[(mode != Mode.ETA4) & (new == Mode.ETA4)] = t
    return new
