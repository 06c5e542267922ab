"""The closed loop's law pieces, one compiled copy each, inlined into every kernel family.

Each piece is a scalar function of one robot (``@inline``: numba copies it into its caller before
typing, so it costs no call and a loop over robots or runs that calls it still vectorises). They compute
what :mod:`unimarch.model.laws` and :mod:`unimarch.model.switching` compute over arrays, with the same
floating-point operations in the same order, so the kernels agree with the numpy reference to rounding.
Pairs such as a position or a velocity are tuples ``(x, y)``. The scalar kernels' field calls the
marching law and the inputs compiled once instead (:mod:`unimarch.sim.kernels.scalar`; LLVM inlines
them), which spares numba copying them into each of RK4's four stages (compile time).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .cache import inline
from .layout import (
    BOUND,
    C0,
    C1,
    DDM_X,
    DDM_Y,
    DM_X,
    DM_Y,
    ETA2,
    ETA3,
    ETA4,
    FF_THETA,
    FF_XI,
    K0,
    K1,
    M_X,
    M_Y,
    MARCHING,
    Q0,
    THETA_D,
    XI_D,
)

__all__ = [
    "POS",
    "VEL",
    "ACC",
    "SIGNAL_COLUMNS",
    "neighbour_terms",
    "PathPoint",
    "LawGains",
    "path_point",
    "run_gains",
    "lane_gains",
    "wrap_angle",
    "decoupling",
    "decoupling_inverse",
    "marching_acceleration",
    "eta4_inputs",
    "robot_inputs",
    "next_mode",
    "out_of_bound",
    "first_robot_out",
]

_TWO_PI = 2.0 * math.pi
# 2 pi = _TWO_PI_HI + _TWO_PI_LO exactly; the head has 26 significant bits, so q * _TWO_PI_HI (and
# q * _TWO_PI_LO) are exact for whole numbers |q| < 2**26
_TWO_PI_HI = 6.283185243606567
_TWO_PI_LO = _TWO_PI - _TWO_PI_HI


#: columns of a neighbour's signal row: position, velocity, realised acceleration
POS, VEL, ACC = 0, 2, 4
SIGNAL_COLUMNS = 6


@inline
def neighbour_terms(z, v, sig, offset, weight):
    """``(<z - z_j - c_j>, <z' - z_j'>, <z_j''>)`` over the ``d`` rows of ``sig`` (``(d, SIGNAL_COLUMNS)``).

    ``offset`` ``(d, 2)``, ``weight`` ``(d,)``; ``W_j = w_j / sum w`` and slots with ``W_j = 0`` skipped (even
    nan), as :func:`unimarch.model.laws.normalised_weights` and ``_average`` (one neighbour: ``W z``, no skip).
    """
    d = weight.shape[0]
    total = 0.0
    for j in range(d):
        total += weight[j]
    ex = ey = rx = ry = ax = ay = 0.0
    for j in range(d):
        wn = weight[j] / total if total > 0.0 else 0.0
        if d == 1 or wn > 0.0:
            ex += wn * ((z[0] - sig[j, POS]) - offset[j, 0])
            ey += wn * ((z[1] - sig[j, POS + 1]) - offset[j, 1])
            rx += wn * (v[0] - sig[j, VEL])
            ry += wn * (v[1] - sig[j, VEL + 1])
            ax += wn * sig[j, ACC]
            ay += wn * sig[j, ACC + 1]
    return (ex, ey), (rx, ry), (ax, ay)


class PathPoint(NamedTuple):
    """One row of the path table: m, m', m'' and eq. (17)'s h_d with the feed-forward of (15)."""

    m_x: float
    m_y: float
    dm_x: float
    dm_y: float
    ddm_x: float
    ddm_y: float
    xi_d: float
    theta_d: float
    ff_xi: float
    ff_theta: float


class LawGains(NamedTuple):
    """The gains of eqs. (7)-(9) (followers ``k0, k1``, leader ``c0, c1``) and of (15) (``q0``)."""

    k0: float
    k1: float
    c0: float
    c1: float
    q0: float


@inline
def path_point(tab, row):
    """Row ``row`` of the path table ``tab`` (columns of :mod:`.layout`)."""
    return PathPoint(
        tab[row, M_X],
        tab[row, M_Y],
        tab[row, DM_X],
        tab[row, DM_Y],
        tab[row, DDM_X],
        tab[row, DDM_Y],
        tab[row, XI_D],
        tab[row, THETA_D],
        tab[row, FF_XI],
        tab[row, FF_THETA],
    )


@inline
def run_gains(g):
    """The gains of one run from its gains row ``g`` (``(GAIN_COLUMNS,)``)."""
    return LawGains(g[K0], g[K1], g[C0], g[C1], g[Q0])


@inline
def lane_gains(g, b):
    """The gains of lane ``b`` of a block, ``g`` ``(GAIN_COLUMNS, B)``."""
    return LawGains(g[K0, b], g[K1, b], g[C0, b], g[C1, b], g[Q0, b])


@inline
def wrap_angle(angle):
    """``pi - mod(pi - angle, 2 pi)`` in (-pi, pi], equal to the bit to :func:`unimarch.model.switching.wrap_angle`.

    numpy's float ``mod`` is ``fmod`` (exact) plus ``2 pi`` where that is negative, one rounding in all;
    here the same exact remainder ``a - q 2pi`` comes from the split ``2 pi`` (both products exact,
    the first difference exact by Sterbenz's lemma), without ``fmod``, whose libm call would keep a loop
    from vectorising. Valid for |angle| < 4e8 rad (the divergence bound keeps states far inside).
    """
    a = math.pi - angle
    q = np.floor(a / _TWO_PI)
    r = (a - q * _TWO_PI_HI) - q * _TWO_PI_LO
    r = a + _TWO_PI if q == -1.0 else r  # there the first difference would round; a + 2 pi is numpy's
    q1 = q - 1.0  # where a / 2pi rounded up to a whole number, q is one too large: r < 0
    r1 = (a - q1 * _TWO_PI_HI) - q1 * _TWO_PI_LO
    r1 = a + _TWO_PI if q1 == -1.0 else r1
    return math.pi - (r1 if r < 0.0 else r)


@inline
def decoupling(c, s, xi, u, w):
    """Output acceleration ``z'' = A(theta, xi) [u, w]`` (eq. 4); ``c, s`` = cos, sin theta."""
    return c * u - xi * s * w, s * u + xi * c * w


@inline
def decoupling_inverse(c, s, xi, a):
    """Inputs ``[u, w] = A^{-1}(theta, xi) a`` that realise ``z'' = a`` (eq. 4); ``w`` is nan at ``xi = 0``."""
    w = (c * a[1] - s * a[0]) / xi
    return c * a[0] + s * a[1], (w if xi != 0.0 else np.nan)


@inline
def _bracket(base, v, ref, e, gain_v, gain_p):
    return base - gain_v * (v - ref) - gain_p * e


@inline
def marching_acceleration(law, leader, z, v, zp, vp, ap, offset, pt, gains):
    """``z''`` demanded by the marching laws (7)-(9) (:func:`unimarch.model.laws.leader_acceleration`, ...).

    ``z, v``: the robot's position and velocity; ``zp, vp, ap``: its parent's position, velocity and
    realised ``z''`` (eta2), ``offset`` its ``c_i`` (a ``leader`` reads none of these four)::

        leader:   m''  - c1 (z' - m')   - c0 (z - m)
        eta1 (7): m''  - k1 (z' - z_p') - k0 (z - z_p - c)
        eta2 (8): z_p''- k1 (z' - z_p') - k0 (z - z_p - c)
        eta3 (9): m''  - k1 (z' - m')   - k0 (z - z_p - c)
    """
    # a follower's terms, then the leader's where this robot leads (selects, no branch: loops over
    # robots stay vectorisable)
    base_x = pt.ddm_x if leader or law != ETA2 else ap[0]
    base_y = pt.ddm_y if leader or law != ETA2 else ap[1]
    ref_x = pt.dm_x if leader or law == ETA3 else vp[0]
    ref_y = pt.dm_y if leader or law == ETA3 else vp[1]
    ex = z[0] - pt.m_x if leader else z[0] - zp[0] - offset[0]
    ey = z[1] - pt.m_y if leader else z[1] - zp[1] - offset[1]
    gain_v = gains.c1 if leader else gains.k1
    gain_p = gains.c0 if leader else gains.k0
    return (_bracket(base_x, v[0], ref_x, ex, gain_v, gain_p), _bracket(base_y, v[1], ref_y, ey, gain_v, gain_p))


@inline
def eta4_inputs(xi, theta, pt, q0, raw):
    """Eq. (15): ``[u, w] = ff - q0 (h - h_d)``, the heading error wrapped unless ``raw``.

    As :func:`unimarch.model.switching.eta4_input`; ``ff`` is ``h_d'`` or ``h_d`` (the table's reading).
    """
    e = theta - pt.theta_d
    e = e if raw else wrap_angle(e)
    return pt.ff_xi - q0 * (xi - pt.xi_d), pt.ff_theta - q0 * e


@inline
def robot_inputs(mode, c, s, xi, theta, a, pt, q0, raw):
    """The robot's inputs ``(u, w)`` and realised ``z''`` under its mode: the marching law ``A^{-1} a``, or eta4."""
    if mode == ETA4:
        u, w = eta4_inputs(xi, theta, pt, q0, raw)
        ax, ay = decoupling(c, s, xi, u, w)
        return u, w, ax, ay
    u, w = decoupling_inverse(c, s, xi, a)
    return u, w, a[0], a[1]


@inline
def next_mode(mode, xi, delta, delta_exit):
    """Rule (16) with hysteresis: enter eta4 where ``|xi| < delta``, leave where ``|xi| >= delta_exit``."""
    speed = abs(xi)
    enter = (mode == MARCHING) & (speed < delta)
    leave = (mode == ETA4) & (speed >= delta_exit)
    return ETA4 if enter else (MARCHING if leave else mode)


@inline
def out_of_bound(value):
    """1 where a state component is non-finite or at or beyond the divergence bound, else 0."""
    return 0 if abs(value) < BOUND else 1


@inline
def first_robot_out(state):
    """The first robot (row of ``state``, ``(n, 4)``, any strides) with a component out of bounds, else -1."""
    for k in range(state.shape[0]):
        out = 0
        for c in range(state.shape[1]):
            out += out_of_bound(state[k, c])
        if out:
            return k
    return -1
