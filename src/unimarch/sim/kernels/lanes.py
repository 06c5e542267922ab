"""Robot lanes: metrics-only RK4 of ONE large formation with the robots on the vector lanes.

Structure of arrays ``(4, n)``. Under eta1 and eta3 a follower's law reads only its parent's state, not
the parent's output of the same stage, so all robots of a stage are independent: one gather of the
parents' positions and velocities, then one branch-free loop over robots. Under eta2 a follower's
``z''`` is its parent's realised ``z''`` of the same stage plus its own bracket of (8) without that term:
the brackets, eta4's inputs and eta4's realised ``z''`` are computed on the lanes, then one sequential
pass in breadth-first order carries ``z''`` down the tree (the only serial part: one addition per robot
and axis), then the inputs follow on the lanes again.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .cache import compiled, inline
from .integrate import Stepper, mark_diverged, rk4_loop_compact, stepper
from .law import (
    decoupling_inverse,
    first_robot_out,
    marching_acceleration,
    next_mode,
    path_point,
    robot_inputs,
    run_gains,
)
from .layout import (
    CONTACT_DISTANCE,
    DELTA,
    DELTA_EXIT,
    ETA2,
    ETA4,
    HALF_AXLE,
    LAST_FIELDS,
    ROBOT_METRICS,
    THETA,
    TIME_IN_ETA4,
    XI,
    Formation,
    LawParams,
    Outcome,
    X,
    Y,
)
from .metrics import metric_point, nearest_pair, proximity_floor, robot_orders, robot_peaks, squared_error
from .trig import vsincos

__all__ = ["LaneRun", "robot_lanes_rk4"]

# rows of the parents' terms: each robot's parent's position and velocity
_PX, _PY, _PVX, _PVY = range(4)


class LaneRun(NamedTuple):
    """One run, robots last: initial state ``(4, n)``, modes ``(n,)`` (0./1.), the law
    (:class:`.layout.LawParams`, offsets ``(2, n)``), thresholds ``(THRESHOLD_COLUMNS,)``, path table,
    the robots' body ``(BODY_COLUMNS,)``."""

    x0: np.ndarray
    modes: np.ndarray
    law: LawParams
    thresholds: np.ndarray
    table: np.ndarray
    body: np.ndarray


class _System(NamedTuple):
    rk: Stepper
    mode: np.ndarray
    parent_terms: np.ndarray  # each robot's parent's position and velocity (4, n)
    partial: np.ndarray  # eta2: z'' where it does not need the parent's, else the bracket without it
    independent: np.ndarray  # eta2: partial is the whole z'' (the leader marching, anyone in eta4)
    accel: np.ndarray  # eta2: realised z'' (2, n)
    cos: np.ndarray
    sin: np.ndarray
    last: np.ndarray  # the previous metric point's (LAST_FIELDS, 1)
    peaks: np.ndarray  # the robot metrics as (ROBOT_METRICS, n, 1)
    pos0: np.ndarray  # the positions at the last exact closest pair (2, n), the robots sorted
    order: np.ndarray  # by x and by y (2, n), that pair's distance (1,): kernels.metrics.nearest_pair
    near: np.ndarray
    body: np.ndarray
    formation: Formation
    law: LawParams
    thresholds: np.ndarray
    table: np.ndarray
    out: Outcome


@inline
def _gather(S, parent, C, Sn, P):
    """``P`` = each robot's parent's position and velocity (the leader's own)."""
    for i in range(S.shape[1]):
        q = parent[i]
        P[_PX, i] = S[X, q]
        P[_PY, i] = S[Y, q]
        P[_PVX, i] = S[XI, q] * C[q]
        P[_PVY, i] = S[XI, q] * Sn[q]


@inline
def _robot(law, leader, mode, state, cs, zp, vp, offset, pt, g, raw):
    """One robot's inputs, realised ``z''`` and velocity (eta2: without its parent's ``z''``)."""
    x, y, xi, theta = state
    c, s = cs
    v = (xi * c, xi * s)
    a = marching_acceleration(law, leader, (x, y), v, zp, vp, (0.0, 0.0), offset, pt, g)
    u, w, ax, ay = robot_inputs(mode, c, s, xi, theta, a, pt, g.q0, raw)
    return u, w, ax, ay, v


@inline
def _carry_parent_accel(order, par, partial, ind, accel):
    """eta2's serial part: ``z'' = z_p'' + partial`` down the tree, parents first.

    In a chain the parent is the robot just done: its ``z''`` is carried in registers (reloading what was
    just stored adds the store-forwarding latency to the dependency chain: 0.96 s vs 0.84 s for n = 1000,
    eta2, 20 s). ``order`` and ``parent`` are unsigned (no negative-index wrap-around in this
    latency-bound loop); the eta4/leader test is a (well-predicted) branch: a branch-free multiply-add by
    0/1 measured ~20% slower.
    """
    X0, X1 = partial[0], partial[1]
    A0, A1 = accel[0], accel[1]
    prev = order[0]  # the root: its parent is itself, and a root's z'' does not read bx
    bx = 0.0
    by = 0.0
    for j in range(order.shape[0]):
        k = order[j]
        q = par[k]
        if q != prev:
            bx = A0[q]
            by = A1[q]
        if ind[k]:
            bx = X0[k]
            by = X1[k]
        else:
            bx = bx + X0[k]
            by = by + X1[k]
        A0[k] = bx
        A1[k] = by
        prev = k


