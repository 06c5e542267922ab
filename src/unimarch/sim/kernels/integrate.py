"""How a step is taken: the one classical RK4 loop of every family, and the exact zero-order-hold step.

:func:`rk4_loop` is the loop of :func:`unimarch.sim.rk4.simulate_rk4` (rule (16) at the start of each
step, a metric point at every step, outputs on every ``every``-th step, four stages); a kernel family
supplies what differs between families as functions of its ``system`` record: the vector field, rule
(16), what a metric point accumulates, what an output point records, and when a run stops. The stage
sums work on any array layout, viewed as ``(rows, lanes)``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .cache import compiled, inline
from .law import out_of_bound
from .layout import CODE, ETA4, FAIL_ROBOT, FAIL_STEP, NONFINITE, THETA, XI, U, W, X, Y

__all__ = [
    "Stepper",
    "stepper",
    "rk4_loop",
    "rk4_loop_compact",
    "rk4_first",
    "rk4_next",
    "rk4_last",
    "dwell",
    "mark_diverged",
    "zoh_step",
]


class Stepper(NamedTuple):
    """The arrays of :func:`rk4_loop`: the state, a stage's state, the derivative and the weighted sum of
    the stages in the family's layout, the same as flat views, and the modes and times in eta4 (flat)."""

    state: np.ndarray
    stage: np.ndarray
    deriv: np.ndarray
    total: np.ndarray
    state_flat: np.ndarray
    stage_flat: np.ndarray
    deriv_flat: np.ndarray
    total_flat: np.ndarray
    mode_flat: np.ndarray
    eta4_time_flat: np.ndarray


@inline
def stepper(state, mode, eta4_time):
    """A :class:`Stepper` for ``state`` (C-contiguous, any layout), ``mode`` and ``eta4_time`` (same shape)."""
    stage = np.empty_like(state)
    deriv = np.empty_like(state)
    total = np.empty_like(state)
    return Stepper(
        state,
        stage,
        deriv,
        total,
        state.reshape(state.size),
        stage.reshape(state.size),
        deriv.reshape(state.size),
        total.reshape(state.size),
        mode.reshape(mode.size),
        eta4_time.reshape(mode.size),
    )


@inline
def rk4_first(s, d, total, stage, step):
    """``total = k1 = d``; ``stage = s + step k1`` (flat views)."""
    for i in range(s.shape[0]):
        total[i] = d[i]
        stage[i] = s[i] + step * d[i]


@inline
def rk4_next(s, d, total, stage, step):
    """``total += 2 k_j`` (``d = k_j``); ``stage = s + step k_j`` (flat views)."""
    for i in range(s.shape[0]):
        total[i] += 2 * d[i]
        stage[i] = s[i] + step * d[i]


@inline
def rk4_last(s, d, total, sixth):
    """``s += h/6 (k1 + 2 k2 + 2 k3 + k4)`` (``d = k4``, flat views); returns how many components are out of bounds."""
    bad = 0
    for i in range(s.shape[0]):
        v = s[i] + sixth * (total[i] + d[i])
        s[i] = v
        bad += out_of_bound(v)  # nan counts too
    return bad


@inline
def dwell(mode, time, h):
    """Add ``h`` to the time in eta4 of every robot (flat views) that spends the step in eta4."""
    for i in range(mode.shape[0]):
        time[i] += h if mode[i] == ETA4 else 0.0


@inline
def mark_diverged(status, b, k, robot):
    """Lane ``b`` of ``status`` ``(STATUS_FIELDS, lanes)``: non-finite at step ``k``, first at ``robot``."""
    status[CODE, b] = NONFINITE
    status[FAIL_STEP, b] = k
    status[FAIL_ROBOT, b] = robot


