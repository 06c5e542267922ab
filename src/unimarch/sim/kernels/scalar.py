"""Scalar kernels: one run per call (a batch's runs on threads, :mod:`unimarch.sim.run_threads`), RK4 or
sampled-data ZOH.

Every law and reading; the only kernels that record trajectories, the metric samples and the switch log
(``log_capacity`` events per run; the count is exact even when the log is full). The robots of a run are
visited in breadth-first order, so eta2's followers read their parent's realised ``z''`` of the same stage.

Formation graphs (followers with several weighted neighbours, :class:`.layout.GraphFormation`) run in
``graph_rk4_run`` / ``graph_sampled_run``: the same loops with the neighbour averages of
:func:`.law.neighbour_terms` in the field and the weighted desired positions in the error (6). Robots are
visited in the formation's order (a robot after every robot it follows), so eta2 needs no directed cycle
(its accelerations would depend on each other: those graphs run on the numpy reference, which solves them).
The metrics accumulate at the reference's metric points (:mod:`.metrics`): every RK4 step, and
``metric_sub`` points per control period of the sampled-data loop from the exact propagation.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .cache import compiled, inline
from .integrate import Stepper, dwell, mark_diverged, rk4_loop, stepper, zoh_step
from .law import (
    ACC,
    POS,
    SIGNAL_COLUMNS,
    VEL,
    first_robot_out,
    marching_acceleration,
    neighbour_terms,
    next_mode,
    out_of_bound,
    path_point,
    robot_inputs,
    run_gains,
)
from .layout import (
    CODE,
    CONTACT_DISTANCE,
    DELTA,
    DELTA_EXIT,
    ETA3,
    HALF_AXLE,
    LAST_FIELDS,
    LOG_FULL,
    LOG_LENGTH,
    LOG_NEW,
    LOG_ROBOT,
    LOG_STEP,
    ROBOT_METRICS,
    THETA,
    TIME_IN_ETA4,
    XI,
    Formation,
    LawParams,
    Outcome,
    U,
    W,
    X,
    Y,
)
from .metrics import (
    closest_pair_rows,
    metric_point,
    new_sweep,
    robot_peaks,
    rows_nearest_pair,
    squared_error,
)
from .trig import shifted_sincos_rows, sincos_rows

# The marching law and the inputs once more as compiled functions (numba compiles each once per argument
# types, with the law pieces inlined into it, and LLVM inlines it into its caller): for the scalar kernels'
# field, which RK4 calls at four stages, where numba-IR inlining copied, typed and lowered these pieces at
# every call site (rk4_run compiled in 0.53x the CPU time with these). The SIMD blocks, the robot lanes and
# the agent keep the @inline forms: compiled, a batch of SIMD blocks measured 1.1-1.3x main's CPU time.
_marching_acceleration_call = compiled(marching_acceleration.py_func)
_robot_inputs_call = compiled(robot_inputs.py_func)


__all__ = [
    "Runs",
    "Recording",
    "SampledGrid",
    "closed_loop_field",
    "graph_field",
    "rk4_run",
    "rk4_run_swept",
    "sampled_run",
    "sampled_run_swept",
    "graph_rk4_run",
    "graph_rk4_run_swept",
    "graph_sampled_run",
    "graph_sampled_run_swept",
]


class Runs(NamedTuple):
    """What differs from run to run of a batch besides the law (run axis first): initial state
    ``(R, n, 4)`` and modes ``(R, n)`` (int8), thresholds ``(R, THRESHOLD_COLUMNS)``, each run's path
    table ``(R,)``, the robots' body ``(R, BODY_COLUMNS)`` (wheel speeds and contact distance). The law
    is a :class:`.layout.LawParams` with the run axis first (an argument of its own)."""

    x0: np.ndarray
    modes: np.ndarray
    thresholds: np.ndarray
    table_index: np.ndarray
    body: np.ndarray


class Recording(NamedTuple):
    """Trajectories on the output grid, ``(R, T, n, 4)``, ``(R, T, n, 2)``, ``(R, T, n)``; ``T = 0``: none.
    The state and inputs at the metric points, ``(R, K, n, 4)``, ``(R, K, n, 2)``, and there the formation
    error ``sqrt(sum_i |e_i|^2)`` with the closest pair's distance, ``(R, K, 2)``, and robots ``(R, K, 2)``
    (what :class:`~unimarch.sim.result.MetricSamples` holds, so it need not be computed again); ``K = 0``: none."""

    states: np.ndarray
    inputs: np.ndarray
    modes: np.ndarray
    sample_states: np.ndarray
    sample_inputs: np.ndarray
    sample_figures: np.ndarray
    sample_pairs: np.ndarray


class SampledGrid(NamedTuple):
    """The time grid of the sampled-data kernels."""

    period: float  # the control period T
    t_final: float
    samples: int
    sub: int  # output points per period
    metric_sub: int  # metric points per period (unimarch.sim.result.METRIC_SUBSTEPS)
    nodes: np.ndarray  # Gauss-Legendre rule of the ZOH step (unimarch.model.unicycle)
    weights: np.ndarray


class _System(NamedTuple):
    """One run: its RK4 arrays, work arrays, law and the views of the batch's outputs it writes."""

    rk: Stepper
    mode: np.ndarray
    inputs: np.ndarray  # the inputs at t_k (stage 1), recorded and used for the metrics
    scratch: np.ndarray  # the inputs of the other stages
    accel: np.ndarray  # realised z'' (what eta2's followers read)
    cos0: np.ndarray  # cos, sin of theta at t_k
    sin0: np.ndarray
    cos: np.ndarray  # cos, sin at a stage
    sin: np.ndarray
    last: np.ndarray  # the previous metric point's (LAST_FIELDS, 1)
    peaks: np.ndarray  # the robot metrics as (ROBOT_METRICS, n, 1)
    sweep: object  # None (all pairs) or a metrics.Sweep (the *_swept kernels)
    body: np.ndarray  # (BODY_COLUMNS,)
    formation: Formation
    law: LawParams
    thresholds: np.ndarray
    table: np.ndarray
    recording: Recording  # its metric-point arrays one scratch row each where nothing is recorded
    recorded: bool  # the metric points are recorded
    out: Outcome


