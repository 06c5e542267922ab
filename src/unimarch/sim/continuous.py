"""Continuous time: adaptive DOP853 with every switch of rule (16) located as an event.

Every crossing of ``|xi_i| = delta`` (or ``delta_exit`` when leaving eta4) is a terminal event of
``scipy.integrate.solve_ivp``, located to the solver's tolerance; the modes are settled at the event
instant (:func:`settle_modes`) and integration restarts, so the mode is piecewise constant between
located switching times.

Rule (16) with one threshold has no solution where a robot *slides* on ``|xi| = delta``: the marching law
drives ``|xi|`` below delta and eta4 drives it back above, which would switch infinitely often at one
instant (robots that start at rest meet this when they reach delta and their marching law decelerates
them). That is detected at the instant it happens and reported with what to do (hysteresis
``delta_exit > delta``, or the sampled-data / fixed-step methods, whose switching is tied to their step).
Before returning, every run checks rule (16) on the solver's own points: no robot in eta4 above its exit
threshold and no robot marching below delta, beyond the event tolerance.
"""

from __future__ import annotations

import numpy as np

from ..errors import SimulationError
from ..model.formation import paper_number
from ..model.switching import Mode, initial_mode
from ..model.unicycle import XI, extended_rhs
from .closed_loop import control_at, limited_rhs
from .progress import RunProgress
from .result import (
    DIVERGENCE_BOUND,
    MetricSamples,
    SimulationResult,
    check_bounded,
    divergence_error,
    switch_events,
)
from .settings import step_count

__all__ = ["simulate_continuous", "output_grid", "settle_modes", "SLIDING_ADVICE", "SlidingError", "hysteresis_fix"]

SLIDING_ADVICE = (
    "set controller.delta_exit > controller.delta (hysteresis), or simulate with simulation.method = 'sampled' or 'rk4'"
)
#: Gauss-Legendre nodes on [-1, 1] of the per-step quadrature of J (exact to degree 7 on the dense output).
_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(4)
#: A robot that switches this often within CHATTER_WINDOW seconds chatters (switch times piling up).
CHATTER_SWITCHES, CHATTER_WINDOW = 200, 0.01


def hysteresis_fix(delta: float) -> float:
    """The exit threshold suggested where rule (16) with one threshold slides: ``2 delta`` (3 digits)."""
    return float(f"{2.0 * delta:.3g}")


class SlidingError(SimulationError):
    """Rule (16) with one threshold has no continuous-time solution here (a robot slides on |xi| = delta,
    or the commutation chatters). ``fixes`` lists the overrides that each give a run: hysteresis
    (``controller.delta_exit``, :func:`hysteresis_fix`) or the sampled-data loop."""

    def __init__(self, message: str, delta: float) -> None:
        super().__init__(message)
        self.fixes = (
            (("controller.delta_exit", hysteresis_fix(delta)), "hysteresis, still continuous time"),
            (("simulation.method", "sampled"), "the experiment's sampled-data loop"),
        )


def output_grid(t_final: float, dt: float) -> np.ndarray:
    """The output instants of a continuous run: ``[0, t_final]`` in steps of at most ``dt``."""
    steps = step_count(t_final, dt)
    return np.linspace(0.0, t_final, steps + 1)


def _threshold_tolerance(comm, atol: float) -> float:
    """How close to its threshold (m/s) a located event leaves |xi|."""
    return 100 * atol + (0.0 if comm is None else 1e-9 * comm.delta)


def _speed_rates(controller, path, t, state, mode) -> np.ndarray:
    """``d|xi_i|/dt`` of every robot under the modes ``mode`` (``sign(xi) u``)."""
    m, dm, ddm = path.evaluate(t)
    inputs, _ = control_at(controller, t, state, mode, m, dm, ddm)
    return np.sign(state[:, XI]) * inputs[:, 0]