@inline
def _field(system, S, row, stage, shift):
    n = S.shape[1]
    pt = path_point(system.table, row)
    g = run_gains(system.law.gains)
    D, P, off, mode = system.rk.deriv, system.parent_terms, system.law.offsets, system.mode
    C, Sn = system.cos, system.sin
    leader, law, raw = system.formation.leader, system.law.law, system.law.raw
    vsincos(S[THETA], C, Sn)
    _gather(S, system.formation.parent, C, Sn, P)
    if law != ETA2:
        for i in range(n):
            u, w, _, _, v = _robot(
                law,
                leader[i],
                mode[i],
                (S[X, i], S[Y, i], S[XI, i], S[THETA, i]),
                (C[i], Sn[i]),
                (P[_PX, i], P[_PY, i]),
                (P[_PVX, i], P[_PVY, i]),
                (off[0, i], off[1, i]),
                pt,
                g,
                raw,
            )
            D[X, i] = v[0]
            D[Y, i] = v[1]
            D[XI, i] = u
            D[THETA, i] = w
        return
    partial, independent, A = system.partial, system.independent, system.accel
    for i in range(n):
        u, w, ax, ay, v = _robot(
            ETA2,
            leader[i],
            mode[i],
            (S[X, i], S[Y, i], S[XI, i], S[THETA, i]),
            (C[i], Sn[i]),
            (P[_PX, i], P[_PY, i]),
            (P[_PVX, i], P[_PVY, i]),
            (off[0, i], off[1, i]),
            pt,
            g,
            raw,
        )
        partial[0, i] = ax
        partial[1, i] = ay
        independent[i] = (mode[i] == ETA4) | leader[i]
        D[X, i] = v[0]
        D[Y, i] = v[1]
        D[XI, i] = u  # eta4's inputs; a marching robot's follow below
        D[THETA, i] = w
    _carry_parent_accel(system.formation.order, system.formation.parent, partial, independent, A)
    for i in range(n):
        u, w = decoupling_inverse(C[i], Sn[i], S[XI, i], (A[0, i], A[1, i]))
        e4 = mode[i] == ETA4
        D[XI, i] = D[XI, i] if e4 else u
        D[THETA, i] = D[THETA, i] if e4 else w


@inline
def _rule16(system, k):
    S, md, dd, counts = system.rk.state, system.mode, system.thresholds, system.out.counts
    delta, delta_exit = dd[DELTA], dd[DELTA_EXIT]
    for i in range(S.shape[1]):
        old = md[i]
        new = next_mode(old, S[XI, i], delta, delta_exit)
        counts[i] += 1 if new != old else 0
        md[i] = new


@inline
def _sample(system, t, row, k):
    S, D, P, off = system.rk.state, system.rk.deriv, system.parent_terms, system.law.offsets
    leader, body, peaks = system.formation.leader, system.body, system.peaks
    pt = path_point(system.table, row)
    f2 = 0.0
    for i in range(S.shape[1]):
        f2 += squared_error((S[X, i], S[Y, i]), leader[i], (P[_PX, i], P[_PY, i]), (off[0, i], off[1, i]), pt)
    for i in range(S.shape[1]):
        robot_peaks(peaks, i, 0, D[XI, i], D[THETA, i], S[XI, i], body[HALF_AXLE])
    run = system.out.run_metrics
    floor = proximity_floor(run, 0, body[CONTACT_DISTANCE], k == 0)
    d2, a, b = nearest_pair(S, system.pos0, system.order, system.near, floor)  # S's rows X, Y: the positions
    metric_point(run, system.last, 0, t, f2, d2, a, b, body[CONTACT_DISTANCE], k == 0)


@inline
def _record(system, t, row, o):
    """Metrics only: nothing is recorded at the output points."""


@inline
def _stop(system, k):
    """The run left the bounds at step ``k``: mark it non-finite and name the first robot out."""
    mark_diverged(system.out.status, 0, k, first_robot_out(system.rk.state.T))
    return True


@compiled
def robot_lanes_rk4(run, formation, grid, outcome):
    """RK4, metrics only, of one run (:class:`LaneRun`) of a formation with unsigned ``order``/``parent``."""
    n = run.x0.shape[1]
    system = _System(
        rk=stepper(run.x0.copy(), run.modes, outcome.robot_metrics[TIME_IN_ETA4]),
        mode=run.modes,
        parent_terms=np.empty((4, n)),
        partial=np.empty((2, n)),
        independent=np.zeros(n, dtype=np.bool_),
        accel=np.zeros((2, n)),
        cos=np.empty(n),
        sin=np.empty(n),
        last=np.zeros((LAST_FIELDS, 1)),
        peaks=outcome.robot_metrics.reshape((ROBOT_METRICS, n, 1)),
        pos0=np.zeros((2, n)),
        order=robot_orders(n),
        near=np.full(1, np.nan),
        body=run.body,
        formation=formation,
        law=run.law,
        thresholds=run.thresholds,
        table=run.table,
        out=outcome,
    )
    rk4_loop_compact(system, grid.h, grid.steps, grid.every, _field, _rule16, _sample, _record, _stop)