@inline
def closed_loop_field(s, mode, formation, law, pt, cs, sn, ds, inp, acc):
    """``ds = f(s)`` of the closed loop (3) under the laws (7)-(9), (15) and the modes ``mode``.

    ``law`` is a :class:`.layout.LawParams`; ``cs``, ``sn`` hold cos and sin of every robot's theta;
    ``pt`` the path point (:class:`.law.PathPoint`); writes the inputs to ``inp`` and the realised ``z''``
    to ``acc``.
    """
    g = run_gains(law.gains)
    order, parent, leader = formation.order, formation.parent, formation.leader
    offsets, code, raw = law.offsets, law.law, law.raw
    for j in range(s.shape[0]):
        k = order[j]
        p = parent[k]
        xi = s[k, XI]
        c = cs[k]
        si = sn[k]
        v = (xi * c, xi * si)
        a = _marching_acceleration_call(
            code,
            leader[k],
            (s[k, X], s[k, Y]),
            v,
            (s[p, X], s[p, Y]),
            (s[p, XI] * cs[p], s[p, XI] * sn[p]),
            (acc[p, 0], acc[p, 1]),
            (offsets[k, 0], offsets[k, 1]),
            pt,
            g,
        )
        u, w, acc[k, 0], acc[k, 1] = _robot_inputs_call(mode[k], c, si, xi, s[k, THETA], a, pt, g.q0, raw)
        inp[k, U] = u
        inp[k, W] = w
        ds[k, X] = v[0]
        ds[k, Y] = v[1]
        ds[k, XI] = u
        ds[k, THETA] = w


