"""Closed-loop simulation: continuous time with the switching located, fixed-step RK4, and sampled data.

* ``"continuous"`` (default): adaptive ``scipy.integrate.solve_ivp`` (DOP853). Every crossing of
  ``|xi_i| = delta`` (or ``delta_exit`` when leaving eta4) is located as a terminal event to the solver's
  tolerance, the robot's mode is flipped and integration restarts, so the mode is piecewise constant
  between located switching times.
* ``"rk4"``: classical RK4 at a fixed step; rule (16) is applied at the start of each step. This is the
  reference for the compiled engine.
* ``"sampled"``: the experiment's sampled-data loop. Every ``control_period`` the controller reads the
  state, applies rule (16) and computes ``[u, w]``, which are held (zero-order hold) until the next sample.
  Between samples the plant (3) is integrated in closed form (xi and theta are linear in time under a
  held input; x, y are the exact integrals), so the only discretisation is the controller's.
"""

from __future__ import annotations

import math

import numpy as np

from .controller import GroupController
from .errors import InputError, SimulationError
from .formation import paper_number
from .models import THETA, XI, extended_rhs
from .references import ReferencePath
from .result import SimulationResult, SwitchEvent
from .switching import Mode, initial_mode, next_mode

__all__ = ["simulate", "zoh_propagate", "METHODS", "ENGINES", "resolve_engine"]

METHODS = ("continuous", "rk4", "sampled")
ENGINES = ("auto", "numpy", "numba")

_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(8)


def _check_initial(controller: GroupController, x0) -> np.ndarray:
    x0 = np.array(x0, dtype=float)
    if x0.shape != (controller.n, 4):
        raise InputError(
            f"initial state must have shape ({controller.n}, 4) [x, y, xi, theta] per robot to match the "
            f"formation's {controller.n} robots; got {x0.shape}"
        )
    if not np.all(np.isfinite(x0)):
        raise InputError("initial state must be finite; got a nan or inf")
    return x0


def _finish(controller, path, t, states, inputs, modes, init_modes, switches, method,
            path_terms=None) -> SimulationResult:
    """The :class:`SimulationResult` of recorded arrays; ``path_terms`` ``(T, 3, 2)`` = ``m, m', m''`` at
    ``t`` when the caller has them already (the compiled engine's path table), else evaluated here."""
    if path_terms is None:
        path_terms = np.stack(path.evaluate(t), axis=1)
    formation = controller.formation
    desired = formation.desired_positions(states[..., :2], path_terms[:, 0])
    return SimulationResult(
        t=t, states=states, inputs=inputs, modes=modes.astype(np.int8, copy=False), path=path_terms,
        desired=desired, errors=states[..., :2] - desired, initial_modes=init_modes.astype(np.int8),
        switches=tuple(switches), formation=formation, law=str(controller.law), method=method,
    )


def _output_grid(t_final: float, dt: float) -> np.ndarray:
    steps = max(1, math.ceil(t_final / dt - 1e-9))
    return np.linspace(0.0, t_final, steps + 1)


#: A state component beyond this (metres, m/s or rad) means the closed loop has diverged.
DIVERGENCE_BOUND = 1e6


def _diverged(t: float, robot: int) -> SimulationError:
    return SimulationError(
        f"the closed loop diverged at t = {t:.6g} s: robot R{paper_number(robot)}'s state left "
        f"|x|, |y|, |xi|, |theta| < {DIVERGENCE_BOUND:g}; the gains or the commutation threshold may be unsuitable"
    )


def _raise_nonfinite(t: float, states: np.ndarray) -> None:
    bad = np.flatnonzero(~np.all(np.isfinite(states) & (np.abs(states) < DIVERGENCE_BOUND), axis=-1))
    if bad.size:
        raise _diverged(t, int(bad[0]))