def settle_modes(
    controller, path, t: float, state: np.ndarray, mode: np.ndarray, fired: np.ndarray, tol: float
) -> np.ndarray:
    """The modes of rule (16) at an event instant ``t``, for every robot at once.

    ``fired`` marks the robots whose event stopped the solver (``solve_ivp`` reports only the first of
    simultaneous terminal events). A robot switches when it is past its threshold, or on it (within
    ``tol``) and moving across under its current mode. Under eta2 a follower's rate depends on its
    predecessor's mode, so the rule is applied until no robot switches. A robot that would switch twice
    at the same instant slides on ``|xi| = delta``, where rule (16) has no solution: that raises
    :class:`~unimarch.errors.SimulationError` naming the robot and what to do.
    """
    comm = controller.commutation
    mode = mode.copy()
    if comm is None:  # a law without rule (16)
        return mode
    xi = np.abs(state[:, XI])
    flipped = np.zeros(mode.shape, dtype=int)
    for _ in range(2 * controller.n + 2):
        marching = mode == Mode.MARCHING
        gap = xi - np.where(marching, comm.delta, comm.delta_exit)
        rate = _speed_rates(controller, path, t, state, mode)
        on = np.abs(gap) <= tol
        past = np.where(marching, gap < -tol, gap > tol)
        across = on & (np.where(marching, rate < 0, rate > 0) | (fired & (rate == 0) & (flipped == 0)))
        flip = past | across
        if not flip.any():
            return mode
        flipped += flip
        twice = np.flatnonzero(flipped > 1)
        if twice.size:
            k = int(twice[0])
            raise SlidingError(
                f"robot R{paper_number(k)} slides on |xi| = delta = {comm.delta:g} m/s at t = {t:.6g} s: its "
                "marching law drives |xi| below delta and eta4 drives it back above, so rule (16) would switch "
                f"infinitely often (it has no solution there in continuous time); {SLIDING_ADVICE}",
                comm.delta,
            )
        mode[flip] = np.where(mode[flip] == Mode.MARCHING, Mode.ETA4, Mode.MARCHING)
    raise SlidingError(f"the modes of rule (16) do not settle at t = {t:.6g} s; {SLIDING_ADVICE}", comm.delta)


def _check_chatter(switches, max_switches: int, delta: float) -> None:
    if len(switches) > max_switches:
        raise SlidingError(
            f"more than {max_switches} mode switches by t = {switches[-1].t:.6g} s; the commutation chatters; "
            + SLIDING_ADVICE,
            delta,
        )
    last = switches[-1]
    same = [ev.t for ev in switches[-4 * CHATTER_SWITCHES :] if ev.robot == last.robot]
    if len(same) >= CHATTER_SWITCHES and same[-1] - same[-CHATTER_SWITCHES] < CHATTER_WINDOW:
        raise SlidingError(
            f"robot R{paper_number(last.robot)} switched {CHATTER_SWITCHES} times within {CHATTER_WINDOW:g} s "
            f"by t = {last.t:.9g} s (chattering on |xi| = delta); {SLIDING_ADVICE}",
            delta,
        )


def _check_rule_16(controller, segments, tol: float) -> None:
    """Rule (16) holds on every solver point: an error, never a result, if not."""
    comm = controller.commutation
    if comm is None:
        return
    for a, _b, dense, seg_mode, ts in segments:
        inner = ts[ts > a] if ts.size > 1 else ts
        if inner.size == 0:
            continue
        xi = np.abs(dense(inner)[XI::4])  # (n, points)
        eta4 = (seg_mode == Mode.ETA4)[:, None]
        above = eta4 & (xi > comm.delta_exit + tol)
        below = ~eta4 & (xi < comm.delta - tol)
        bad = np.argwhere(above | below)
        if bad.size:
            k, j = bad[0]
            state = "in eta4 above delta_exit" if above[k, j] else "marching below delta"
            raise SimulationError(
                f"internal error: rule (16) broken at t = {inner[j]:.6g} s: robot R{paper_number(int(k))} is "
                f"{state} (|xi| = {xi[k, j]:.6g}); please report this scenario"
            )


def _samples(controller, path, segments, t_final: float, wheel_limit=None) -> MetricSamples:
    """The metric samples of :mod:`unimarch.sim.result` on the solver's own steps (see MetricSamples)."""
    n = controller.n
    times, weights, states, modes = [], [], [], []
    for _a, _b, dense, seg_mode, ts in segments:
        if ts.size < 2:
            continue
        lo, hi = ts[:-1], ts[1:]
        half = (hi - lo) / 2
        nodes = (lo + half)[:, None] + half[:, None] * _GL_NODES  # (steps, 4)
        t_seg = np.concatenate([lo[:, None], nodes], axis=1).ravel()
        w_seg = np.concatenate([np.zeros((lo.size, 1)), half[:, None] * _GL_WEIGHTS], axis=1).ravel()
        times.append(t_seg)
        weights.append(w_seg)
        states.append(dense(t_seg).T.reshape(-1, n, 4))
        modes.append(np.broadcast_to(seg_mode, (t_seg.size, n)))
    last = segments[-1]
    times.append(np.array([t_final]))
    weights.append(np.zeros(1))
    states.append(last[2](np.array([t_final])).T.reshape(1, n, 4))
    modes.append(last[3][None])
    t = np.concatenate(times)
    state = np.concatenate(states)
    mode = np.concatenate(modes)
    m, dm, ddm = path.evaluate(t)
    inputs, _ = controller.control(state, mode, m, dm, ddm)
    scale = None if wheel_limit is None else wheel_limit.scale(state[..., XI], inputs[..., 1])
    return MetricSamples.of(controller.formation, t, np.concatenate(weights), state, inputs, m, scale=scale)