@inline
def graph_field(s, mode, formation, law, pt, cs, sn, ds, inp, acc):
    """:func:`closed_loop_field` for a :class:`.layout.GraphFormation`: a follower's law takes the weighted
    averages over its neighbours (:func:`.law.neighbour_terms`, the reference's operations), entered as a
    robot whose one parent sits at the origin with no offset (as :func:`.agent.robot_step`)."""
    g = run_gains(law.gains)
    order, leader, index = formation.order, formation.leader, formation.index
    code, raw = law.law, law.raw
    d = index.shape[1]
    sig = np.empty((d, SIGNAL_COLUMNS))
    for j in range(s.shape[0]):
        k = order[j]
        xi = s[k, XI]
        c = cs[k]
        si = sn[k]
        v = (xi * c, xi * si)
        z = (s[k, X], s[k, Y])
        if leader[k]:
            a = _marching_acceleration_call(code, True, z, v, z, v, v, (0.0, 0.0), pt, g)
        else:
            for q in range(d):
                p = index[k, q]
                sig[q, POS] = s[p, X]
                sig[q, POS + 1] = s[p, Y]
                sig[q, VEL] = s[p, XI] * cs[p]
                sig[q, VEL + 1] = s[p, XI] * sn[p]
                sig[q, ACC] = acc[p, 0]
                sig[q, ACC + 1] = acc[p, 1]
            e, rel, mean_acc = neighbour_terms(z, v, sig, formation.offset[k], formation.weight[k])
            own = v if code == ETA3 else rel
            a = _marching_acceleration_call(code, False, e, own, (0.0, 0.0), (0.0, 0.0), mean_acc, (0.0, 0.0), pt, g)
        u, w, acc[k, 0], acc[k, 1] = _robot_inputs_call(mode[k], c, si, xi, s[k, THETA], a, pt, g.q0, raw)
        inp[k, U] = u
        inp[k, W] = w
        ds[k, X] = v[0]
        ds[k, Y] = v[1]
        ds[k, XI] = u
        ds[k, THETA] = w


# The field at t_k (stage 0: cos, sin of the headings afresh, the inputs kept as the recorded ones) and
# at a later stage (cos, sin from t_k's, shifted; the inputs to scratch): two functions, not a branch on
# the stage, so that no call site of rk4_loop inlines (and compiles) the other one's code.


@inline
def _field_start(system, s, row, stage, shift):
    sincos_rows(s, system.cos0, system.sin0)
    closed_loop_field(
        s,
        system.mode,
        system.formation,
        system.law,
        path_point(system.table, row),
        system.cos0,
        system.sin0,
        system.rk.deriv,
        system.inputs,
        system.accel,
    )


@inline
def _field(system, s, row, stage, shift):
    deriv = system.rk.deriv
    shifted_sincos_rows(s, system.cos0, system.sin0, deriv, shift, system.cos, system.sin)
    closed_loop_field(
        s,
        system.mode,
        system.formation,
        system.law,
        path_point(system.table, row),
        system.cos,
        system.sin,
        deriv,
        system.scratch,
        system.accel,
    )


@inline
def _graph_field_start(system, s, row, stage, shift):
    sincos_rows(s, system.cos0, system.sin0)
    graph_field(
        s,
        system.mode,
        system.formation,
        system.law,
        path_point(system.table, row),
        system.cos0,
        system.sin0,
        system.rk.deriv,
        system.inputs,
        system.accel,
    )


@inline
def _graph_field(system, s, row, stage, shift):
    deriv = system.rk.deriv
    shifted_sincos_rows(s, system.cos0, system.sin0, deriv, shift, system.cos, system.sin)
    graph_field(
        s,
        system.mode,
        system.formation,
        system.law,
        path_point(system.table, row),
        system.cos,
        system.sin,
        deriv,
        system.scratch,
        system.accel,
    )


@inline
def _rule16(system, k):
    """Rule (16) at step ``k``; logs ``(k, robot, new mode)`` while the log has room."""
    mode, s, counts, status, log = system.mode, system.rk.state, system.out.counts, system.out.status, system.out.log
    delta, delta_exit = system.thresholds[DELTA], system.thresholds[DELTA_EXIT]
    for i in range(mode.shape[0]):
        old = mode[i]
        new = next_mode(old, s[i, XI], delta, delta_exit)
        if new != old:
            mode[i] = new
            counts[i] += 1
            nlog = status[LOG_LENGTH, 0]
            if nlog < log.shape[0]:
                log[nlog, LOG_STEP] = k
                log[nlog, LOG_ROBOT] = i
                log[nlog, LOG_NEW] = new
            status[LOG_LENGTH, 0] = nlog + 1


