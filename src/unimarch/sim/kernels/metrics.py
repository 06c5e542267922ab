"""What the kernels accumulate at every metric point: the formation error (6), J, the peaks, the proximity.

The metric points are the reference's :class:`~unimarch.sim.result.MetricSamples` (every RK4 step; 10
points per control period of the sampled-data loop, the inputs held), never the output grid, so
``output_dt`` changes what is recorded and not the metrics. Each piece is one compiled copy shared by
every family; the families differ only in how they lay out robots and lanes.

The run's figures (:func:`metric_point`) are what :func:`unimarch.sim.metrics.compute_metrics` and
:func:`unimarch.sim.proximity.proximity_summary` compute from the samples: J by the trapezoidal rule
(``sum(trapezoid_weights(t) * f)`` summed interval by interval), the largest and the final error, the 2 %
settling time, the closest approach (first time of the smallest distance), the time closer than the
contact distance (the trapezoid weights of the points in contact) and the first contact. The settling
time needs the peak of the whole run, yet it is exact online: the peak's own point is outside the band
``f > 0.02 peak``, so the last point outside the final band is either that point or a later one, tested
against the final peak when it comes.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .cache import compiled, inline
from .layout import (
    CONTACT_PAIR_I,
    CONTACT_PAIR_J,
    CONTACT_TIME,
    FINAL_ERROR,
    FIRST_CONTACT_T,
    J_INTEGRAL,
    LAST_F,
    LAST_T,
    LAST_TOUCH,
    MAX_ERROR,
    MIN_DISTANCE,
    MIN_DISTANCE_T,
    MIN_PAIR_I,
    MIN_PAIR_J,
    PEAK_ABS_U,
    PEAK_ABS_W,
    PEAK_ABS_XI,
    PEAK_WHEEL_LEFT,
    PEAK_WHEEL_RIGHT,
    SETTLING_FRACTION,
    SETTLING_TIME,
    X,
    Y,
)

__all__ = [
    "squared_error",
    "trapezoid",
    "peak",
    "rim_speeds",
    "robot_peaks",
    "squared_distance",
    "closer",
    "closest_pair_rows",
    "closest_pair_swept",
    "closest_pair_sorted",
    "nearest_pair",
    "BOUND_MARGIN",
    "SWEEP_FROM",
    "Sweep",
    "sweep_flag",
    "new_sweep",
    "rows_nearest_pair",
    "proximity_floor",
    "robot_orders",
    "metric_point",
]


@inline
def squared_error(z, leader, zp, offset, pt):
    """``|e_i|^2`` of eq. (6): ``e = z - m`` for the leader, ``z - (z_p + c)`` for a follower."""
    ex = z[0] - (pt.m_x if leader else zp[0] + offset[0])
    ey = z[1] - (pt.m_y if leader else zp[1] + offset[1])
    return ex * ex + ey * ey


@inline
def trapezoid(t0, f0, t1, f1):
    """The trapezoidal rule's term for ``f`` from ``t0`` to ``t1``."""
    return (t1 - t0) * (f1 + f0) / 2.0


@inline
def peak(old, value):
    """The running maximum of ``|value|``."""
    a = abs(value)
    return old if a <= old else a


@inline
def rim_speeds(xi, w, half_axle):
    """Right and left wheels' rim speeds ``xi +- w L/2``: the wheel speeds of
    :func:`unimarch.model.unicycle.wheel_speeds` times the wheel radius ``r``."""
    return xi + w * half_axle, xi - w * half_axle


