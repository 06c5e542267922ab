"""The marching laws eta1, eta2, eta3 (eqs. 7-9) as pure functions over arrays, robot axis first.

Each law sets the output acceleration of a robot, ``z'' = a`` (the bracket of eqs. 7-9); the input that
realises it is ``[u, w] = A^{-1}(theta, xi) a`` (:func:`unimarch.model.unicycle.apply_decoupling_inverse`). The
leader's law is the same for all three strategies. A follower ``i`` takes its reference from its
neighbours ``j`` (one, its predecessor ``i+1``, in the paper's chain) with normalised weights
``W_ij = w_ij / sum_j w_ij``; writing ``<x_j> = sum_j W_ij x_j`` for the weighted average over them::

    leader:       a_n = m''        - c1 (z_n' - m')       - c0 e_n
    eta1 (7):     a_i = m''        - k1 (z_i' - <z_j'>)   - k0 e_i
    eta2 (8):     a_i = <z_j''>    - k1 (z_i' - <z_j'>)   - k0 e_i
    eta3 (9):     a_i = m''        - k1 (z_i' - m')       - k0 e_i

with ``e_i = z_i - z*_i = <z_i - z_j - c_ij>`` (eqs. 5-6 with ``z*_i = <z_j + c_ij>``); ``<z_j'>`` is
``z*_i'`` and ``<z_j''>`` the average of the neighbours' realised accelerations. With one neighbour of
weight 1 these are eqs. (7)-(9) exactly, in the same floating-point operations as the chain's.

Information pattern
-------------------
What a robot's law receives is explicit: :class:`LocalInfo` carries exactly the signals of one robot
(or of many, stacked on the robot axis), and :data:`REQUIRED_INFORMATION` says which of them each law and
role needs, so one robot's law can run alone on that robot with only those signals. The ``pred_*``
signals are those of the robot's neighbours, one row per neighbour (Remark 1's decentralisation: a
follower hears only the robots it follows, never the whole formation); the robot forms the weighted
averages itself from its own weights and offsets. Every robot also needs the path's velocity and
acceleration for the orientation law eta4 (eq. 17), which the paper defines from m(t) for all robots.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from .. import validate
from ..errors import InputError
from .switching import Commutation, HeadingReference, Mode, eta4_input, heading_reference
from .unicycle import apply_decoupling_inverse, output_position, output_velocity

__all__ = [
    "Law",
    "Gains",
    "LocalInfo",
    "REQUIRED_INFORMATION",
    "AVOIDANCE_INFORMATION",
    "PARAMETERS",
    "normalised_weights",
    "leader_acceleration",
    "follower_acceleration",
    "marching_acceleration",
    "control_from_info",
]


class Law(StrEnum):
    """The marching strategy: ``"eta1"`` (7), ``"eta2"`` (8) or ``"eta3"`` (9); the leader's law is the same in all.

    eta1 feeds forward the path acceleration ``m''`` and the neighbours' positions and velocities; eta2 the
    neighbours' realised accelerations instead of ``m''``; eta3 ``m'`` and ``m''`` with only the neighbours'
    positions (see :data:`REQUIRED_INFORMATION`).
    """

    ETA1 = "eta1"
    ETA2 = "eta2"
    ETA3 = "eta3"


@dataclass(frozen=True, kw_only=True)
class Gains:
    """Design parameters of eqs. (7)-(9) and (15).

    Theorem 1 needs ``k0, k1, c0, c1 > 0`` and Theorem 2 ``q0 > 0``; non-positive values are refused unless
    ``allow_unstable=True``. The paper's Sec. 4.1 uses ``k0 = k1 = c1 = 5, c0 = 3, q0 = 2``; Sec. 4.3
    ``k0 = c0 = 16, k1 = c1 = 8, q0 = 2``.

    Parameters
    ----------
    k0 : float
        Followers' position gain (1/s^2), on ``e_i`` in (7)-(9).
    k1 : float
        Followers' velocity gain (1/s), on ``z_i' - z*_i'`` in (7)-(8) and ``z_i' - m'`` in (9).
    c0 : float
        Leader's position gain (1/s^2), on ``e_n = z_n - m``.
    c1 : float
        Leader's velocity gain (1/s), on ``z_n' - m'``.
    q0 : float
        Gain of eta4 (15) (1/s): ``xi`` and ``theta`` converge to ``h_d`` as ``e^{-q0 t}``.
    allow_unstable : bool
        Accept zero, negative (finite) gains, for studying what goes wrong.

    Raises
    ------
    InputError
        A gain that is not finite, or not > 0 without ``allow_unstable``.
    """

    k0: float
    k1: float
    c0: float
    c1: float
    q0: float
    allow_unstable: bool = False

    def __post_init__(self) -> None:
        for name in ("k0", "k1", "c0", "c1", "q0"):
            value = getattr(self, name)
            if self.allow_unstable:
                validate.finite(f"controller.{name}", value)
            else:
                why = "Theorem 2 needs q0 > 0" if name == "q0" else "Theorem 1 needs positive gains"
                try:
                    validate.positive(f"controller.{name}", value, why)
                except InputError as exc:
                    raise InputError(f"{exc}; set controller.allow_unstable = true to run it anyway") from None
            object.__setattr__(self, name, float(value))


#: Signals each law needs, by role. ``path_*`` are m, m', m''; ``pred_*`` each neighbour's z, z', z''
#: (the robots a follower takes its reference from); ``offset`` and ``weight`` are the follower's own
#: parameters (one per neighbour).
REQUIRED_INFORMATION: dict[tuple[Law, str], frozenset[str]] = {
    (law, "leader"): frozenset({"state", "path_position", "path_velocity", "path_acceleration"}) for law in Law
} | {
    (Law.ETA1, "follower"): frozenset(
        {"state", "offset", "weight", "pred_position", "pred_velocity", "path_velocity", "path_acceleration"}
    ),
    (Law.ETA2, "follower"): frozenset(
        {
            "state",
            "offset",
            "weight",
            "pred_position",
            "pred_velocity",
            "pred_acceleration",
            "path_velocity",
            "path_acceleration",
        }
    ),
    (Law.ETA3, "follower"): frozenset(
        {"state", "offset", "weight", "pred_position", "path_velocity", "path_acceleration"}
    ),
}
# Note: followers need path_velocity/path_acceleration for eta4 (eq. 17); eta1 uses m'' and eta3 m', m''
# in the marching law itself, eta2's followers use the path only in eta4.

#: What every robot (leader or follower, any law) needs besides :data:`REQUIRED_INFORMATION` when collision
#: avoidance is on (:mod:`unimarch.model.avoidance`): the positions and velocities of all robots within its
#: detection radius, whoever they are in the formation (sensed, not received along the formation's links).
AVOIDANCE_INFORMATION: frozenset[str] = frozenset({"near_positions", "near_velocities"})

#: The robot's own parameters in :class:`LocalInfo` (not signals it receives).
PARAMETERS = frozenset({"state", "offset", "weight"})


@dataclass(frozen=True, kw_only=True)
class LocalInfo:
    """The signals available to a set of robots (robot axis ``-3`` for neighbours' vectors, ``-2`` for own
    vectors, ``-1`` for flags).

    Each robot has ``d`` neighbour slots (rows padded with weight 0 where a robot has fewer; a padded
    slot is never used, whatever it holds). Without ``weight`` every robot has one neighbour (a tree):
    ``offset`` is then ``(k, 2)`` and ``pred_*`` are ``(..., k, 2)``. Fields a law does not need may be
    ``nan``; :func:`control_from_info` checks that the needed ones are finite. ``pred_*`` rows of a leader
    are ignored.
    """

    state: np.ndarray  # (..., k, 4) own [x, y, xi, theta]
    is_leader: np.ndarray  # (k,) bool
    offset: np.ndarray  # (k, d, 2) desired z - z_neighbour, per neighbour
    pred_position: np.ndarray  # (..., k, d, 2) each neighbour's z
    pred_velocity: np.ndarray  # (..., k, d, 2) each neighbour's z'
    pred_acceleration: np.ndarray  # (..., k, d, 2) each neighbour's realised z''
    path_position: np.ndarray  # (..., 2) m(t)
    path_velocity: np.ndarray  # (..., 2) m'(t)
    path_acceleration: np.ndarray  # (..., 2) m''(t)
    weight: np.ndarray | None = None  # (k, d) w > 0 per neighbour, 0 on padding; None: one neighbour each

    def neighbour_slots(self) -> tuple[np.ndarray, ...]:
        """``(offset, weight, pred_position, pred_velocity, pred_acceleration)`` with the neighbour axis
        (``(k, d, 2)``, ``(k, d)``, ``(..., k, d, 2)`` x 3), added (``d = 1``, weight 1) when ``weight`` is
        None."""
        if self.weight is not None:
            return (
                np.asarray(self.offset, float),
                np.asarray(self.weight, float),
                self.pred_position,
                self.pred_velocity,
                self.pred_acceleration,
            )
        offset = np.asarray(self.offset, float)[:, None, :]
        pred = (
            np.asarray(a, float)[..., None, :] for a in (self.pred_position, self.pred_velocity, self.pred_acceleration)
        )
        return (offset, np.ones(offset.shape[:-1]), *pred)


def normalised_weights(weight) -> np.ndarray:
    """``W_ij = w_ij / sum_j w_ij`` per robot (``(k, d)``); rows without a positive weight give 0."""
    weight = np.asarray(weight, dtype=float)
    total = weight.sum(axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(total > 0, weight / np.where(total > 0, total, 1.0), 0.0)


def _average(wn: np.ndarray, values: np.ndarray) -> np.ndarray:
    """``sum_d wn[k, d] values[..., k, d, :]``; padded slots (``wn == 0``) never contribute, even nan."""
    if values.shape[-2] == 1:  # one neighbour: wn is 1 (0 for a leader), the same float operation
        return wn[:, 0, None] * values[..., 0, :]
    return np.sum(np.where(wn[..., None] > 0, wn[..., None] * values, 0.0), axis=-2)


def leader_acceleration(z, z_dot, m, dm, ddm, gains: Gains) -> np.ndarray:
    """Leader's bracket, identical in (7)-(9): ``m'' - c1 (z' - m') - c0 (z - m)``."""
    return ddm - gains.c1 * (z_dot - dm) - gains.c0 * (z - m)


