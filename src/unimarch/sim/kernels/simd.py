"""SIMD blocks: metrics-only RK4 for blocks of ``B`` runs in lock-step, the run ("lane") axis last.

Structure of arrays with the lane axis contiguous: every inner loop runs over lanes without branches
(each lane's law, mode and readings are selects inside the law pieces), so LLVM vectorises it
(AVX2/AVX-512); sin/cos by :func:`.trig.vsincos`'s arithmetic. The vector field of a stage is one compiled
function with ``noalias`` arguments (:func:`_stage`, :mod:`.noalias`): without them LLVM left the robots'
lane loop scalar (too many run-time alias checks). Blocks go to the cores with ``prange``. A block shares
the formation tree and one path table; everything else may differ lane by lane.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import prange

from .cache import compiled, inline
from .integrate import Stepper, mark_diverged, rk4_loop, stepper
from .law import (
    decoupling_inverse,
    first_robot_out,
    lane_gains,
    marching_acceleration,
    next_mode,
    path_point,
    robot_inputs,
)
from .layout import (
    CODE,
    CONTACT_DISTANCE,
    DELTA,
    DELTA_EXIT,
    ETA4,
    HALF_AXLE,
    LAST_FIELDS,
    OK,
    Q0,
    THETA,
    TIME_IN_ETA4,
    XI,
    Formation,
    LawParams,
    Outcome,
    X,
    Y,
)
from .metrics import metric_point, robot_peaks, squared_distance, squared_error
from .noalias import NoAliasCompiler
from .trig import LIBM_BEYOND, reduced_sincos

__all__ = ["Blocks", "rk4_blocks"]


class Blocks(NamedTuple):
    """Per block (leading axis ``NB``), lanes last: initial state ``(NB, n, 4, B)``, modes ``(NB, n, B)``
    (0./1.), thresholds ``(NB, THRESHOLD_COLUMNS, B)``, the block's path table ``(NB,)``, the robots' body
    ``(NB, BODY_COLUMNS, B)``. The law is a
    :class:`.layout.LawParams` of its own: offsets ``(NB, n, 2, B)``, gains ``(NB, GAIN_COLUMNS, B)``, law
    codes and raw-angle flags ``(NB, B)``."""

    x0: np.ndarray
    modes: np.ndarray
    thresholds: np.ndarray
    table_index: np.ndarray
    body: np.ndarray


class _System(NamedTuple):
    rk: Stepper
    mode: np.ndarray  # (n, B)
    accel: np.ndarray  # realised z'' (n, 2, B)
    parent_accel: np.ndarray  # a copy of the parent's, so a lane loop never reads what it writes
    cos: np.ndarray  # (n, B)
    sin: np.ndarray
    error2: np.ndarray  # sum of squared formation errors per lane
    near2: np.ndarray  # the closest pair's squared distance per lane, and the pair (as floats: selects)
    near_i: np.ndarray
    near_j: np.ndarray
    last: np.ndarray  # the previous metric point's, per lane (LAST_FIELDS, B)
    body: np.ndarray  # (BODY_COLUMNS, B)
    formation: Formation
    law: LawParams
    thresholds: np.ndarray
    table: np.ndarray
    out: Outcome


@inline
def _demand(system, S, k, p, leader, b, pt):
    """Robot ``k``'s velocity and the ``z''`` its marching law demands on lane ``b``: ``(c, s, xi, v, a)``."""
    C, Sn, AP = system.cos, system.sin, system.parent_accel
    off, g, laws = system.law.offsets, system.law.gains, system.law.law
    xi = S[k, XI, b]
    c = C[k, b]
    si = Sn[k, b]
    v = (xi * c, xi * si)
    a = marching_acceleration(
        laws[b],
        leader,
        (S[k, X, b], S[k, Y, b]),
        v,
        (S[p, X, b], S[p, Y, b]),
        (S[p, XI, b] * C[p, b], S[p, XI, b] * Sn[p, b]),
        (AP[0, b], AP[1, b]),
        (off[k, 0, b], off[k, 1, b]),
        pt,
        lane_gains(g, b),
    )
    return c, si, xi, v, a


