"""One robot's control step compiled, for ``unimarch live``: what :meth:`unimarch.model.agent.RobotAgent.command`
computes, built from the law pieces of :mod:`.law` (no law is written here again).

A robot follows ``d`` neighbours (one in a tree) with weights; its law needs the weighted averages
``e = <z - z_j - c_j>``, ``<z' - z_j'>`` and ``<z_j''>`` (:mod:`unimarch.model.laws`). :func:`neighbour_terms`
forms them in the reference's operations and order; the follower then enters :func:`.law.marching_acceleration`
(a one-parent piece) as a robot whose one parent sits at the origin with no offset and whose own position
and velocity are those averages: ``z - z_p - c = e`` and ``z' - z_p' = <z' - z_j'>`` exactly (subtracting
zero), so the brackets of (7)-(9) are the reference's expressions. Under eta3 the bracket uses the robot's
own velocity against m', which it keeps. ``neighbour_terms`` lives in :mod:`.law`, shared with the scalar
kernels' graph formations.

Eq. (17) and the feed-forward of (15) come in as a path-table row (:mod:`.layout` columns) computed by the
reference functions (:func:`unimarch.sim.batch.path_table`), as in every kernel family.

Signals a robot's law needs are a bit mask per robot (:data:`SIGNAL_BITS`, from
:data:`unimarch.model.laws.REQUIRED_INFORMATION`); neighbour signals outside it are replaced by nan before
the law runs (a law that read one would give nan), and a needed signal that is nan for a marching robot sets
its bit in ``missing`` (the caller raises the reference's error).
"""

from __future__ import annotations

import numpy as np

from .cache import compiled, inline
from .law import (
    ACC,
    POS,
    SIGNAL_COLUMNS,
    VEL,
    marching_acceleration,
    neighbour_terms,
    next_mode,
    path_point,
    robot_inputs,
    run_gains,
)
from .layout import DDM_X, DDM_Y, DM_X, DM_Y, ETA3, ETA4, M_X, M_Y, MARCHING, THETA, XI, X, Y
from .trig import sincos

__all__ = [
    "SIGNALS",
    "SIGNAL_BITS",
    "POS",
    "VEL",
    "ACC",
    "SIGNAL_COLUMNS",
    "neighbour_terms",
    "entitled_only",
    "robot_step",
    "agent_command",
    "hosted_laws",
    "hosted_modes",
]

#: the signals a robot receives, in the order the reference checks them (sorted names)
SIGNALS = ("path_acceleration", "path_position", "path_velocity", "pred_acceleration", "pred_position", "pred_velocity")
SIGNAL_BITS = {name: 1 << i for i, name in enumerate(SIGNALS)}
_PATH_ACC, _PATH_POS, _PATH_VEL, _PRED_ACC, _PRED_POS, _PRED_VEL = (1 << i for i in range(6))


@inline
def _missing(needs, marching, sig, weight, tab, row):
    """Bits of the needed signals that are nan (0 unless the robot runs its marching law)."""
    if not marching:
        return 0
    out = 0
    for bit, cx, cy in ((_PATH_ACC, DDM_X, DDM_Y), (_PATH_POS, M_X, M_Y), (_PATH_VEL, DM_X, DM_Y)):
        if needs & bit and (np.isnan(tab[row, cx]) or np.isnan(tab[row, cy])):
            out |= bit
    for j in range(weight.shape[0]):
        if weight[j] > 0.0:
            for bit, col in ((_PRED_ACC, ACC), (_PRED_POS, POS), (_PRED_VEL, VEL)):
                if needs & bit and (np.isnan(sig[j, col]) or np.isnan(sig[j, col + 1])):
                    out |= bit
    return out


@inline
def entitled_only(needs, sig):
    """Neighbour signals the robot is not entitled to become nan (in place, ``sig`` is scratch)."""
    for bit, col in ((_PRED_POS, POS), (_PRED_VEL, VEL), (_PRED_ACC, ACC)):
        if not needs & bit:
            for j in range(sig.shape[0]):
                sig[j, col] = np.nan
                sig[j, col + 1] = np.nan


@inline
def robot_step(law, leader, mode, x, y, xi, theta, sig, offset, weight, pt, g, raw):
    """``(u, w, z''_x, z''_y)`` of one robot: its marching law (7)-(9) through ``A^{-1}`` (4), or eta4 (15)."""
    c, s = sincos(theta)
    v = (xi * c, xi * s)
    if leader:
        a = marching_acceleration(law, True, (x, y), v, (x, y), v, v, (0.0, 0.0), pt, g)
    else:
        e, rel, mean_acc = neighbour_terms((x, y), v, sig, offset, weight)
        own = v if law == ETA3 else rel
        a = marching_acceleration(law, False, e, own, (0.0, 0.0), (0.0, 0.0), mean_acc, (0.0, 0.0), pt, g)
    return robot_inputs(mode, c, s, xi, theta, a, pt, g.q0, raw)