@inline
def _tree_error(system, s, row):
    """``sum_i |e_i|^2`` of eq. (6) at state ``s``, path-table row ``row``."""
    parent, leader = system.formation.parent, system.formation.leader
    offsets = system.law.offsets
    pt = path_point(system.table, row)
    total = 0.0
    for k in range(s.shape[0]):
        p = parent[k]
        total += squared_error((s[k, X], s[k, Y]), leader[k], (s[p, X], s[p, Y]), (offsets[k, 0], offsets[k, 1]), pt)
    return total


@inline
def _graph_error(system, s, row):
    """:func:`_tree_error` of a graph: the error (6) against ``z*_k = sum_j W_kj (z_j + c_kj)`` (the
    reference's :meth:`~unimarch.model.formation.Formation.desired_positions`, slot by slot)."""
    f = system.formation
    index_, wn, off, leader = f.index, f.normalised, f.offset, f.leader
    pt = path_point(system.table, row)
    total = 0.0
    for k in range(s.shape[0]):
        if leader[k]:
            tx, ty = pt.m_x, pt.m_y
        else:
            p = index_[k, 0]
            tx = (s[p, X] + off[k, 0, 0]) * wn[k, 0]
            ty = (s[p, Y] + off[k, 0, 1]) * wn[k, 0]
            for q in range(1, index_.shape[1]):
                p = index_[k, q]
                tx += (s[p, X] + off[k, q, 0]) * wn[k, q]
                ty += (s[p, Y] + off[k, q, 1]) * wn[k, q]
        ex = s[k, X] - tx
        ey = s[k, Y] - ty
        total += ex * ex + ey * ey
    return total


@inline
def _all_pairs(system, s, exact, first):
    return closest_pair_rows(s)


@inline
def _swept(system, s, exact, first):
    return rows_nearest_pair(s, system.sweep, system.out.run_metrics, system.body[CONTACT_DISTANCE], first, exact)


# Metric point ``index`` at ``t`` of state ``s`` with the held ``system.inputs``: the run's figures and the
# peaks (:mod:`.metrics`), and the state and inputs where the metric samples are recorded. The error is the
# formation's (tree or graph), the closest pair by :func:`_all_pairs`, or :func:`_swept` from
# :data:`.metrics.SWEEP_FROM` robots. Which one is the kernel's (``*_swept`` or not), so each compiled
# kernel holds one: a sweep behind a run-time branch in the step loop, or behind a call, measured 2.8-3x
# the time of a paper-4.1 run (n = 3). Each form calls :func:`_sample_rest` directly (no
# wrapper between): numba copies an inlined function's IR, with all it inlined, at every level it is
# inlined through, so every level costs compile time. The same forms serve the RK4 loop (``sample`` of
# :func:`.integrate.rk4_loop`) and the sampled-data loop.


@inline
def _sample_point(system, held, s, t, row, index):
    _sample_rest(system, held, s, t, index, _tree_error(system, s, row), _all_pairs)


@inline
def _sample_point_swept(system, held, s, t, row, index):
    _sample_rest(system, held, s, t, index, _tree_error(system, s, row), _swept)


@inline
def _graph_sample_point(system, held, s, t, row, index):
    _sample_rest(system, held, s, t, index, _graph_error(system, s, row), _all_pairs)


@inline
def _graph_sample_point_swept(system, held, s, t, row, index):
    _sample_rest(system, held, s, t, index, _graph_error(system, s, row), _swept)