def simulate(controller: GroupController, path: ReferencePath, x0, t_final: float, *,
             method: str = "continuous", output_dt: float = 0.002, dt: float = 0.001,
             control_period: float = 0.02, rtol: float = 1e-9, atol: float = 1e-11,
             max_switches: int = 100_000, testbed=None, engine: str = "auto") -> SimulationResult:
    """Simulate the closed loop (3) with the controller's law from ``x0`` (``(n, 4)``) over ``[0, t_final]``.

    Parameters
    ----------
    method : {"continuous", "rk4", "sampled"}
        See the module docstring.
    output_dt : float
        Spacing of the output grid for ``"continuous"``; for ``"rk4"`` and ``"sampled"`` outputs fall on
        steps (every step, or every sub-step of a control period no longer than ``output_dt``).
    dt : float
        RK4 step.
    control_period : float
        Sampling period ``T_s`` of ``"sampled"``.
    rtol, atol : float
        Tolerances of the adaptive solver and of its event location.
    max_switches : int
        Safety limit on the number of mode switches (a Zeno-like chattering commutation raises).
    testbed : unimarch.testbed.Testbed, optional
        Only with ``method="sampled"``: simulate a realistic testbed (camera noise, rate, latency and
        drops; packet loss; velocity-loop lag; wheel limits) with :mod:`unimarch.realistic`, which
        returns a :class:`~unimarch.realistic.TestbedResult`. ``None`` (default): the ideal loop.
    engine : {"auto", "numpy", "numba"}
        Who computes ``"rk4"`` and ``"sampled"``: the numpy reference in this module or the compiled
        kernels of :mod:`unimarch.engine` (same answer to rounding). ``"auto"`` picks numba when it is
        installed. ``"continuous"`` always integrates with scipy; with numba its right-hand side is the
        compiled one of :mod:`unimarch.engine_continuous` (analytic paths; others use the numpy one).
        A testbed is always simulated by :mod:`unimarch.realistic` (numpy).
    """
    x0 = _check_initial(controller, x0)
    if not (isinstance(t_final, (int, float)) and math.isfinite(t_final) and t_final > 0):
        raise InputError(f"simulation.t_final must be a finite number > 0 (seconds); got {t_final!r}")
    # --- testbed realism (issue 5): dispatched to unimarch.realistic, which reuses zoh_propagate --------
    if testbed is not None:
        if method != "sampled":
            raise InputError(f"a testbed is simulated with simulation.method = 'sampled' only; "
                             f"got {method!r}")
        from .realistic import simulate_testbed

        return simulate_testbed(controller, path, x0, float(t_final), control_period=control_period,
                                output_dt=output_dt, testbed=testbed)
    # --- end of testbed realism ----------------------------------------------------------------------
    # --- engine dispatch (issue 6) ---------------------------------------------------------------
    chosen = resolve_engine(engine, method)
    if chosen == "numba" and method != "continuous":
        from .engine import simulate_engine

        return simulate_engine(controller, path, x0, float(t_final), method=method, dt=dt,
                               output_dt=output_dt, control_period=control_period)
    fast_rhs = None
    if chosen == "numba":  # continuous: scipy's solver with the compiled right-hand side
        from .engine_continuous import PATH_CODES, compiled_rhs

        fast_rhs = compiled_rhs(controller, path)
        if fast_rhs is None and engine == "numba":
            raise InputError(f"simulation.engine = 'numba' with method 'continuous' needs a path of kind "
                             f"{', '.join(PATH_CODES)}; got {path.kind!r} (use engine = 'auto' or 'numpy')")
    # --- end engine dispatch ----------------------------------------------------------------------
    if method == "continuous":
        return _simulate_continuous(controller, path, x0, float(t_final), output_dt, rtol, atol, max_switches,
                                    fast_rhs)
    if method == "rk4":
        return _simulate_rk4(controller, path, x0, float(t_final), dt, output_dt)
    if method == "sampled":
        return _simulate_sampled(controller, path, x0, float(t_final), control_period, output_dt)
    raise InputError(f"simulation.method must be one of {', '.join(METHODS)}; got {method!r}")