def follower_acceleration(
    law: Law, z, z_dot, z_pred, z_pred_dot, offset, gains: Gains, *, weight=None, dm=None, ddm=None, z_pred_ddot=None
) -> np.ndarray:
    """Followers' bracket of eq. (7), (8) or (9) over several neighbours (see the module docstring).

    ``z, z_dot`` are ``(..., k, 2)``; ``z_pred, z_pred_dot, z_pred_ddot`` ``(..., k, d, 2)`` (the
    neighbours), ``offset`` ``(k, d, 2)``, ``weight`` ``(k, d)`` (default: one neighbour of weight 1,
    ``d = 1``). Returns ``(..., k, 2)``. One robot with one neighbour may be given as ``(2,)`` vectors
    (``offset`` ``(2,)``); it returns ``(2,)``.
    """
    offset = np.asarray(offset, dtype=float)
    if offset.ndim == 1:  # one robot, one neighbour, as printed in (7)-(9): (2,) vectors
        one = follower_acceleration(
            law,
            np.asarray(z)[None],
            np.asarray(z_dot)[None],
            np.asarray(z_pred)[None, None],
            np.asarray(z_pred_dot)[None, None],
            offset[None, None],
            gains,
            weight=None if weight is None else np.reshape(weight, (1, 1)),
            dm=dm,
            ddm=ddm,
            z_pred_ddot=None if z_pred_ddot is None else np.asarray(z_pred_ddot)[None, None],
        )
        return one[0]
    wn = normalised_weights(np.ones(offset.shape[:-1]) if weight is None else weight)
    zi = z[..., None, :]
    e = _average(wn, zi - z_pred - offset)
    if law == Law.ETA3:
        return ddm - gains.k1 * (z_dot - dm) - gains.k0 * e
    rel = _average(wn, z_dot[..., None, :] - z_pred_dot)  # z_i' - z*_i'
    if law == Law.ETA1:
        return ddm - gains.k1 * rel - gains.k0 * e
    if law == Law.ETA2:
        return _average(wn, z_pred_ddot) - gains.k1 * rel - gains.k0 * e
    raise InputError(f"controller.law must be one of eta1, eta2, eta3; got {law!r}")