@inline
def robot_peaks(metrics, k, b, u, w, xi, half_axle):
    """Robot ``k``, lane ``b`` of ``metrics`` ``(ROBOT_METRICS, n, lanes)``: the peaks of |u|, |w|, |xi| and
    of the wheels' rim speeds (:func:`rim_speeds`).

    The peak wheel speed is the peak rim speed over ``r``, divided once when the run is done
    (:func:`unimarch.sim.batch.wheel_speed_peaks`), not at every point: rounding is monotonic, so
    ``max_t fl(|a_t| / r) = fl(max_t |a_t| / r)`` for ``r > 0`` (the same floats; a NaN stays where it was),
    and the two divisions a robot and point cost ~4 % of a paper-4.1 run."""
    right, left = rim_speeds(xi, w, half_axle)
    metrics[PEAK_ABS_U, k, b] = peak(metrics[PEAK_ABS_U, k, b], u)
    metrics[PEAK_ABS_W, k, b] = peak(metrics[PEAK_ABS_W, k, b], w)
    metrics[PEAK_ABS_XI, k, b] = peak(metrics[PEAK_ABS_XI, k, b], xi)
    metrics[PEAK_WHEEL_RIGHT, k, b] = peak(metrics[PEAK_WHEEL_RIGHT, k, b], right)
    metrics[PEAK_WHEEL_LEFT, k, b] = peak(metrics[PEAK_WHEEL_LEFT, k, b], left)


@inline
def squared_distance(xi, yi, xj, yj):
    """``|z_i - z_j|^2`` (robot ``i`` before ``j``, as :func:`unimarch.sim.proximity.closest_pairs`)."""
    dx = xi - xj
    dy = yi - yj
    return dx * dx + dy * dy


@inline
def closer(d2, i, j, best, bi, bj):
    """Pair ``(i, j)``, ``i < j``, at ``d2`` beats the best so far: nearer, or as near and first in the
    reference's pair order (``numpy.triu_indices``, whose ``argmin`` takes the first)."""
    return d2 < best or (d2 == best and (i < bi or (i == bi and j < bj)))


@inline
def closest_pair_rows(s):
    """``(d^2, i, j)`` of the closest two robots of ``s`` ``(n, 4)`` (``(inf, -1, -1)`` for one robot).

    All pairs, O(n^2) per point: the scalar kernels below :data:`SWEEP_FROM` robots and the SIMD
    blocks (batches of small formations); pairs in the reference's order, the first of equal ones kept.
    """
    best = np.inf
    bi = -1
    bj = -1
    for i in range(s.shape[0]):
        for j in range(i + 1, s.shape[0]):
            d2 = squared_distance(s[i, X], s[i, Y], s[j, X], s[j, Y])
            if d2 < best:
                best = d2
                bi = i
                bj = j
    return best, bi, bj


@inline
def closest_pair_swept(pos, order):
    """``(d^2, i, j)`` of the closest two robots at positions ``pos`` (rows ``X`` and ``Y``, robots along
    the columns: a robot-lane state ``(4, n)`` or an ``(2, n)`` array): a sweep along the wider axis.

    ``order`` ``(2, n)`` holds the robots sorted by x (row ``X``) and by y (row ``Y``); the row swept is sorted
    here by insertion (O(n) for the previous point's order: robots move little in a step), the other is
    left as it was. Along the axis of the larger spread, a robot is compared with the next ones until
    their gap alone exceeds the best distance (``gap^2 <= d^2`` for the same floats, so no nearer pair
    is skipped and equal ones are seen): O(n) per point for a formation spread along either axis, O(n^2)
    at worst (robots bunched across the sweep axis). Ties resolved as :func:`closest_pair_rows` does
    (:func:`closer`), so both give the same pair. Scalar indexing only (no views, no calls): inlined into
    a step loop it leaves no reference counting there.
    """
    n = pos.shape[1]
    if n < 2:
        return np.inf, -1, -1
    lo_x = pos[X, 0]
    hi_x = lo_x
    lo_y = pos[Y, 0]
    hi_y = lo_y
    for i in range(n):
        lo_x = min(lo_x, pos[X, i])
        hi_x = max(hi_x, pos[X, i])
        lo_y = min(lo_y, pos[Y, i])
        hi_y = max(hi_y, pos[Y, i])
    ax = Y if hi_y - lo_y > hi_x - lo_x else X
    for a in range(1, n):
        r = order[ax, a]
        v = pos[ax, r]
        b = a - 1
        while b >= 0 and pos[ax, order[ax, b]] > v:
            order[ax, b + 1] = order[ax, b]
            b -= 1
        order[ax, b + 1] = r
    best = np.inf
    bi = n
    bj = n
    for a in range(n):
        p = order[ax, a]
        kp = pos[ax, p]
        for c in range(a + 1, n):
            q = order[ax, c]
            gap = pos[ax, q] - kp
            if gap * gap > best:
                break
            i = min(p, q)
            j = max(p, q)
            d2 = squared_distance(pos[X, i], pos[Y, i], pos[X, j], pos[Y, j])
            if closer(d2, i, j, best, bi, bj):
                best = d2
                bi = i
                bj = j
    if bi == n:  # only nan distances
        return np.nan, -1, -1
    return best, bi, bj


