"""Formation by independent trajectory tracking: Kanayama et al. (1990) on each robot's virtual target.

Every robot ``i`` tracks its own target ``z*_i(t) = m(t) + s_i``, where ``s_i`` is its slot, the desired
``z_i - z_leader`` of the exact formation (the sum of the offsets ``c`` of eq. (5) along its chain to the
leader, :meth:`~unimarch.model.formation.Formation.slots`). Eq. (5) keeps the offsets constant in the world
frame (they are not rotated with the path's heading), so the target moves with ``m'`` and ``m''``: its
reference velocity, heading and turn rate are those of the path, eq. (17)'s ``h_d`` with its derivative
(:func:`~unimarch.model.switching.heading_reference`, the same reading as eta4). No robot hears another.

Kanayama, Kimura, Miyazaki and Noguchi, "A stable tracking control method for an autonomous mobile robot",
ICRA 1990: with the posture error in the robot's frame ::

    e_x =  cos theta (x_r - x) + sin theta (y_r - y)
    e_y = -sin theta (x_r - x) + cos theta (y_r - y)
    e_theta = theta_r - theta  (wrapped)

the kinematic law is ``v = v_r cos e_theta + k_x e_x``, ``w = w_r + v_r (k_y e_y + k_theta sin e_theta)``.

Notes
-----
Kanayama's proof assumes ``v_r > 0``. The paper's parabola reverses: under the default ``"atan"`` reading
of eq. (17) the reference speed ``v_r = xi_d`` changes sign (the target backs along the path) and under
``"atan2"`` its heading jumps by pi. With ``v_r < 0`` the printed damping term ``v_r k_theta sin e_theta``
destabilises (the linearised ``(e_y, e_theta)`` block has trace ``-v_r k_theta > 0``), so the law uses
``|v_r| k_theta sin e_theta``: identical to Kanayama's for ``v_r >= 0``, and the block
``s^2 + |v_r| k_theta s + v_r^2 k_y`` is Hurwitz for either sign.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import validate
from .switching import THETA_READINGS, heading_reference, wrap_angle
from .unicycle import THETA, X, Y

__all__ = ["TrackingGains", "TrackingReference", "tracking_reference", "kanayama"]


@dataclass(frozen=True, kw_only=True)
class TrackingGains:
    """Gains of Kanayama's law and of the velocity servo.

    Kanayama et al. used ``k_x = 10 /s, k_y = 64 /m^2, k_theta = 16 /m`` (``k_y = k_theta^2 / 4``: the
    linearised heading block is critically damped for every ``v_r``).

    Parameters
    ----------
    kx : float
        Along-track gain (1/s, > 0).
    ky : float
        Cross-track gain (1/m^2, > 0).
    ktheta : float
        Heading gain (1/m, > 0).
    velocity_gain : float
        ``k_v`` (1/s, > 0) of the servo ``u = k_v (v - xi)`` (:mod:`unimarch.model.baselines`).
    theta_reading : {"atan", "atan2"}
        How the target's heading is read from ``m'`` (eq. 17; see :mod:`unimarch.model.switching`).

    Raises
    ------
    InputError
        A gain that is not finite and > 0, an unknown reading.
    """

    kx: float
    ky: float
    ktheta: float
    velocity_gain: float
    theta_reading: str = "atan"

    def __post_init__(self) -> None:
        for name in ("kx", "ky", "ktheta", "velocity_gain"):
            object.__setattr__(
                self,
                name,
                validate.positive(f"controller.{name}", getattr(self, name), "Kanayama's law needs positive gains"),
            )
        validate.choice("controller.theta_reading", self.theta_reading, THETA_READINGS)

    def eigenvalues(self) -> list[complex]:
        """The speed-independent linear rates (what the run's step-size checks use).

        Returns
        -------
        list of complex
            ``-k_x`` (along track) and ``-k_v`` (servo), 1/s; the heading block ``s^2 + |v_r| k_theta s +
            v_r^2 k_y`` scales with the reference speed and is left out.
        """
        return [complex(-self.kx), complex(-self.velocity_gain)]


class TrackingReference:
    """Each robot's target: position ``(..., k, 2)``, and the path's ``v_r``, ``theta_r``, ``w_r`` (``(...)``)."""

    def __init__(self, position: np.ndarray, speed: np.ndarray, heading: np.ndarray, turn_rate: np.ndarray):
        self.position, self.speed, self.heading, self.turn_rate = position, speed, heading, turn_rate


def tracking_reference(slot, m, dm, ddm, reading: str = "atan") -> TrackingReference:
    """The virtual targets ``z*_i = m + s_i`` and their common ``(v_r, theta_r, w_r)`` (eq. 17 and its derivative).

    Parameters
    ----------
    slot : array_like, shape (k, 2)
        Each robot's desired displacement from the leader.
    m, dm, ddm : array_like, shape (..., 2)
        The path and its first two derivatives.
    reading : {"atan", "atan2"}

    Returns
    -------
    TrackingReference
    """
    ref = heading_reference(dm, ddm, reading)
    position = np.asarray(m, dtype=float)[..., None, :] + np.asarray(slot, dtype=float)
    return TrackingReference(position, ref.xi, ref.theta, ref.theta_dot)


def kanayama(state, ref: TrackingReference, gains: TrackingGains) -> tuple[np.ndarray, np.ndarray]:
    """Kanayama's ``(v, w)`` for states ``(..., k, 4)`` and their targets (module docstring); ``(..., k)`` each."""
    state = np.asarray(state, dtype=float)
    th = state[..., THETA]
    c, s = np.cos(th), np.sin(th)
    dx = ref.position[..., 0] - state[..., X]
    dy = ref.position[..., 1] - state[..., Y]
    ex, ey = c * dx + s * dy, -s * dx + c * dy
    eth = wrap_angle(ref.heading[..., None] - th)
    vr, wr = ref.speed[..., None], ref.turn_rate[..., None]
    v = vr * np.cos(eth) + gains.kx * ex
    w = wr + vr * gains.ky * ey + np.abs(vr) * gains.ktheta * np.sin(eth)
    return v, w