def marching_acceleration(law: Law, info: LocalInfo, gains: Gains) -> np.ndarray:
    """Output acceleration demanded by the marching law for every robot in ``info``, ``(..., k, 2)``."""
    z, z_dot = output_position(info.state), output_velocity(info.state)
    m, dm, ddm = (
        np.asarray(a, float)[..., None, :] for a in (info.path_position, info.path_velocity, info.path_acceleration)
    )
    offset, weight, pos, vel, acc = info.neighbour_slots()
    with np.errstate(invalid="ignore"):
        lead = leader_acceleration(z, z_dot, m, dm, ddm, gains)
        follow = follower_acceleration(
            law, z, z_dot, pos, vel, offset, gains, weight=weight, dm=dm, ddm=ddm, z_pred_ddot=acc
        )
    return np.where(np.asarray(info.is_leader)[:, None], lead, follow)


#: the signals of :data:`REQUIRED_INFORMATION` that :func:`_check_required` checks, by law and role, in order
_CHECKED = {key: tuple(sorted(names - PARAMETERS)) for key, names in REQUIRED_INFORMATION.items()}


def _check_required(law: Law, info: LocalInfo, marching: np.ndarray) -> None:
    """Raise if a robot running the marching law lacks (has nan for) a signal its law needs."""
    leader = np.asarray(info.is_leader)
    _, weight, *pred = info.neighbour_slots()
    pred = dict(zip(("pred_position", "pred_velocity", "pred_acceleration"), pred, strict=True))
    used = None
    for role, rows in (("leader", leader), ("follower", ~leader)):
        users = marching & rows
        if not users.any():
            continue
        for name in _CHECKED[(law, role)]:
            value = np.asarray(pred[name] if name in pred else getattr(info, name), dtype=float)
            if not np.isnan(value).any():  # the common case: nothing is missing (the reference's step loop)
                continue
            if used is None:
                used = weight > 0  # (k, d): the neighbour slots that exist
            if name.startswith("pred_"):
                missing = np.any(np.any(np.isnan(value), axis=-1) & used, axis=-1) & users
            else:
                missing = np.any(np.isnan(value)) & users
            if np.any(missing):
                raise InputError(f"law {law} needs {name} for every {role} in the marching mode; it is missing (nan)")