def resolve_engine(engine: str, method: str) -> str:
    """``"numpy"`` or ``"numba"``: the engine that will run ``method`` when ``engine`` is asked for."""
    import importlib.util

    if engine not in ENGINES:
        raise InputError(f"simulation.engine must be one of {', '.join(ENGINES)}; got {engine!r}")
    if method not in METHODS:
        raise InputError(f"simulation.method must be one of {', '.join(METHODS)}; got {method!r}")
    if engine == "numpy":
        return "numpy"
    has_numba = importlib.util.find_spec("numba") is not None
    if engine == "auto":
        return "numba" if has_numba else "numpy"
    if not has_numba:
        raise InputError("simulation.engine = 'numba' needs numba: pip install 'unimarch[fast]', "
                         "or set simulation.engine = 'numpy'")
    return "numba"


# ---------------------------------------------------------------------------------------------- continuous
def _simulate_continuous(controller, path, x0, t_final, output_dt, rtol, atol, max_switches, fast_rhs=None):
    """``fast_rhs``: the compiled right-hand side of :mod:`unimarch.engine_continuous` (same vector field);
    None uses the numpy reference ``rhs`` below. Events, switching and outputs are the same either way."""
    from scipy.integrate import solve_ivp

    n = controller.n
    comm = controller.commutation

    def rhs(t, y, mode):
        s = y.reshape(n, 4)
        m, dm, ddm = path.evaluate(t)
        inputs, _ = _control(controller, t, s, mode, m, dm, ddm)
        return extended_rhs(s, inputs).ravel()

    if fast_rhs is not None:
        rhs = fast_rhs  # noqa: F811 - the reference above documents what it computes

    def make_event(k, mode):
        level = comm.delta if mode[k] == Mode.MARCHING else comm.delta_exit

        def event(t, y, _mode):
            return abs(y[4 * k + XI]) - level

        event.terminal = True
        event.direction = -1.0 if mode[k] == Mode.MARCHING else 1.0
        return event

    def diverged(t, y, _mode):
        return DIVERGENCE_BOUND - np.max(np.abs(y))

    diverged.terminal = True
    mode = initial_mode(x0[:, XI], comm)
    init_modes = mode.copy()
    segments, switches = [], []
    t, y = 0.0, x0.ravel()
    while t < t_final:
        events = [make_event(k, mode) for k in range(n)] + [diverged]
        sol = solve_ivp(rhs, (t, t_final), y, method="DOP853", rtol=rtol, atol=atol, events=events,
                        dense_output=True, args=(mode.copy(),))
        if sol.status == -1 or not np.all(np.isfinite(sol.y[:, -1])):
            _raise_nonfinite(float(sol.t[-1]), sol.y[:, -1].reshape(n, 4))
            raise SimulationError(f"the ODE solver failed at t = {sol.t[-1]:.6g} s: {sol.message}")
        segments.append((t, float(sol.t[-1]), sol.sol, mode.copy()))
        if sol.status == 0:
            break
        if sol.t_events[n].size:
            # the divergence event stops on max|y| = bound: name the robot that got there
            robot = int(np.argmax(np.max(np.abs(sol.y[:, -1].reshape(n, 4)), axis=1)))
            raise _diverged(float(sol.t[-1]), robot)
        t_event = float(sol.t[-1])
        y = sol.y[:, -1].copy()
        fired = np.array([sol.t_events[k].size > 0 for k in range(n)])
        flip = fired | _also_crossing(controller, path, t_event, y.reshape(n, 4), mode, atol)
        for k in np.flatnonzero(flip):
            new = Mode.ETA4 if mode[k] == Mode.MARCHING else Mode.MARCHING
            switches.append(SwitchEvent(t_event, int(k), int(mode[k]), int(new)))
            mode[k] = new
        _check_chatter(switches, max_switches)
        t = t_event
    grid = _output_grid(t_final, output_dt)
    states = np.empty((grid.size, n, 4))
    modes = np.empty((grid.size, n), dtype=np.int8)
    starts = np.array([s[0] for s in segments])
    which = np.clip(np.searchsorted(starts, grid, side="right") - 1, 0, len(segments) - 1)
    for j, (_a, _b, dense, seg_mode) in enumerate(segments):
        sel = which == j
        if np.any(sel):
            states[sel] = dense(grid[sel]).T.reshape(-1, n, 4)
            modes[sel] = seg_mode
    m, dm, ddm = path.evaluate(grid)
    inputs, _ = controller.control(states, modes, m, dm, ddm)
    return _finish(controller, path, grid, states, inputs, modes, init_modes, switches, "continuous")