@compiled(pipeline_class=NoAliasCompiler)
def _robot(system, S, k, pt):
    """The law of robot ``k`` on every lane (its parent's ``z''`` already in ``parent_accel``).

    A compiled function of its own: one call per robot and stage, the lane loop inside vectorised. Its
    arguments ``noalias`` (:mod:`.noalias`): it writes ``accel`` and ``rk.deriv`` only, each read through
    no other argument (``S`` is the state or the stage), so the loop vectorises without LLVM's run-time
    alias checks (~170 comparisons per call: with them the loop stayed scalar).
    """
    p = system.formation.parent[k]
    leader = system.formation.leader[k]
    A, D, g, raw, mode = system.accel, system.rk.deriv, system.law.gains, system.law.raw, system.mode
    for b in range(S.shape[2]):
        c, si, xi, v, a = _demand(system, S, k, p, leader, b, pt)
        u, w, A[k, 0, b], A[k, 1, b] = robot_inputs(mode[k, b], c, si, xi, S[k, THETA, b], a, pt, g[Q0, b], raw[b])
        D[k, X, b] = v[0]
        D[k, Y, b] = v[1]
        D[k, XI, b] = u
        D[k, THETA, b] = w


@compiled(pipeline_class=NoAliasCompiler)
def _robot_marching(system, S, k, pt):
    """:func:`_robot` where no lane of robot ``k`` is in eta4 (most steps): the marching law's inputs only.
    The vectorised :func:`.law.robot_inputs` computes both branches on every lane (eta4's heading wrap has
    a division) and selects; its marching branch is this loop's arithmetic, so the results are the same.
    Two functions, not a branch in one: a larger ``_robot`` was no longer inlined by LLVM, and then each
    call reference-counted the record's ~36 arrays (an atomic pair each)."""
    p = system.formation.parent[k]
    leader = system.formation.leader[k]
    A, D = system.accel, system.rk.deriv
    for b in range(S.shape[2]):
        c, si, xi, v, a = _demand(system, S, k, p, leader, b, pt)
        u, w = decoupling_inverse(c, si, xi, a)
        A[k, 0, b] = a[0]
        A[k, 1, b] = a[1]
        D[k, X, b] = v[0]
        D[k, Y, b] = v[1]
        D[k, XI, b] = u
        D[k, THETA, b] = w


@inline
def _sincos_lanes(S, k, C, Sn):
    """cos and sin of robot ``k``'s heading on every lane into ``C[k]``, ``Sn[k]``: :func:`.trig.vsincos`'s
    arithmetic on the rows of the block's arrays (no views: a view is a reference count per call); the libm
    pass only where a lane is beyond :data:`.trig.LIBM_BEYOND` (counted in the vectorised loop)."""
    far = 0
    for b in range(S.shape[2]):
        x = S[k, THETA, b]
        C[k, b], Sn[k, b] = reduced_sincos(x)
        far += 0 if abs(x) < LIBM_BEYOND else 1
    if far:
        for b in range(S.shape[2]):
            x = S[k, THETA, b]
            if not abs(x) < LIBM_BEYOND:
                C[k, b] = math.cos(x)
                Sn[k, b] = math.sin(x)


@compiled(pipeline_class=NoAliasCompiler)
def _stage(system, S, pt):
    """The vector field at one stage on every lane: sin/cos of every robot, then the robots in tree order.

    A compiled function of its own, its arguments ``noalias`` (:mod:`.noalias`): it writes ``cos``, ``sin``,
    ``parent_accel``, ``accel`` and ``rk.deriv``, none of them reached through another argument (``S``, the
    state or the stage, is only read), so its lane loops vectorise without run-time alias checks.
    """
    order, parent, leader = system.formation.order, system.formation.parent, system.formation.leader
    C, Sn, A, AP, mode = system.cos, system.sin, system.accel, system.parent_accel, system.mode
    for k in range(S.shape[0]):
        _sincos_lanes(S, k, C, Sn)
    for j in range(S.shape[0]):
        k = order[j]
        if not leader[k]:
            p = parent[k]
            for b in range(S.shape[2]):
                AP[0, b] = A[p, 0, b]
                AP[1, b] = A[p, 1, b]
        eta4 = 0
        for b in range(S.shape[2]):
            eta4 += 1 if mode[k, b] == ETA4 else 0
        if eta4:
            _robot(system, S, k, pt)
        else:
            _robot_marching(system, S, k, pt)


@inline
def _field(system, S, row, stage, shift):
    """:func:`_stage` at path-table row ``row`` (``stage``, ``shift``: :func:`.integrate.rk4_loop`'s, unused;
    inlined, not compiled: rk4_loop passes ``stage`` as a literal at stage 0 and a variable at stages 1-3, which
    would compile a dispatcher once for each)."""
    _stage(system, S, path_point(system.table, row))


@inline
def _rule16(system, k):
    S, md, dd, counts = system.rk.state, system.mode, system.thresholds, system.out.counts
    for r in range(S.shape[0]):
        for b in range(S.shape[2]):
            old = md[r, b]
            new = next_mode(old, S[r, XI, b], dd[DELTA, b], dd[DELTA_EXIT, b])
            counts[r, b] += 1 if new != old else 0
            md[r, b] = new