def control_from_info(
    law: Law,
    info: LocalInfo,
    mode: np.ndarray,
    gains: Gains,
    commutation: Commutation,
    reference: HeadingReference | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Inputs ``[u, w]`` and realised output accelerations ``z''`` for robots in ``info``.

    ``mode`` (``(..., k)``, :class:`~unimarch.model.switching.Mode`) selects per robot between the marching
    law ``A^{-1} a`` and eta4. Returns ``(inputs, accel)``, each ``(..., k, 2)``; ``accel`` is what a
    follower running eta2 receives as its neighbour's ``z''``. ``reference``: eq. (17) of ``info``'s path
    terms where the caller has it (:func:`~unimarch.model.switching.heading_reference`; computed here
    otherwise), e.g. once for all the stages of a formation at one instant.
    """
    from .unicycle import apply_decoupling

    mode = np.asarray(mode)
    marching = mode == Mode.MARCHING
    _check_required(law, info, marching)
    a = marching_acceleration(law, info, gains)
    ref = reference
    if ref is None:
        ref = heading_reference(info.path_velocity, info.path_acceleration, commutation.theta_reading)
    eta4 = eta4_input(info.state, ref, gains.q0, commutation)
    with np.errstate(divide="ignore", invalid="ignore"):
        march = apply_decoupling_inverse(info.state, a)
    inputs = np.where(marching[..., None], march, eta4)
    accel = np.where(marching[..., None], a, apply_decoupling(info.state, eta4))
    return inputs, accel