def _also_crossing(controller, path, t, state, mode, atol) -> np.ndarray:
    """Robots that reach their threshold at the same instant as the one whose event stopped the solver.

    ``solve_ivp`` stops at the first terminal event and drops simultaneous ones (robots in eta4 from the
    same initial speed have identical xi(t), so they cross together). Any robot on the wrong side of its
    threshold, or on it (within the event tolerance) and moving across, switches too.
    """
    comm = controller.commutation
    marching = mode == Mode.MARCHING
    xi = state[:, XI]
    gap = np.abs(xi) - np.where(marching, comm.delta, comm.delta_exit)
    m, dm, ddm = path.evaluate(t)
    inputs, _ = _control(controller, t, state, mode, m, dm, ddm)
    rate = np.sign(xi) * inputs[:, 0]  # d|xi|/dt under the current modes
    tol = 100 * atol + 1e-9 * comm.delta
    on = np.abs(gap) <= tol
    past = np.where(marching, gap < -tol, gap > tol)
    moving_across = on & np.where(marching, rate < 0, rate > 0)
    return past | moving_across


def _control(controller, t, state, mode, m, dm, ddm):
    """The controller's output, with the time added to a divergence error."""
    try:
        return controller.control(state, mode, m, dm, ddm)
    except SimulationError as exc:
        raise SimulationError(f"at t = {float(t):.6g} s: {exc}") from None


def _check_chatter(switches: list[SwitchEvent], max_switches: int) -> None:
    if len(switches) > max_switches:
        raise SimulationError(
            f"more than {max_switches} mode switches by t = {switches[-1].t:.6g} s; the commutation chatters. "
            "Set controller.delta_exit > controller.delta (hysteresis)"
        )
    last = switches[-1]
    same = [ev.t for ev in switches[-40:] if ev.robot == last.robot]
    if len(same) >= 20 and same[-1] - same[-20] < 1e-6:
        raise SimulationError(
            f"robot R{paper_number(last.robot)} switched 20 times within 1e-6 s at t = {last.t:.9g} s "
            "(sliding on |xi| = delta, not defined by rule (16)); set controller.delta_exit > controller.delta "
            "(hysteresis) or simulate with method = 'sampled'"
        )


# ---------------------------------------------------------------------------------------------- fixed step
def _record_switches(switches, t, old, new):
    for k in np.flatnonzero(old != new):
        switches.append(SwitchEvent(float(t), int(k), int(old[k]), int(new[k])))


def _simulate_rk4(controller, path, x0, t_final, dt, output_dt):
    if not (math.isfinite(dt) and dt > 0):
        raise InputError(f"simulation.dt must be > 0 (seconds); got {dt!r}")
    steps = max(1, math.ceil(t_final / dt - 1e-9))
    h = t_final / steps
    every = max(1, int(round(output_dt / h))) if output_dt >= h else 1
    comm = controller.commutation

    def f(t, s, mode):
        m, dm, ddm = path.evaluate(t)
        inputs, _ = _control(controller, t, s, mode, m, dm, ddm)
        return extended_rhs(s, inputs), inputs

    mode = initial_mode(x0[:, XI], comm)
    init_modes = mode.copy()
    switches: list[SwitchEvent] = []
    s = x0.copy()
    ts, ss, us, ms = [], [], [], []
    for k in range(steps + 1):
        t = k * h
        new = next_mode(mode, s[:, XI], comm) if k else mode
        _record_switches(switches, t, mode, new)
        mode = new
        k1, inputs = f(t, s, mode)
        if k % every == 0 or k == steps:
            ts.append(t), ss.append(s.copy()), us.append(inputs), ms.append(mode.copy())
        if k == steps:
            break
        k2, _ = f(t + h / 2, s + h / 2 * k1, mode)
        k3, _ = f(t + h / 2, s + h / 2 * k2, mode)
        k4, _ = f(t + h, s + h * k3, mode)
        s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        _raise_nonfinite(t + h, s)
    return _finish(controller, path, np.array(ts), np.array(ss), np.array(us), np.array(ms), init_modes,
                   switches, "rk4")


