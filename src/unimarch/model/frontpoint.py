"""The front-point marching law: the baseline the paper departs from (its ref. [7]).

Instead of the midpoint ``z`` of the wheel axis, each robot controls the point at distance ``l`` ahead of
it, ``p = z + l [cos theta, sin theta]``. On the kinematic unicycle (1)::

    p' = B_l(theta) [v, w],     B_l(theta) = [[cos theta, -l sin theta], [sin theta, l cos theta]],

and ``det B_l = l``: for ``l != 0`` the input-output map is invertible at every state, rest included, so the
law needs no dynamic extension, no eta4 and no commutation. The law demands a velocity of the front point,
a first-order law (the paper's Introduction: in [7] each robot knows "the velocity of the marching path")::

    leader:     p_n' = m'  - c (p_n - m)
    follower:   p_i' = m'  - k (p_i - <p_j + c_ij>)          (<.>: normalised weights, as eqs. 7-9)

and ``[v, w] = B_l^{-1}(theta) p'``. The formation's offsets ``c_ij`` (eq. 5) are kept between front
points. With ``v`` realised exactly the front-point errors ``e_p,i = p_i - <p_j + c_ij>`` obey
``e_p' = (G (x) I_2) e_p`` with ``G = -k I + k W`` on the followers' rows (``c`` on the leader's column):
eigenvalues ``-k`` (followers) and ``-c`` (leader), derived from this code by
:mod:`unimarch.theory.frontpoint_dynamics`.

What the law leaves uncontrolled is the heading: ``theta' = w = (-sin theta, cos theta) . p' / l``, the
*internal dynamics*. When ``p'`` tracks a velocity of speed ``V`` and direction ``phi``,
``theta' = (V / l) sin(phi - theta)``: heading converges to the direction of motion at rate ``V cos(.) / l``
when moving forward, but on a path of curvature ``kappa`` it settles at ``phi - arcsin(l kappa)``, lagging
the tangent, and the midpoint sits ``l`` behind the front point (see ``docs/baselines.md``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import validate
from .unicycle import THETA, X, Y

__all__ = ["FrontPointGains", "front_point", "front_point_velocity", "front_point_inverse", "front_point_demand"]


@dataclass(frozen=True, kw_only=True)
class FrontPointGains:
    """Parameters of the front-point law.

    Parameters
    ----------
    lookahead : float
        ``l`` (m, > 0): distance of the controlled point ahead of the wheel axis.
    k : float
        Followers' gain (1/s, > 0): ``e_p,i`` decays as ``e^{-k t}``.
    c : float
        Leader's gain (1/s, > 0) on ``p_n - m``.
    velocity_gain : float
        ``k_v`` (1/s, > 0) of the velocity servo through which the commanded ``v`` enters the dynamic
        extension (3): ``u = k_v (v - xi)`` (:mod:`unimarch.model.baselines`).

    Raises
    ------
    InputError
        A value that is not finite and > 0.
    """

    lookahead: float
    k: float
    c: float
    velocity_gain: float

    def __post_init__(self) -> None:
        for name, why in (
            ("lookahead", "the front point must lie ahead of the wheel axis (B_l is singular at l = 0)"),
            ("k", "the followers' front-point errors decay as exp(-k t)"),
            ("c", "the leader's front-point error decays as exp(-c t)"),
            ("velocity_gain", "the velocity servo u = k_v (v - xi) must be stable"),
        ):
            key = {"k": "frontpoint_k", "c": "frontpoint_c"}.get(name, name)
            object.__setattr__(self, name, validate.positive(f"controller.{key}", getattr(self, name), why))

    def eigenvalues(self) -> list[complex]:
        """The closed loop's linear rates (what the run's step-size checks use).

        Returns
        -------
        list of complex
            ``-k``, ``-c`` (front-point errors) and ``-k_v`` (servo), 1/s.
        """
        return [complex(-self.k), complex(-self.c), complex(-self.velocity_gain)]


def front_point(state: np.ndarray, lookahead: float) -> np.ndarray:
    """``p = z + l [cos theta, sin theta]`` for states ``(..., n, 4)``; returns ``(..., n, 2)``."""
    state = np.asarray(state, dtype=float)
    th = state[..., THETA]
    return np.stack([state[..., X] + lookahead * np.cos(th), state[..., Y] + lookahead * np.sin(th)], axis=-1)


def front_point_velocity(theta: np.ndarray, v: np.ndarray, w: np.ndarray, lookahead: float) -> np.ndarray:
    """``p' = B_l(theta) [v, w]`` (``(..., 2)``): the front point's velocity under ``v``, ``w``."""
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([c * v - lookahead * s * w, s * v + lookahead * c * w], axis=-1)


def front_point_inverse(theta: np.ndarray, demand: np.ndarray, lookahead: float) -> tuple[np.ndarray, np.ndarray]:
    """``[v, w] = B_l^{-1}(theta) p'``: the inputs that give the front point the velocity ``demand`` (``(..., 2)``)."""
    c, s = np.cos(theta), np.sin(theta)
    px, py = demand[..., 0], demand[..., 1]
    return c * px + s * py, (-s * px + c * py) / lookahead


def front_point_demand(p, p_pred, offset, weight, is_leader, m, dm, gains: FrontPointGains) -> np.ndarray:
    """The front-point velocity the law demands (module docstring), ``(..., k, 2)``.

    Parameters
    ----------
    p : array_like, shape (..., k, 2)
        The robots' own front points.
    p_pred : array_like, shape (..., k, d, 2)
        Each neighbour's front point (rows of a leader, and padded slots of weight 0, are ignored).
    offset : array_like, shape (k, d, 2)
        Desired ``p_i - p_j`` per neighbour (the formation's ``c_ij``).
    weight : array_like, shape (k, d)
        Weights ``w_ij`` (0 on padding).
    is_leader : array_like of bool, shape (k,)
    m, dm : array_like, shape (..., 2)
        The path point and its velocity.
    gains : FrontPointGains

    Returns
    -------
    ndarray, shape (..., k, 2)
    """
    from .laws import normalised_weights

    p = np.asarray(p, dtype=float)
    m, dm = (np.asarray(a, dtype=float)[..., None, :] for a in (m, dm))
    wn = normalised_weights(weight)[..., None]  # (k, d, 1)
    rel = np.where(wn > 0, p[..., None, :] - np.asarray(p_pred, float) - np.asarray(offset, float), 0.0)
    e_follow = np.sum(wn * rel, axis=-2)
    lead = dm - gains.c * (p - m)
    follow = dm - gains.k * e_follow
    return np.where(np.asarray(is_leader)[:, None], lead, follow)