def _reference_rhs(controller, path, t_final: float):
    """The closed loop's vector field with the numpy laws: ``rhs(t, y, mode)`` for ``solve_ivp``."""
    n = controller.n

    progress = RunProgress("continuous on the numpy right-hand side", t_final)

    def rhs(t, y, mode):
        progress(t)
        s = y.reshape(n, 4)
        m, dm, ddm = path.evaluate(t)
        inputs, _ = control_at(controller, t, s, mode, m, dm, ddm)
        return extended_rhs(s, inputs).ravel()

    return rhs


def _switch_event(comm, k: int, mode: np.ndarray, y0: np.ndarray):
    """The event of robot ``k``'s next switch of rule (16): |xi| falls to delta (marching) or rises to
    delta_exit (eta4)."""
    marching = mode[k] == Mode.MARCHING
    level = comm.delta if marching else comm.delta_exit
    # A marching robot's xi keeps its sign until |xi| = delta: follow that sign, since a swing through 0
    # within one solver step leaves |xi| - delta positive at both ends and the switch unseen.
    sign = 1.0 if y0[4 * k + XI] >= 0 else -1.0

    def event(t, y, *_args):
        xi = y[4 * k + XI]
        return (sign * xi if marching else abs(xi)) - level

    event.terminal = True
    event.direction = -1.0 if marching else 1.0
    return event


def _diverged(t, y, *_args):
    return DIVERGENCE_BOUND - np.max(np.abs(y))


_diverged.terminal = True


def _limited_rhs(controller, path, wheel_limit, t_final: float):
    """The vector field with a wheel limit: ``rhs(t, y, mode, sat)``, robot k's ``sigma`` the ratio where
    ``sat[k]`` (saturated), else 1; and ``excess(t, y, mode)``, the wheel speed above the limit per robot."""
    n = controller.n
    progress = RunProgress("continuous with a wheel limit on the numpy right-hand side", t_final)

    def inputs_at(t, y, mode):
        s = y.reshape(n, 4)
        m, dm, ddm = path.evaluate(t)
        return s, control_at(controller, t, s, mode, m, dm, ddm)[0]

    def rhs(t, y, mode, sat):
        progress(t)
        s, inputs = inputs_at(t, y, mode)
        sigma = np.where(sat, wheel_limit.ratio(s[:, XI], inputs[:, 1]), 1.0)
        return limited_rhs(s, inputs, wheel_limit, sigma)[0].ravel()

    def excess(t, y, mode):
        s, inputs = inputs_at(t, y, mode)
        return wheel_limit.excess(s[:, XI], inputs[:, 1])

    return rhs, excess


def _limit_event(excess, k: int, saturated: bool):
    """The event of robot ``k``'s next crossing of the wheel limit (up when unsaturated, down when saturated)."""

    def event(t, y, mode, _sat):
        return float(excess(t, y, mode)[k])

    event.terminal = True
    event.direction = -1.0 if saturated else 1.0
    return event