# ---------------------------------------------------------------------------------------------- sampled data
def zoh_propagate(state: np.ndarray, inputs: np.ndarray, tau) -> np.ndarray:
    """Exact solution of (3) after time ``tau`` under inputs ``[u, w]`` held constant.

    ``xi`` and ``theta`` are linear in time; ``x + i y`` is the integral of ``(xi0 + u s) e^{i(theta0 + w s)}``,
    taken in closed form where ``|w tau| > 1`` and by 8-point Gauss-Legendre quadrature otherwise (exact to
    rounding there: the quadrature error is below 1e-20 relative, and the closed form would cancel).
    ``state`` ``(..., n, 4)``, ``inputs`` ``(..., n, 2)``, ``tau`` scalar or broadcastable to ``(..., n)``.
    """
    state = np.asarray(state, dtype=float)
    u, w = inputs[..., 0], inputs[..., 1]
    xi0, th0 = state[..., XI], state[..., THETA]
    tau = np.asarray(tau, dtype=float)
    wt = w * tau
    # Quadrature on [0, tau].
    s = 0.5 * tau[..., None] * (_GL_NODES + 1.0) if tau.ndim else 0.5 * tau * (_GL_NODES + 1.0)
    integrand = (xi0[..., None] + u[..., None] * s) * np.exp(1j * (th0[..., None] + w[..., None] * s))
    quad = 0.5 * tau * np.sum(_GL_WEIGHTS * integrand, axis=-1)
    # Closed form: [(a + b s) E/(i w) + b E / w^2]_0^tau with E = e^{i(c + w s)}.
    big = np.abs(wt) > 1.0
    ws = np.where(big, w, 1.0)
    e0, e1 = np.exp(1j * th0), np.exp(1j * (th0 + ws * tau))
    closed = ((xi0 + u * tau) * e1 - xi0 * e0) / (1j * ws) + u * (e1 - e0) / ws**2
    disp = np.where(big, closed, quad)
    out = np.empty(np.broadcast_shapes(state.shape, wt.shape + (4,)))
    out[..., 0] = state[..., 0] + disp.real
    out[..., 1] = state[..., 1] + disp.imag
    out[..., XI] = xi0 + u * tau
    out[..., THETA] = th0 + wt
    return out


def _simulate_sampled(controller, path, x0, t_final, control_period, output_dt):
    if not (math.isfinite(control_period) and control_period > 0):
        raise InputError(f"simulation.control_period must be > 0 (seconds); got {control_period!r}")
    comm = controller.commutation
    samples = max(1, math.ceil(t_final / control_period - 1e-9))
    sub = max(1, math.ceil(control_period / output_dt - 1e-9))
    mode = initial_mode(x0[:, XI], comm)
    init_modes = mode.copy()
    switches: list[SwitchEvent] = []
    s = x0.copy()
    ts, ss, us, ms = [], [], [], []
    frac = np.arange(sub) / sub
    for k in range(samples):
        t = k * control_period
        period = min(control_period, t_final - t)
        new = next_mode(mode, s[:, XI], comm) if k else mode
        _record_switches(switches, t, mode, new)
        mode = new
        m, dm, ddm = path.evaluate(t)
        inputs, _ = _control(controller, t, s, mode, m, dm, ddm)
        taus = frac * period
        traj = zoh_propagate(s[None], inputs[None], taus[:, None])
        ts.extend(t + taus), ss.extend(traj), us.extend([inputs] * sub), ms.extend([mode] * sub)
        s = zoh_propagate(s, inputs, period)
        _raise_nonfinite(t + period, s)
    # The final sample: state at t_final with the input the controller would apply there.
    new = next_mode(mode, s[:, XI], comm)
    _record_switches(switches, t_final, mode, new)
    m, dm, ddm = path.evaluate(t_final)
    inputs, _ = controller.control(s, new, m, dm, ddm)
    ts.append(t_final), ss.append(s), us.append(inputs), ms.append(new)
    return _finish(controller, path, np.array(ts), np.array(ss), np.array(us), np.array(ms), init_modes,
                   switches, "sampled")