@compiled
def closest_pair_sorted(pos, order):
    """:func:`closest_pair_swept` as a function of its own (for tests and callers outside a step loop)."""
    return closest_pair_swept(pos, order)


@inline
def robot_orders(n):
    """Two rows of ``range(n)``: :func:`closest_pair_swept`'s orders by x and by y before the first sort."""
    order = np.empty((2, n), dtype=np.int64)
    for k in range(n):
        order[0, k] = k
        order[1, k] = k
    return order


#: relative and absolute margins of :func:`nearest_pair`'s lower bound, far beyond the rounding of the
#: distances it bounds (a few ulp)
BOUND_MARGIN = 1e-9


@inline
def nearest_pair(pos, pos0, order, near, floor):
    """The closest pair ``(d^2, i, j)`` at positions ``pos`` (rows ``X``, ``Y``), or a lower bound where it cannot
    matter: for the metrics (:func:`metric_point`) a point's distance counts only when it is below the
    closest approach so far or the contact distance; ``floor`` is the larger of the two (``inf``: always
    exact, e.g. at the first point or where the distances are recorded).

    ``near[0]`` is the distance found at the last exact point and ``pos0`` the positions there; no pair
    is closer now than ``near[0] - 2 max_i |z_i - z_i0|`` (each robot moved at most that far). Where that
    bound is above ``floor`` (with :data:`BOUND_MARGIN`), it is returned as ``(bound^2, -1, -1)`` without a
    sweep, which changes none of the metrics; otherwise :func:`closest_pair_swept` runs and ``near``,
    ``pos0`` are updated. The bound costs one vectorised pass over the robots instead of a sort and a sweep.
    """
    n = pos.shape[1]
    moved2 = 0.0
    for i in range(n):
        dx = pos[X, i] - pos0[X, i]
        dy = pos[Y, i] - pos0[Y, i]
        d = dx * dx + dy * dy
        moved2 = moved2 if d <= moved2 else d  # nan propagates: then no bound
    bound = near[0] - 2.0 * math.sqrt(moved2) * (1.0 + BOUND_MARGIN)
    if bound > floor * (1.0 + BOUND_MARGIN) + BOUND_MARGIN:
        return bound * bound, -1, -1
    d2, i, j = closest_pair_swept(pos, order)
    near[0] = math.sqrt(d2)
    for c in range(n):
        pos0[X, c] = pos[X, c]
        pos0[Y, c] = pos[Y, c]
    return d2, i, j


# nearest_pair once more as a compiled function, called (not inlined) by the scalar kernels' metric points:
# from SWEEP_FROM robots a call per point is small beside the sweep, and inlined at every metric-point call
# site it cost its kernel ~9 CPU-s of compile (sampled_run_swept: 21.9 -> 13.0 s; docs/performance.md)
_nearest_pair_call = compiled(nearest_pair.py_func)


#: from this many robots the scalar kernels find the closest pair by :func:`nearest_pair` (sweep and bound),
#: below it by all pairs (:func:`closest_pair_rows`)
SWEEP_FROM = 24


class Sweep(NamedTuple):
    """:func:`nearest_pair`'s arrays in a scalar kernel: the positions ``(2, n)`` (copied from the state),
    the positions, orders ``(2, n)`` and distance ``(1,)`` at its last exact point."""

    pos: np.ndarray
    pos0: np.ndarray
    order: np.ndarray
    near: np.ndarray


def sweep_flag(n: int) -> bool:
    """Whether the scalar kernels find the closest pair of ``n`` robots by :func:`nearest_pair` (the
    ``*_swept`` kernels, from :data:`SWEEP_FROM` robots) rather than by all pairs."""
    return n >= SWEEP_FROM