@inline
def _hold(system):
    """The arrays a metric point reads or writes across its loops and branches, taken from the records once,
    before the step loop (``hold`` of :func:`.integrate.rk4_loop`; :func:`_sampled_loop` the same): taken
    from ``system`` inside the loop, numba kept an ``NRT_incref``/``NRT_decref`` pair (atomic) per array and
    step, five a step, which cost a metrics-only paper-4.1 run ~0.8 ms of ~4.7 (docs/performance.md, fifth
    session; the step loop's IR has none now, ``tests/sim/kernels/test_refcount.py``)."""
    _, _, _, states, recorded_inputs, figures, pairs = system.recording
    return system.inputs, system.last, states, recorded_inputs, figures, pairs


@inline
def _sample_rest(system, held, s, t, index, total, closest):
    """What every metric point accumulates besides the error: the peaks, the proximity, the recording."""
    inputs, last, states, recorded_inputs, figures, pairs = held
    body = system.body
    for k in range(s.shape[0]):
        robot_peaks(system.peaks, k, 0, inputs[k, U], inputs[k, W], s[k, XI], body[HALF_AXLE])
    run = system.out.run_metrics
    exact = system.recorded
    d2, i, j = closest(system, s, exact, index == 0)
    metric_point(run, last, 0, t, total, d2, i, j, body[CONTACT_DISTANCE], index == 0)
    # written at every point, into a scratch row where nothing is recorded, not under a branch: a
    # metrics-only paper-4.1 run measured 4.6 ms this way, 4.7-5.8 ms with the branch (docs/performance.md,
    # fourth session)
    o = index if exact else 0
    figures[o, 0] = math.sqrt(total)
    figures[o, 1] = math.sqrt(d2)
    pairs[o, 0] = i
    pairs[o, 1] = j
    for k in range(s.shape[0]):
        for c in range(s.shape[1]):
            states[o, k, c] = s[k, c]
        recorded_inputs[o, k, U] = inputs[k, U]
        recorded_inputs[o, k, W] = inputs[k, W]


@inline
def _record_point(system, s, o):
    """Output point ``o`` of state ``s`` where trajectories are recorded."""
    # the arrays taken out before the branch: inside it numba keeps reference counting in the step loop,
    # which doubled the time of a metrics-only run (measured, n = 3)
    inputs, mode = system.inputs, system.mode
    states, recorded_inputs, modes, _, _, _, _ = system.recording
    if states.shape[0] > 0:
        for k in range(s.shape[0]):
            for c in range(s.shape[1]):
                states[o, k, c] = s[k, c]
            recorded_inputs[o, k, U] = inputs[k, U]
            recorded_inputs[o, k, W] = inputs[k, W]
            modes[o, k] = mode[k]


@inline
def _record(system, t, row, o):
    _record_point(system, system.rk.state, o)


@inline
def _stop(system, k):
    """The run left the bounds at step ``k``: mark it non-finite and name the first robot out."""
    mark_diverged(system.out.status, 0, k, first_robot_out(system.rk.state))
    return True


@inline
def _system(r, runs, law, formation, tables, recording, outcome, sweep):
    n = runs.x0.shape[1]
    mode = runs.modes[r]
    robot_metrics = outcome.robot_metrics[r]
    recorded = recording.sample_states.shape[1] > 0
    # no conditional expression inside the call below: numba refuses one among keyword arguments
    sample_states = recording.sample_states[r] if recorded else np.empty((1, n, 4))
    sample_inputs = recording.sample_inputs[r] if recorded else np.empty((1, n, 2))
    sample_figures = recording.sample_figures[r] if recorded else np.empty((1, 2))
    sample_pairs = recording.sample_pairs[r] if recorded else np.empty((1, 2), dtype=np.int64)
    return _System(
        rk=stepper(runs.x0[r].copy(), mode, robot_metrics[TIME_IN_ETA4]),
        mode=mode,
        inputs=np.empty((n, 2)),
        scratch=np.empty((n, 2)),
        accel=np.empty((n, 2)),
        cos0=np.empty(n),
        sin0=np.empty(n),
        cos=np.empty(n),
        sin=np.empty(n),
        last=np.zeros((LAST_FIELDS, 1)),
        peaks=robot_metrics.reshape((ROBOT_METRICS, n, 1)),
        sweep=sweep,
        body=runs.body[r],
        formation=formation,
        law=LawParams(offsets=law.offsets[r], gains=law.gains[r], law=law.law[r], raw=law.raw[r]),
        thresholds=runs.thresholds[r],
        table=tables[runs.table_index[r]],
        recording=Recording(
            states=recording.states[r],
            inputs=recording.inputs[r],
            modes=recording.modes[r],
            sample_states=sample_states,
            sample_inputs=sample_inputs,
            sample_figures=sample_figures,
            sample_pairs=sample_pairs,
        ),
        recorded=recorded,
        out=Outcome(
            run_metrics=outcome.run_metrics[r],
            robot_metrics=robot_metrics,
            status=outcome.status[r],
            counts=outcome.counts[r],
            log=outcome.log[r],
        ),
    )