@inline
def rk4_loop(system, h, steps, every, start, field, rule16, hold, sample, record, stop):
    """Classical RK4 over ``steps`` steps of ``h``; False where ``stop`` ended the run early.

    ``system`` is the family's record; ``system.rk`` its :class:`Stepper`. The family's functions:
    ``field(system, state, row, stage, shift)`` writes ``system.rk.deriv`` at path-table row ``row``
    (``stage`` 1-3; ``shift``: the stage's step from ``t_k``), ``start`` the same at ``t_k`` (stage 0,
    shift 0, where it also keeps the inputs; the same function as ``field`` where nothing differs: two
    functions, so that no call site inlines the other stage's code, which costs compile time),
    ``rule16(system, k)``, ``sample(system, held, state, t, row, k)`` at every step (the metric points of
    :func:`unimarch.sim.rk4.simulate_rk4`: the state at ``t_k``, the stage-1 inputs; ``held = hold(system)``,
    taken once before the loop: the arrays ``sample`` uses, so that none is taken from a record inside the
    loop, where numba keeps reference counting, an atomic pair per array and step), ``record(system, t,
    row, output_index)`` at the output points, ``stop(system, k)`` (called when a component left the
    bounds; True stops).
    """
    rk = system.rk
    state, stage = rk.state, rk.stage
    rk_state, rk_stage, rk_deriv, rk_total = rk.state_flat, rk.stage_flat, rk.deriv_flat, rk.total_flat
    mode, eta4_time = rk.mode_flat, rk.eta4_time_flat
    held = hold(system)
    o = 0
    for k in range(steps + 1):
        if k > 0:
            rule16(system, k)
        start(system, state, 2 * k, 0, 0.0)
        sample(system, held, state, k * h, 2 * k, k)
        if k % every == 0 or k == steps:
            record(system, k * h, 2 * k, o)
            o += 1
        if k == steps:
            break
        dwell(mode, eta4_time, h)
        rk4_first(rk_state, rk_deriv, rk_total, rk_stage, h / 2)
        # stages 1-3 from one call site of `field`, inlined once instead of three times: compile time
        # -9 % (rk4_run) to -27 % (graph_rk4_run), run time and results unchanged (docs/performance.md,
        # seventh session); the step loop keeps no reference counting (tests/sim/kernels/test_refcount.py)
        for j in range(1, 4):
            shift = h if j == 3 else h / 2
            field(system, stage, 2 * k + 1 + j // 3, j, shift)
            if j < 3:
                rk4_next(rk_state, rk_deriv, rk_total, rk_stage, shift if j == 1 else h)
        if rk4_last(rk_state, rk_deriv, rk_total, h / 6) and stop(system, k + 1):
            return False
    return True


@inline
def rk4_loop_compact(system, h, steps, every, field, rule16, sample, record, stop):
    """:func:`rk4_loop` with the field called from one place: the four stages in one loop.

    The field (the largest piece) is then inlined once, not four times, which cuts the compile time of a
    kernel to about half (``robot_lanes_rk4``: 48 -> 22 CPU-s); but the stage is a run-time value, so the
    arrays the inlined pieces take from the record are reference-counted in every stage (branches keep
    numba's pruning from removing the counts). That costs a few atomic operations per stage: nothing for
    a family whose stage is long (the robot lanes: a formation of 32 robots or more), but a metrics-only
    paper run of the scalar kernel measured 5x slower with it (the counts are the suspect), so the
    scalar and SIMD kernels use :func:`rk4_loop`.
    Every stage reads ``system.rk.stage`` (a copy of the state at stage 0). ``sample(system, t, row, k)``
    takes no held arrays (the robot lanes' metric point), unlike :func:`rk4_loop`'s.
    """
    rk = system.rk
    stage = rk.stage
    rk_state, rk_stage, rk_deriv, rk_total = rk.state_flat, rk.stage_flat, rk.deriv_flat, rk.total_flat
    mode, eta4_time = rk.mode_flat, rk.eta4_time_flat
    half = h / 2
    o = 0
    for k in range(steps + 1):
        if k > 0:
            rule16(system, k)
        # one field call site (the arithmetic is the same as rk4_loop's, so are the results); every stage
        # reads `stage`, a copy of the state at the first (no select between two arrays)
        for j in range(4):
            shift = 0.0 if j == 0 else (half if j < 3 else h)
            if j == 0:
                for i in range(rk_state.shape[0]):
                    rk_stage[i] = rk_state[i]
            field(system, stage, 2 * k + (j + 1) // 2, j, shift)
            if j == 0:
                sample(system, k * h, 2 * k, k)
                if k % every == 0 or k == steps:
                    record(system, k * h, 2 * k, o)
                    o += 1
                if k == steps:
                    return True
                dwell(mode, eta4_time, h)
                rk4_first(rk_state, rk_deriv, rk_total, rk_stage, half)
            elif j < 3:
                rk4_next(rk_state, rk_deriv, rk_total, rk_stage, shift if j == 1 else h)
            elif rk4_last(rk_state, rk_deriv, rk_total, h / 6) and stop(system, k + 1):
                return False
    return True


@compiled
def zoh_step(s, inp, tau, nodes, weights, out):
    """:func:`unimarch.model.unicycle.zoh_propagate` for one run: the plant (3) after ``tau``, inputs held."""
    for k in range(s.shape[0]):
        u = inp[k, U]
        w = inp[k, W]
        xi0 = s[k, XI]
        th0 = s[k, THETA]
        wt = w * tau
        if abs(wt) > 1.0:
            e0 = complex(math.cos(th0), math.sin(th0))
            e1 = complex(math.cos(th0 + w * tau), math.sin(th0 + w * tau))
            d = ((xi0 + u * tau) * e1 - xi0 * e0) / (1j * w) + u * (e1 - e0) / w**2
            dx = d.real
            dy = d.imag
        else:
            dx = 0.0
            dy = 0.0
            for q in range(nodes.shape[0]):
                sq = 0.5 * tau * (nodes[q] + 1.0)
                a = xi0 + u * sq
                ang = th0 + w * sq
                dx += weights[q] * (a * math.cos(ang))
                dy += weights[q] * (a * math.sin(ang))
            dx *= 0.5 * tau
            dy *= 0.5 * tau
        out[k, X] = s[k, X] + dx
        out[k, Y] = s[k, Y] + dy
        out[k, XI] = xi0 + u * tau
        out[k, THETA] = th0 + wt
