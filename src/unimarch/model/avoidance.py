"""Optional inter-robot collision avoidance: a repulsive vector field of the unstable-focus type.

The paper's laws (7)-(9) keep no distance between robots. With an :class:`Avoidance` the controller adds to
each marching robot's output acceleration ``a_i`` (the bracket of eqs. 7-9) a term from every robot ``j``
within the detection radius ``R``::

    z_i'' = a_i + sum_{j != i} f(z_i - z_j, z_i' - z_j')

    f(r, v) = sigma(rho) [ (k_r (R - d) + kappa c^2) / (rho - d) n  +  k_t J n ]     for d < rho < R
            = 0                                                                       for rho >= R

with ``rho = |r|``, ``n = r / rho`` (from robot j to robot i), ``J`` the rotation by +90 degrees,
``c = max(0, -n . v)`` the closing speed, ``d`` the safety distance and the quintic smoothstep
``sigma(rho) = S((R - rho) / (R - d))``, ``S(s) = 10 s^3 - 15 s^4 + 6 s^5`` (0 at R, 1 at d, C^2).

Which parts are whose
---------------------
The *family* is that of Aranda-Bricaire's group (Flores-Resendiz et al. 2015; Robotica 2019;
Santiaguillo-Salinas & Aranda-Bricaire 2017; Flores-Resendiz, Aviles & Aranda-Bricaire 2023; Aranda-Bricaire
& Gonzalez-Sierra 2023): a repulsive field with an unstable focus structure, centred on every other agent
within a radius, that turns the agents round each other (counter-clockwise) instead of only pushing them
apart, which their abstracts credit with ruling out undesired equilibria. Their fields set the velocities of
first-order agents, or act on second-order agents with bounded (saturated) attractive laws. Their equations
could not be retrieved: the equation above is **ours**, an adaptation to the paper's accelerations z'' = a
and unbounded linear laws. ``docs/avoidance.md`` has the references, what was and was not checked against
them, and what the field guarantees.

What a robot needs
------------------
Only what it can sense: the positions and velocities of the robots within ``R`` (no formation link,
no mode of the other robot). A robot in eta4 (``|xi| < delta``, eq. 16) is driven by eq. (15), not by
``a_i``, and near ``xi = 0`` no input realises a sideways acceleration: it applies only the part of the term
along its heading, through ``u`` (:func:`avoidance_inputs`). It is not protected: :func:`encounters` finds
the times a pair is within ``R`` while one of them is in eta4. Under eta2 a robot sends its follower the
marching law's acceleration ``a_i`` without its own avoidance term, so a manoeuvre is not copied down the
formation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import validate
from ..errors import InputError
from .formation import Formation, paper_number
from .switching import Mode
from .unicycle import apply_decoupling_inverse, output_position, output_velocity

__all__ = [
    "Avoidance",
    "GAP_FLOOR",
    "smoothstep",
    "pair_acceleration",
    "avoidance_acceleration",
    "neighbour_acceleration",
    "avoidance_inputs",
    "closest_desired_distance",
    "encounters",
]

#: Inside the safety distance, where the field is undefined (a sampled or fixed-step run can land there), the
#: code uses its value at ``rho - d = GAP_FLOOR (R - d)``: finite, pushing apart; :func:`encounters` reports it.
GAP_FLOOR = 1e-3
#: Robot pairs x batch points per vectorised chunk (memory bound of the all-pairs computation).
_CHUNK_PAIRS = 1_000_000


@dataclass(frozen=True, kw_only=True)
class Avoidance:
    """Parameters of the repulsive field (see the module docstring for the equation).

    Parameters
    ----------
    detection_radius : float
        ``R`` (m): robots farther apart than this do not affect each other. Must not exceed the smallest
        desired distance between two robots of the formation, or the term stays active at the target
        (checked by :class:`~unimarch.model.controller.GroupController`).
    safety_distance : float
        ``d`` (m), ``0 < d < R``: the distance (centre to centre) the field keeps between two robots.
    radial_gain : float
        ``k_r`` (m/s^2, > 0): the barrier ``sigma k_r (R - d) / (rho - d)``, which is ``k_r`` at mid-band
        and grows without bound toward ``d``.
    tangential_gain : float
        ``k_t`` (m/s^2): the focus part; ``k_t > 0`` turns ``z_i - z_j`` counter-clockwise (in a head-on
        meeting each robot veers to its right). ``0`` leaves a purely radial field, which can deadlock.
    braking_gain : float
        ``kappa`` (>= 0, dimensionless): braking ``kappa c^2 / (rho - d)`` on the closing speed ``c``.

    Raises
    ------
    InputError
        A radius, distance or radial gain not > 0, ``d >= R``, a non-finite tangential gain, a negative braking
        gain.
    """

    detection_radius: float
    safety_distance: float
    radial_gain: float
    tangential_gain: float
    braking_gain: float = 1.0

    def __post_init__(self) -> None:
        R = validate.positive("avoidance.detection_radius", self.detection_radius)
        d = validate.positive("avoidance.safety_distance", self.safety_distance)
        if d >= R:
            raise InputError(
                f"avoidance.safety_distance must be < avoidance.detection_radius = {R:g} m (the "
                f"field acts between the two); got {self.safety_distance!r}"
            )
        validate.positive("avoidance.radial_gain", self.radial_gain, "the barrier that keeps the safety distance")
        validate.finite("avoidance.tangential_gain", self.tangential_gain)
        validate.non_negative("avoidance.braking_gain", self.braking_gain)
        for name in ("detection_radius", "safety_distance", "radial_gain", "tangential_gain", "braking_gain"):
            object.__setattr__(self, name, float(getattr(self, name)))

    @property
    def band(self) -> float:
        """``R - d`` (m), the width of the band in which the field acts."""
        return self.detection_radius - self.safety_distance

    def check_formation(self, formation: Formation) -> None:
        """Refuse a detection radius larger than the smallest desired distance between two robots.

        Parameters
        ----------
        formation : Formation
            The formation the field will act in (its slots at zero error).

        Raises
        ------
        InputError
            ``detection_radius`` exceeds that distance: the field would stay active at the target and the
            formation errors (6) could not reach zero. The message gives the largest radius that fits.
        """
        closest = closest_desired_distance(formation)
        if closest is None or self.detection_radius <= closest[0]:
            return
        dist, i, j = closest
        raise InputError(
            f"avoidance.detection_radius = {self.detection_radius:g} m exceeds the smallest desired distance "
            f"in the formation, {dist:.4g} m (R{paper_number(i)}-R{paper_number(j)}): the field would stay "
            f"active at the target and the formation error could not reach zero; set "
            f"avoidance.detection_radius <= {math.floor(dist * 1e4) / 1e4:g}"
        )


def smoothstep(s: np.ndarray) -> np.ndarray:
    """``S(s) = 10 s^3 - 15 s^4 + 6 s^5`` on ``[0, 1]`` (clipped outside): 0 and 1 at the ends, where its
    first and second derivatives vanish."""
    s = np.clip(s, 0.0, 1.0)
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


def pair_acceleration(r: np.ndarray, v: np.ndarray, params: Avoidance) -> np.ndarray:
    """The field ``f(r, v)`` on robot i from robot j, with ``r = z_i - z_j`` and ``v = z_i' - z_j'``.

    Shapes ``(..., 2)`` broadcast; ``f(-r, -v) = -f(r, v)``. ``r = 0`` (the robot itself) gives 0.
    """
    r = np.asarray(r, dtype=float)
    v = np.asarray(v, dtype=float)
    R, d = params.detection_radius, params.safety_distance
    rho = np.sqrt(np.sum(r * r, axis=-1))
    near = (rho < R) & (rho > 0.0)
    safe_rho = np.where(near, rho, R)
    n = np.where(near[..., None], r / safe_rho[..., None], 0.0)
    sigma = smoothstep((R - safe_rho) / params.band)
    gap = safe_rho - d
    gap = np.where(gap > 0.0, gap, GAP_FLOOR * params.band)
    closing = np.maximum(0.0, -np.sum(n * v, axis=-1))
    radial = (params.radial_gain * params.band + params.braking_gain * closing * closing) / gap
    tangent = np.stack([-n[..., 1], n[..., 0]], axis=-1)
    return sigma[..., None] * (radial[..., None] * n + params.tangential_gain * tangent)


def avoidance_acceleration(z: np.ndarray, z_dot: np.ndarray, params: Avoidance) -> np.ndarray:
    """``sum_{j != i} f(z_i - z_j, z_i' - z_j')`` for every robot, ``(..., n, 2)``.

    ``z`` and ``z_dot`` are ``(..., n, 2)`` (robot axis ``-2``, leading axes a batch). All pairs are
    evaluated; robots farther apart than the detection radius contribute exactly 0.
    """
    z = np.asarray(z, dtype=float)
    z_dot = np.asarray(z_dot, dtype=float)
    shape = np.broadcast_shapes(z.shape, z_dot.shape)
    n = shape[-2]
    flat_z = np.broadcast_to(z, shape).reshape(-1, n, 2)
    flat_v = np.broadcast_to(z_dot, shape).reshape(-1, n, 2)
    out = np.empty(flat_z.shape)
    step = max(1, _CHUNK_PAIRS // (n * n))
    for a in range(0, flat_z.shape[0], step):
        zz, vv = flat_z[a : a + step], flat_v[a : a + step]
        f = pair_acceleration(zz[:, :, None, :] - zz[:, None, :, :], vv[:, :, None, :] - vv[:, None, :, :], params)
        out[a : a + step] = f.sum(axis=2)
    return out.reshape(shape)


def neighbour_acceleration(z, z_dot, near_positions, near_velocities, params: Avoidance) -> np.ndarray:
    """One robot's term ``(2,)`` from the positions and velocities ``(m, 2)`` of the robots it senses."""
    near_positions = np.asarray(near_positions, dtype=float).reshape(-1, 2)
    near_velocities = np.asarray(near_velocities, dtype=float).reshape(-1, 2)
    if near_positions.shape != near_velocities.shape:
        raise InputError(
            f"near_positions and near_velocities must list the same robots; got "
            f"{near_positions.shape[0]} positions and {near_velocities.shape[0]} velocities"
        )
    f = pair_acceleration(np.asarray(z, float) - near_positions, np.asarray(z_dot, float) - near_velocities, params)
    return f.sum(axis=0)