@compiled
def agent_command(law, leader, needs, state, mode, signals, offset, weight, tab, row, gains, raw, out):
    """One robot's step (:meth:`RobotAgent.command` without avoidance): ``out[:] = [u, w, z''_x, z''_y]``.

    ``state`` ``[x, y, xi, theta]``; ``signals`` ``(d, SIGNAL_COLUMNS)`` its neighbours' (a leader's are
    not read), ``offset`` ``(d, 2)``, ``weight`` ``(d,)``; ``tab[row]`` the path-table row; ``gains`` the
    gains row. Returns the bits of needed signals that are missing (0: none).
    """
    sig = signals.copy()
    entitled_only(needs, sig)
    missing = _missing(needs, mode == MARCHING, sig, weight, tab, row)
    out[0], out[1], out[2], out[3] = robot_step(
        law,
        leader,
        mode,
        state[X],
        state[Y],
        state[XI],
        state[THETA],
        sig,
        offset,
        weight,
        path_point(tab, row),
        run_gains(gains),
        raw,
    )
    return missing


@compiled
def hosted_laws(
    law,
    raw,
    gains,
    tab,
    row,
    state,
    mode,
    active,
    leader,
    needs,
    local,
    signals,
    offset,
    weight,
    inputs,
    accel,
    velocity,
    missing,
):
    """The step of every active hosted robot, rows in hosting order (a hosted neighbour's row comes first).

    ``state`` ``(h, 4)``, ``mode`` ``(h,)``, ``active``/``leader`` ``(h,)`` bool, ``needs`` ``(h,)`` signal
    bits; ``local`` ``(h, d)`` the row of a hosted neighbour (else -1), ``signals`` ``(h, d, SIGNAL_COLUMNS)``
    the neighbours' received signals (a hosted neighbour's velocity and acceleration are taken from this
    tick's rows instead), ``offset`` ``(h, d, 2)``, ``weight`` ``(h, d)``. Writes ``inputs``, ``accel`` (nan in
    the rows of inactive robots), ``velocity`` ``z'`` of every row and ``missing`` bits; returns their OR.
    """
    h, d = signals.shape[0], signals.shape[1]
    pt = path_point(tab, row)
    g = run_gains(gains)
    for i in range(h):
        c, s = sincos(state[i, THETA])
        velocity[i, 0] = state[i, XI] * c
        velocity[i, 1] = state[i, XI] * s
    sig = np.empty((d, signals.shape[2]))
    bad = 0
    for i in range(h):
        missing[i] = 0
        if not active[i]:
            inputs[i, 0] = inputs[i, 1] = accel[i, 0] = accel[i, 1] = np.nan
            continue
        for j in range(d):
            for col in range(sig.shape[1]):
                sig[j, col] = signals[i, j, col]
            p = local[i, j]
            if p >= 0:
                sig[j, VEL], sig[j, VEL + 1] = velocity[p, 0], velocity[p, 1]
                sig[j, ACC], sig[j, ACC + 1] = accel[p, 0], accel[p, 1]
        entitled_only(needs[i], sig)
        missing[i] = _missing(needs[i], mode[i] == MARCHING, sig, weight[i], tab, row)
        bad |= missing[i]
        inputs[i, 0], inputs[i, 1], accel[i, 0], accel[i, 1] = robot_step(
            law,
            leader[i],
            mode[i],
            state[i, X],
            state[i, Y],
            state[i, XI],
            state[i, THETA],
            sig,
            offset[i],
            weight[i],
            pt,
            g,
            raw,
        )
    return bad


@compiled
def hosted_modes(mode, xi, delta, delta_exit, min_dwell, t, eta4_since):
    """Rule (16) (:func:`.law.next_mode`) on each robot's own ``xi``, in place; a robot that entered eta4 less
    than ``min_dwell`` ago stays there; ``eta4_since`` is when each robot last entered eta4."""
    for i in range(mode.shape[0]):
        old = mode[i]
        new = next_mode(old, xi[i], delta, delta_exit)
        if min_dwell > 0.0 and old == ETA4 and new == MARCHING and t - eta4_since[i] < min_dwell - 1e-9:
            new = old
        if old != ETA4 and new == ETA4:
            eta4_since[i] = t
        mode[i] = new