@inline
def new_sweep(n):
    """A :class:`Sweep` for ``n`` robots."""
    return Sweep(np.empty((2, n)), np.zeros((2, n)), robot_orders(n), np.full(1, np.nan))


@inline
def rows_nearest_pair(s, sweep, run, contact, first, exact):
    """:func:`nearest_pair` at a scalar kernel's state ``s`` ``(n, 4)`` (robots along the rows), on a copy of
    the positions in ``sweep.pos`` (not the view ``s.T``: no reference counts in the step loop); ``exact``
    where the distances are recorded, else a bound where it changes no metric (:func:`proximity_floor` of
    ``run``, ``contact``, ``first``)."""
    pos = sweep.pos
    for k in range(s.shape[0]):
        pos[X, k] = s[k, X]
        pos[Y, k] = s[k, Y]
    floor = np.inf if exact else proximity_floor(run, 0, contact, first)
    return _nearest_pair_call(pos, sweep.pos0, sweep.order, sweep.near, floor)


@inline
def proximity_floor(run, b, contact, first):
    """The distance below which lane ``b``'s next point's closest pair counts (:func:`nearest_pair`):
    the closest approach so far or ``contact``, the larger; ``inf`` at the ``first`` point."""
    m = run[MIN_DISTANCE, b]
    return np.inf if first else (contact if contact > m else m)  # contact nan (unknown): no contact counts


@inline
def metric_point(run, last, b, t, f2, d2, i, j, contact, first):
    """Lane ``b`` at a metric point ``t``: ``f2 = sum_i |e_i|^2``, the closest pair ``(i, j)`` at squared
    distance ``d2``, robots closer than ``contact`` touch. ``run`` ``(RUN_METRICS, lanes)``, ``last``
    ``(LAST_FIELDS, lanes)`` the previous point's (none at the ``first``)."""
    f = math.sqrt(f2)
    d = math.sqrt(d2)
    touch = 1.0 if d < contact else 0.0
    if first:
        run[J_INTEGRAL, b] = 0.0
        run[MAX_ERROR, b] = f
        run[SETTLING_TIME, b] = np.nan
        run[MIN_DISTANCE, b] = d
        run[MIN_DISTANCE_T, b] = t
        run[MIN_PAIR_I, b] = i
        run[MIN_PAIR_J, b] = j
        run[CONTACT_TIME, b] = 0.0
        run[FIRST_CONTACT_T, b] = np.nan
        run[CONTACT_PAIR_I, b] = -1
        run[CONTACT_PAIR_J, b] = -1
    else:
        # selects, not branches: a loop over the lanes of a block vectorises
        t0 = last[LAST_T, b]
        run[J_INTEGRAL, b] += trapezoid(t0, last[LAST_F, b], t, f)
        run[CONTACT_TIME, b] += (t - t0) / 2.0 * (last[LAST_TOUCH, b] + touch)
        run[MAX_ERROR, b] = peak(run[MAX_ERROR, b], f)
        nearer = d < run[MIN_DISTANCE, b]
        run[MIN_DISTANCE, b] = d if nearer else run[MIN_DISTANCE, b]
        run[MIN_DISTANCE_T, b] = t if nearer else run[MIN_DISTANCE_T, b]
        run[MIN_PAIR_I, b] = i if nearer else run[MIN_PAIR_I, b]
        run[MIN_PAIR_J, b] = j if nearer else run[MIN_PAIR_J, b]
    settle = run[SETTLING_TIME, b]
    outside = f > SETTLING_FRACTION * run[MAX_ERROR, b]
    run[SETTLING_TIME, b] = np.nan if outside else (t if settle != settle else settle)
    first_touch = (touch > 0.0) & (run[FIRST_CONTACT_T, b] != run[FIRST_CONTACT_T, b])
    run[FIRST_CONTACT_T, b] = t if first_touch else run[FIRST_CONTACT_T, b]
    run[CONTACT_PAIR_I, b] = i if first_touch else run[CONTACT_PAIR_I, b]
    run[CONTACT_PAIR_J, b] = j if first_touch else run[CONTACT_PAIR_J, b]
    run[FINAL_ERROR, b] = f
    last[LAST_T, b] = t
    last[LAST_F, b] = f
    last[LAST_TOUCH, b] = touch