def avoidance_inputs(state: np.ndarray, mode: np.ndarray, params: Avoidance) -> np.ndarray:
    """What the term adds to the inputs ``[u, w]`` of every robot, ``(..., n, 2)``.

    Marching robots add ``A^{-1}(theta, xi) f = [h . f, (J h . f) / xi]`` with ``h = [cos theta, sin theta]``
    (``A^{-1}`` is linear: the marching law itself is untouched), so ``z''`` gains exactly ``f``. Robots in
    eta4 add only ``u += h . f``: the part of ``f`` along their heading, which needs no turning; the part
    across it would need ``w ~ 1 / xi``, unbounded at rest, and eq. (15)'s ``w`` (Theorem 2) is kept.
    """
    state = np.asarray(state, dtype=float)
    f = avoidance_acceleration(output_position(state), output_velocity(state), params)
    marching = np.asarray(mode) == Mode.MARCHING
    with np.errstate(divide="ignore", invalid="ignore"):
        extra = apply_decoupling_inverse(state, f)
    extra[..., 1] = np.where(marching, extra[..., 1], 0.0)
    return extra


def closest_desired_distance(formation: Formation) -> tuple[float, int, int] | None:
    """The smallest distance between two robots' slots when the formation is exact, and which two
    (array indices); None for a single robot."""
    slots = formation.slots()
    if formation.n < 2:
        return None
    i, j = np.triu_indices(formation.n, 1)
    dist = np.hypot(*(slots[i] - slots[j]).T)
    k = int(np.argmin(dist))
    return float(dist[k]), int(i[k]), int(j[k])