@inline
def _finish(system):
    status = system.out.status
    if status[LOG_LENGTH, 0] > system.out.log.shape[0]:
        status[CODE, 0] = LOG_FULL


# Each kernel of a tree (rk4_run, sampled_run) and of a graph (graph_rk4_run, graph_sampled_run) comes in two
# dispatchers: the closest pair by all pairs, and ``*_swept`` by the sorted sweep (from SWEEP_FROM robots;
# unimarch.sim.batch picks one by metrics.sweep_flag). One dispatcher with both behind ``if sweep is None``
# compiled both sides for a sweep (numba prunes the branch only where the argument is None or a literal,
# not for ``sweep=True``): the sweep's specialisation took 2-3x the compile time of the other.


# Without loop vectorisation: its loops run over 3-12 elements in the paper's runs, where the 8-wide vector
# loops and their remainders only add code (the step loop's machine code 51 -> 40 KB). With them, the same
# kernel ran 1.2-2x slower in some processes (not all: the limit loop beside it unmoved), without them
# not once in 10 rounds, at ~4 % in the others (docs/performance.md, fifth session). The *_swept kernels (24
# robots or more, whose loops over the robots are long) keep it.
@compiled(vectorize=False)
def rk4_run(r, runs, law, formation, tables, grid, recording, outcome):
    """RK4 of run ``r`` of a batch, the closest pair by all pairs (:func:`rk4_run_swept`: by the sweep)."""
    system = _system(r, runs, law, formation, tables, recording, outcome, None)
    sample = _sample_point
    if rk4_loop(system, grid.h, grid.steps, grid.every, _field_start, _field, _rule16, _hold, sample, _record, _stop):
        _finish(system)


@compiled
def rk4_run_swept(r, runs, law, formation, tables, grid, recording, outcome):
    """:func:`rk4_run` with the closest pair by the sweep (:func:`.metrics.rows_nearest_pair`)."""
    system = _system(r, runs, law, formation, tables, recording, outcome, new_sweep(runs.x0.shape[1]))
    sample = _sample_point_swept
    if rk4_loop(system, grid.h, grid.steps, grid.every, _field_start, _field, _rule16, _hold, sample, _record, _stop):
        _finish(system)


