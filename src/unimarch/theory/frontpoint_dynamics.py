"""The front-point law's closed-loop error dynamics, derived from its code: ``e_p' = (G (x) I_2) e_p``.

The sibling of :mod:`.error_dynamics` for the baseline of :mod:`unimarch.model.frontpoint`. The law is first
order: with the commanded ``v`` realised (the velocity servo settled, ``xi = v``) each front point moves
with ``p' = B_l(theta) [v, w]`` = the demanded velocity, which is affine in the front points and ``m, m'``;
the front-point errors ``e_p = L p + b(m)`` (the formation's errors of eq. (6), taken between front points)
therefore obey an exactly linear, autonomous system.

:func:`derive_frontpoint_dynamics` obtains ``G`` without its printed form: it builds states from chosen
errors (inverting ``L`` from :meth:`Formation.errors`) at arbitrary headings, calls the controller's own
:meth:`~unimarch.model.baselines.BaselineController.kinematic_command`, moves the front points with
:func:`~unimarch.model.frontpoint.front_point_velocity` and maps back to ``e_p'``. Unit perturbations give
the columns exactly (the map is affine). It is repeated at a second path point and other headings to
confirm that ``G`` depends on neither and that there is no constant term.

What ``G`` leaves out: the velocity servo ``xi' = k_v (v - xi)`` (rate ``-k_v``, exact only while ``v`` is
constant) and the heading, whose internal dynamics ``theta' = (|p'| / l) sin(phi - theta)`` are not linear
and depend on the path (:func:`heading_dynamics`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import DerivationError
from ..model.baselines import BaselineController, BaselineLaw
from ..model.frontpoint import front_point_velocity

__all__ = [
    "FrontPointDynamics",
    "derive_frontpoint_dynamics",
    "frontpoint_response",
    "heading_dynamics",
    "HeadingDynamics",
]

_PATH_POINTS = (
    (np.array([0.3, -0.2]), np.array([0.9, 0.6]), np.array([0.25, -0.4])),
    (np.array([-1.7, 2.4]), np.array([-0.5, 1.1]), np.array([-0.8, 0.3])),
)


@dataclass(frozen=True, kw_only=True, eq=False)
class FrontPointDynamics:
    """``e_p' = (G (x) I_2) e_p``, derived from a front-point controller.

    Attributes
    ----------
    G : ndarray, shape (n, n)
        In array order (index ``k`` is robot ``R_(k+1)``).
    order : tuple of int
        Descendants first: ``G`` is upper triangular in it for a tree.
    eigenvalues : tuple of complex
        The ``n`` eigenvalues of ``G`` (each double in the x/y system), 1/s.
    residual, path_dependence : float
        Largest constant term and largest change of ``G`` between derivation points (0 to rounding).
    """

    formation: object
    G: np.ndarray
    order: tuple[int, ...]
    eigenvalues: tuple[complex, ...]
    residual: float
    path_dependence: float

    @property
    def spectral_abscissa(self) -> float:
        """Largest real part of the eigenvalues (1/s); < 0 exactly when the front-point errors converge."""
        return max(e.real for e in self.eigenvalues) + 0.0

    @property
    def G_ordered(self) -> np.ndarray:
        """``G`` with rows and columns in :attr:`order` (upper triangular for a tree)."""
        idx = np.array(self.order)
        return self.G[np.ix_(idx, idx)]


def _jacobian(controller: BaselineController, m, dm, ddm, theta) -> tuple[np.ndarray, np.ndarray]:
    f = controller.formation
    n = f.n
    ell = controller.gains.lookahead
    zero = np.zeros((n, 2))
    b0 = f.errors(zero, np.zeros(2))
    b_pos = f.errors(zero, m).ravel()
    b_rate = (f.errors(zero, dm) - b0).ravel()
    L = np.empty((2 * n, 2 * n))
    for j in range(2 * n):
        unit = np.zeros(2 * n)
        unit[j] = 1.0
        L[:, j] = (f.errors(unit.reshape(n, 2), np.zeros(2)) - b0).ravel()
    heading = np.column_stack([np.cos(theta), np.sin(theta)])

    def e_dot(e):
        p = np.linalg.solve(L, e - b_pos).reshape(n, 2)
        state = np.column_stack([p - ell * heading, np.full(n, 0.3), theta])
        v, w = controller.kinematic_command(state, m, dm, ddm)
        return L @ front_point_velocity(theta, v, w, ell).ravel() + b_rate

    base = e_dot(np.zeros(2 * n))
    J = np.empty((2 * n, 2 * n))
    for j in range(2 * n):
        unit = np.zeros(2 * n)
        unit[j] = 0.1
        J[:, j] = (e_dot(unit) - base) / 0.1
    return J, base


def derive_frontpoint_dynamics(controller: BaselineController) -> FrontPointDynamics:
    """Derive ``G`` of ``e_p' = (G (x) I_2) e_p`` from the controller's front-point law (module docstring).

    Parameters
    ----------
    controller : BaselineController
        With ``law = "frontpoint"``; any formation (tree or graph).

    Returns
    -------
    FrontPointDynamics

    Raises
    ------
    DerivationError
        The law is not the front-point law, or its error dynamics are not linear and autonomous.
    """
    if controller.law != BaselineLaw.FRONTPOINT:
        raise DerivationError(f"linear error dynamics are derived for the front-point law; got {controller.law}")
    n = controller.n
    rng = np.random.default_rng(7)  # arbitrary headings: G must not depend on them
    results = []
    for m, dm, ddm in _PATH_POINTS:
        J, base = _jacobian(controller, m, dm, ddm, rng.uniform(-np.pi, np.pi, n))
        X = J[0::2, 0::2]
        coupled = max(np.max(np.abs(J[1::2, 1::2] - X)), np.max(np.abs(J[0::2, 1::2])), np.max(np.abs(J[1::2, 0::2])))
        if coupled > 1e-8 * (1 + np.max(np.abs(X))):
            raise DerivationError(
                f"the front-point law does not act identically and separately on x and y ({coupled:.3g})"
            )
        results.append((X, base))
    (G, r0), (G2, r1) = results
    scale = 1.0 + float(np.max(np.abs(G)))
    dependence = float(np.max(np.abs(G - G2)))
    residual = float(max(np.max(np.abs(r0)), np.max(np.abs(r1))))
    if dependence > 1e-8 * scale or residual > 1e-8 * scale:
        raise DerivationError(
            f"the front-point error dynamics are not autonomous (dependence {dependence:.3g}, "
            f"constant term {residual:.3g})"
        )
    G = np.where(np.abs(G) < 1e-12 * scale, 0.0, np.round(G, 12)) + 0.0
    order = tuple(reversed(controller.formation.order))
    Go = G[np.ix_(order, order)]
    if np.all(np.tril(Go, -1) == 0.0):  # triangular: the diagonal, exactly (repeated values stay repeated)
        eig = tuple(complex(x) for x in np.diag(Go))
    else:
        eig = tuple(complex(x) for x in np.linalg.eigvals(G))
    return FrontPointDynamics(
        formation=controller.formation, G=G, order=order, eigenvalues=eig, residual=residual, path_dependence=dependence
    )


def frontpoint_response(dyn: FrontPointDynamics, e0: np.ndarray, t: np.ndarray) -> np.ndarray:
    """``e_p(t) = expm(G t) e_p(0)`` per coordinate, ``(T, n, 2)``, from ``e0`` ``(n, 2)``."""
    from scipy.linalg import expm

    t = np.asarray(t, dtype=float)
    return np.stack([expm(dyn.G * tj) @ np.asarray(e0, float) for tj in t])


@dataclass(frozen=True, kw_only=True)
class HeadingDynamics:
    """The internal dynamics ``theta' = (V / l) sin(phi - theta)`` along a path (``V = |m'|``, ``phi`` its heading).

    Attributes
    ----------
    speed_range : tuple of float
        Smallest and largest ``|m'|`` over the window (m/s).
    max_lookahead_curvature : float
        Largest ``l |kappa|``: above 1 no steady heading exists.
    stops : int
        Times the path's speed falls to (near) zero in the window: each reverses the direction of motion, and
        a robot facing away from it is repelled (the forward equilibrium is the only stable one).
    steady_lag : float or None
        ``arcsin(l kappa)`` (rad) where the curvature is constant over the window (a circle), else None.
    rate : float or None
        ``(V / l) cos(steady_lag)`` (1/s), the heading's linearised convergence rate at constant speed, else None.
    """

    speed_range: tuple[float, float]
    max_lookahead_curvature: float
    stops: int
    steady_lag: float | None
    rate: float | None


def heading_dynamics(path, lookahead: float, t_final: float, samples: int = 4001) -> HeadingDynamics:
    """Summarise the front-point law's heading dynamics on ``path`` over ``[0, t_final]`` (:class:`HeadingDynamics`).

    Parameters
    ----------
    path : ReferencePath
    lookahead : float
        ``l`` (m).
    t_final : float
        Window (s).
    samples : int
        Points of the window.

    Returns
    -------
    HeadingDynamics
    """
    t = np.linspace(0.0, t_final, samples)
    _, dm, ddm = path.evaluate(t)
    speed = np.hypot(dm[:, 0], dm[:, 1])
    cross = dm[:, 0] * ddm[:, 1] - dm[:, 1] * ddm[:, 0]
    moving = speed > 1e-9 * (1 + float(np.max(speed)))
    kappa = np.where(moving, cross / np.where(moving, speed, 1.0) ** 3, 0.0)
    slow = speed < 1e-3 * float(np.max(speed)) if np.max(speed) > 0 else np.ones_like(speed, bool)
    stops = int(np.sum(np.diff(slow.astype(int)) == 1) + (1 if slow[0] else 0))
    lk = float(np.max(np.abs(lookahead * kappa))) if moving.any() else 0.0
    constant = (
        moving.all()
        and np.ptp(kappa) <= 1e-9 * (1 + np.max(np.abs(kappa)))
        and np.ptp(speed) <= 1e-9 * (1 + np.max(speed))
    )
    lag = rate = None
    if constant and lk < 1:
        lag = float(np.arcsin(lookahead * kappa[0]))
        rate = float(speed[0] / lookahead * np.cos(lag))
    return HeadingDynamics(
        speed_range=(float(np.min(speed)), float(np.max(speed))),
        max_lookahead_curvature=lk,
        stops=stops,
        steady_lag=lag,
        rate=rate,
    )