def encounters(t: np.ndarray, z: np.ndarray, modes: np.ndarray, params: Avoidance) -> list[str]:
    """What a run with avoidance should tell its user: pairs closer than the safety distance, and pairs
    within the detection radius while one of them was in eta4 (where only the term's part along the
    heading acts).

    ``t (T,)``, positions ``z (T, n, 2)`` and modes ``(T, n)`` of a run's output grid; one line per finding.
    """
    t = np.asarray(t, dtype=float)
    z = np.asarray(z, dtype=float)
    T, n = z.shape[:2]
    if n < 2 or T == 0:
        return []
    i, j = np.triu_indices(n, 1)
    dt = np.gradient(t) if T > 1 else np.zeros(1)
    eta4 = np.asarray(modes) == Mode.ETA4
    inside = np.full(i.size, np.inf)
    inside_t = np.zeros(i.size)
    exposed = np.zeros(i.size)
    step = max(1, _CHUNK_PAIRS // i.size)
    for a in range(0, T, step):
        dist = np.hypot(*np.moveaxis(z[a : a + step, i] - z[a : a + step, j], -1, 0))  # (chunk, pairs)
        k = np.argmin(dist, axis=0)
        better = dist[k, np.arange(i.size)] < inside
        inside = np.where(better, dist[k, np.arange(i.size)], inside)
        inside_t = np.where(better, t[a + k], inside_t)
        unprotected = (dist < params.detection_radius) & (eta4[a : a + step, i] | eta4[a : a + step, j])
        exposed += np.sum(unprotected * dt[a : a + step, None], axis=0)
    notes = []
    for p in np.flatnonzero(inside < params.safety_distance):
        notes.append(
            f"avoidance: R{paper_number(int(i[p]))}-R{paper_number(int(j[p]))} came {inside[p]:.4g} m "
            f"apart at t = {inside_t[p]:.4g} s, inside avoidance.safety_distance = "
            f"{params.safety_distance:g} m (nothing guarantees d with sampling, fixed steps, noise or "
            "a robot in eta4)"
        )
    for p in np.flatnonzero(exposed > 0):
        notes.append(
            f"avoidance: R{paper_number(int(i[p]))}-R{paper_number(int(j[p]))} were within "
            f"avoidance.detection_radius for {exposed[p]:.3g} s while one of them was in eta4, where "
            "only the field's part along the heading acts (not protected)"
        )
    return notes