@inline
def _sampled_loop(system, grid, field, sample_point):
    """The sampled-data loop of :func:`unimarch.sim.sampled.simulate_sampled` for one run's ``system``.

    Table rows: the sample instants ``0 .. samples - 1``, then ``t_final``, then the output instants, then
    the metric points (``metric_sub`` per period). Metric points at ``t_k + (j / metric_sub) T`` from the
    exact propagation with the held inputs, and ``t_final`` with the final sample's inputs; output points
    (only where recording) the same way at ``sub`` points per period. ``field`` and ``sample_point`` are the
    formation's (tree or graph).
    """
    s, moved = system.rk.state, system.rk.stage
    mode, eta4_time = system.rk.mode_flat, system.rk.eta4_time_flat
    nodes, weights = grid.nodes, grid.weights
    samples, sub, q = grid.samples, grid.sub, grid.metric_sub
    recorded = system.recording.states.shape[0] > 0
    held = _hold(system)
    metric_rows = samples + 1 + samples * sub
    o = 0
    # t_final is the loop's last turn (k = samples): every piece then has one call site, so it is inlined once
    # (the field, the metric point, rule (16), the output point); that turn's points are the state itself
    for k in range(samples + 1):
        last = k == samples
        t = k * grid.period
        period = min(grid.period, grid.t_final - t)
        if k > 0 or last:
            _rule16(system, k)
        field(system, s, k, 0, 0.0)
        if not last:
            dwell(mode, eta4_time, period)
        else:
            for i in range(s.shape[0]):
                for c in range(s.shape[1]):
                    moved[i, c] = s[i, c]
        for j in range(1 if last else q):
            if last:
                tt, row, index = grid.t_final, samples, samples * q
            else:
                tau = (j / q) * period
                zoh_step(s, system.inputs, tau, nodes, weights, moved)
                tt, row, index = t + tau, metric_rows + k * q + j, k * q + j
            sample_point(system, held, moved, tt, row, index)
        if recorded or last:
            for j in range(1 if last else sub):
                if last:
                    out = samples * sub
                else:
                    zoh_step(s, system.inputs, (j / sub) * period, nodes, weights, moved)
                    out = o
                    o += 1
                _record_point(system, moved, out)
        if last:
            break
        zoh_step(s, system.inputs, period, nodes, weights, moved)
        bad = 0
        for i in range(s.shape[0]):
            for c in range(s.shape[1]):
                s[i, c] = moved[i, c]
                bad += out_of_bound(s[i, c])
        if bad and _stop(system, k + 1):
            return
    _finish(system)


@compiled
def sampled_run(r, runs, law, formation, tables, grid, recording, outcome):
    """The sampled-data loop (:func:`_sampled_loop`) for run ``r`` of a batch, all pairs (as :func:`rk4_run`)."""
    system = _system(r, runs, law, formation, tables, recording, outcome, None)
    _sampled_loop(system, grid, _field_start, _sample_point)


@compiled
def sampled_run_swept(r, runs, law, formation, tables, grid, recording, outcome):
    """:func:`sampled_run` with the closest pair by the sweep."""
    system = _system(r, runs, law, formation, tables, recording, outcome, new_sweep(runs.x0.shape[1]))
    _sampled_loop(system, grid, _field_start, _sample_point_swept)


@compiled
def graph_rk4_run(r, runs, law, formation, tables, grid, recording, outcome):
    """:func:`rk4_run` of a formation graph (``formation`` a :class:`.layout.GraphFormation`)."""
    system = _system(r, runs, law, formation, tables, recording, outcome, None)
    start = _graph_field_start  # one name a line: numba inlines an assigned function, not an unpacked one
    sample = _graph_sample_point
    if rk4_loop(system, grid.h, grid.steps, grid.every, start, _graph_field, _rule16, _hold, sample, _record, _stop):
        _finish(system)


@compiled
def graph_rk4_run_swept(r, runs, law, formation, tables, grid, recording, outcome):
    """:func:`graph_rk4_run` with the closest pair by the sweep."""
    system = _system(r, runs, law, formation, tables, recording, outcome, new_sweep(runs.x0.shape[1]))
    start = _graph_field_start
    sample = _graph_sample_point_swept
    if rk4_loop(system, grid.h, grid.steps, grid.every, start, _graph_field, _rule16, _hold, sample, _record, _stop):
        _finish(system)


@compiled
def graph_sampled_run(r, runs, law, formation, tables, grid, recording, outcome):
    """:func:`sampled_run` of a formation graph (``formation`` a :class:`.layout.GraphFormation`)."""
    system = _system(r, runs, law, formation, tables, recording, outcome, None)
    _sampled_loop(system, grid, _graph_field_start, _graph_sample_point)


@compiled
def graph_sampled_run_swept(r, runs, law, formation, tables, grid, recording, outcome):
    """:func:`graph_sampled_run` with the closest pair by the sweep."""
    system = _system(r, runs, law, formation, tables, recording, outcome, new_sweep(runs.x0.shape[1]))
    _sampled_loop(system, grid, _graph_field_start, _graph_sample_point_swept)