def _segments(controller, path, rhs, x0, t_final, rtol, atol, max_switches, tol, excess=None):
    """Integrate from switch to switch: ``(segments, switches, initial modes)``, a segment
    ``(t_start, t_end, dense solution, mode, solver times)``. With ``excess`` (a wheel limit, see
    :func:`_limited_rhs`) each robot's saturation is a discrete state like its mode: every crossing of the
    limit is a terminal event, so no solver step spans the limit's corner."""
    from scipy.integrate import solve_ivp

    n = controller.n
    comm = controller.commutation
    mode = initial_mode(x0[:, XI], comm)
    mode = settle_modes(controller, path, 0.0, x0, mode, np.zeros(n, dtype=bool), tol)
    init_modes = mode.copy()
    sat = None if excess is None else excess(0.0, x0.ravel(), mode) > 0
    limit_flips = 0
    segments, switches = [], []
    t, y = 0.0, x0.ravel()
    idle = 0  # consecutive events that switched nobody: the solver would stop at the same place again
    watched = n if comm is not None else 0  # robots whose rule-(16) crossings are events
    while t < t_final:
        events = [_switch_event(comm, k, mode, y) for k in range(watched)] + [_diverged]
        args = (mode.copy(),)
        if sat is not None:
            events += [_limit_event(excess, k, bool(sat[k])) for k in range(n)]
            args = (mode.copy(), sat.copy())
        sol = solve_ivp(
            rhs, (t, t_final), y, method="DOP853", rtol=rtol, atol=atol, events=events, dense_output=True, args=args
        )
        if sol.status == -1 or not np.all(np.isfinite(sol.y[:, -1])):
            check_bounded(float(sol.t[-1]), sol.y[:, -1].reshape(n, 4))
            raise SimulationError(f"the ODE solver failed at t = {sol.t[-1]:.6g} s: {sol.message}")
        segments.append((t, float(sol.t[-1]), sol.sol, mode.copy(), np.asarray(sol.t)))
        if sol.status == 0:
            break
        if sol.t_events[watched].size:
            # the divergence event stops on max|y| = bound: name the robot that got there
            robot = int(np.argmax(np.max(np.abs(sol.y[:, -1].reshape(n, 4)), axis=1)))
            raise divergence_error(float(sol.t[-1]), robot)
        t_event = float(sol.t[-1])
        y = sol.y[:, -1].copy()
        fired = np.array([sol.t_events[k].size > 0 for k in range(watched)])
        new = settle_modes(controller, path, t_event, y.reshape(n, 4), mode, fired, tol)
        flipped = False
        if sat is not None:
            hit = np.array([sol.t_events[watched + 1 + k].size > 0 for k in range(n)])
            # a robot whose limit event fired crosses it; the others take the side they are on under the
            # settled modes (w jumps where a robot switches mode, possibly past the limit)
            sat = np.where(hit, ~sat, excess(t_event, y, new) > 0)
            limit_flips += int(hit.sum())
            flipped = bool(hit.any())
            if limit_flips > max_switches:
                raise SimulationError(
                    f"more than {max_switches} crossings of the wheel limit by t = "
                    f"{t_event:.6g} s; simulate with simulation.method = 'rk4' or 'sampled'"
                )
        idle = 0 if (np.any(new != mode) or flipped) else idle + 1
        if idle > 3:
            raise SimulationError(
                f"internal error: the events of rule (16) stop the solver at t = {t_event:.6g} s "
                "without a switch; please report this scenario"
            )
        switches.extend(switch_events(t_event, mode, new))
        mode = new
        if switches:
            _check_chatter(switches, max_switches, comm.delta)
        t = t_event
    return segments, switches, init_modes


def _on_grid(segments, grid: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """States and modes at the output times, each from the segment that covers it."""
    states = np.empty((grid.size, n, 4))
    modes = np.empty((grid.size, n), dtype=np.int8)
    starts = np.array([s[0] for s in segments])
    which = np.clip(np.searchsorted(starts, grid, side="right") - 1, 0, len(segments) - 1)
    for j, (_a, _b, dense, seg_mode, _ts) in enumerate(segments):
        sel = which == j
        if np.any(sel):
            states[sel] = dense(grid[sel]).T.reshape(-1, n, 4)
            modes[sel] = seg_mode
    return states, modes


def simulate_continuous(
    controller, path, x0, t_final, output_dt, rtol, atol, max_switches, fast_rhs=None, wheel_limit=None
):
    """Integrate the switched closed loop; ``fast_rhs`` is a compiled right-hand side of the same vector
    field (:func:`unimarch.sim.batch.compiled_rhs`), None uses the numpy one. Events, switching and outputs
    are the same either way. ``wheel_limit`` (:class:`~unimarch.sim.testbed.WheelLimit`, numpy right-hand
    side only): the saturated model, every crossing of the limit located as an event."""
    excess = None
    if wheel_limit is not None:
        if fast_rhs is not None:
            raise ValueError("a wheel limit runs on the numpy right-hand side only")
        rhs, excess = _limited_rhs(controller, path, wheel_limit, t_final)
    else:
        rhs = _reference_rhs(controller, path, t_final) if fast_rhs is None else fast_rhs
    tol = _threshold_tolerance(controller.commutation, atol)
    segments, switches, init_modes = _segments(
        controller, path, rhs, x0, t_final, rtol, atol, max_switches, tol, excess
    )
    _check_rule_16(controller, segments, tol)
    grid = output_grid(t_final, output_dt)
    states, modes = _on_grid(segments, grid, controller.n)
    m, dm, ddm = path.evaluate(grid)
    inputs, _ = controller.control(states, modes, m, dm, ddm)
    realised = None
    if wheel_limit is not None:
        realised = wheel_limit.scale(states[..., XI], inputs[..., 1])[..., None] * np.stack(
            [states[..., XI], inputs[..., 1]], axis=-1
        )
    return SimulationResult.assemble(
        controller,
        path,
        grid,
        states,
        inputs,
        modes,
        init_modes,
        switches,
        "continuous",
        samples=_samples(controller, path, segments, t_final, wheel_limit),
        realised=realised,
    )