@inline
def _hold(system):
    """Nothing taken out before the step loop (``hold`` of :func:`.integrate.rk4_loop`)."""
    return ()


@inline
def _sample(system, held, state, t, row, k):
    """A metric point of every lane: errors, peaks and the closest pair, all pairs (O(n^2) per point and
    lane: blocks run the small formations; the pair loops outside, the lane loop inside vectorises)."""
    S, D, off, metrics = system.rk.state, system.rk.deriv, system.law.offsets, system.out.robot_metrics
    parent, leader, body = system.formation.parent, system.formation.leader, system.body
    f2, near2, near_i, near_j = system.error2, system.near2, system.near_i, system.near_j
    pt = path_point(system.table, row)
    f2[:] = 0.0
    for r in range(S.shape[0]):
        p = parent[r]
        lead = leader[r]
        for b in range(S.shape[2]):
            f2[b] += squared_error(
                (S[r, X, b], S[r, Y, b]), lead, (S[p, X, b], S[p, Y, b]), (off[r, 0, b], off[r, 1, b]), pt
            )
            robot_peaks(metrics, r, b, D[r, XI, b], D[r, THETA, b], S[r, XI, b], body[HALF_AXLE, b])
    near2[:] = np.inf
    near_i[:] = -1.0
    near_j[:] = -1.0
    for i in range(S.shape[0]):
        for j in range(i + 1, S.shape[0]):
            for b in range(S.shape[2]):
                d2 = squared_distance(S[i, X, b], S[i, Y, b], S[j, X, b], S[j, Y, b])
                take = d2 < near2[b]
                near2[b] = d2 if take else near2[b]
                near_i[b] = i if take else near_i[b]
                near_j[b] = j if take else near_j[b]
    for b in range(S.shape[2]):
        metric_point(
            system.out.run_metrics,
            system.last,
            b,
            t,
            f2[b],
            near2[b],
            near_i[b],
            near_j[b],
            body[CONTACT_DISTANCE, b],
            k == 0,
        )


@inline
def _record(system, t, row, o):
    """Metrics only: nothing is recorded at the output points."""


@inline
def _stop(system, k):
    """Lanes whose state left the bounds at step ``k`` stop counting; the block stops when none is left."""
    S, status = system.rk.state, system.out.status
    for b in range(S.shape[2]):
        if status[CODE, b] != OK:
            continue
        robot = first_robot_out(S[:, :, b])
        if robot >= 0:
            mark_diverged(status, b, k, robot)
    alive = 0
    for b in range(S.shape[2]):
        alive += 1 if status[CODE, b] == OK else 0
    return alive == 0


@compiled
def _block_rk4(i, blocks, law, formation, tables, grid, outcome):
    n, _, B = blocks.x0.shape[1:]
    mode = blocks.modes[i]
    metrics = outcome.robot_metrics[i]
    system = _System(
        rk=stepper(blocks.x0[i].copy(), mode, metrics[TIME_IN_ETA4]),
        mode=mode,
        accel=np.zeros((n, 2, B)),
        parent_accel=np.empty((2, B)),
        cos=np.empty((n, B)),
        sin=np.empty((n, B)),
        error2=np.empty(B),
        near2=np.empty(B),
        near_i=np.empty(B),
        near_j=np.empty(B),
        last=np.zeros((LAST_FIELDS, B)),
        body=blocks.body[i],
        formation=formation,
        law=LawParams(offsets=law.offsets[i], gains=law.gains[i], law=law.law[i], raw=law.raw[i]),
        thresholds=blocks.thresholds[i],
        table=tables[blocks.table_index[i]],
        out=Outcome(
            run_metrics=outcome.run_metrics[i],
            robot_metrics=metrics,
            status=outcome.status[i],
            counts=outcome.counts[i],
            log=outcome.log[i],
        ),
    )
    rk4_loop(system, grid.h, grid.steps, grid.every, _field, _field, _rule16, _hold, _sample, _record, _stop)


@compiled(parallel=True)
def rk4_blocks(blocks, law, formation, tables, grid, outcome):
    """RK4, metrics only, for ``NB`` blocks of ``B`` runs in parallel (see :func:`unimarch.sim.batch.run_batch`)."""
    for i in prange(blocks.x0.shape[0]):
        # as int64: numba types the loop body with an int64 index and lowers it with prange's unsigned one;
        # passing the index as it comes compiled _block_rk4 twice (uint64 and int64)
        _block_rk4(np.int64(i), blocks, law, formation, tables, grid, outcome)
