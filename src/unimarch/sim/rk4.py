"""Fixed-step classical RK4, rule (16) applied at the start of each step: the compiled engine's reference."""

from __future__ import annotations

import math

import numpy as np

from ..errors import InputError
from ..model.switching import initial_mode, next_mode
from ..model.unicycle import XI, extended_rhs
from .closed_loop import control_at, limited_rhs
from .progress import RunProgress
from .result import MetricSamples, SimulationResult, SwitchEvent, check_bounded, switch_events, trapezoid_weights
from .settings import step_count

__all__ = ["simulate_rk4"]


def simulate_rk4(controller, path, x0, t_final, dt, output_dt, wheel_limit=None):
    """Classical RK4 at the step ``t_final / step_count(t_final, dt)``; with ``wheel_limit``
    (:class:`~unimarch.sim.testbed.WheelLimit`) the robots realise the saturated ``[v, w]``
    (:func:`~unimarch.sim.closed_loop.limited_rhs`), whose right-hand side is continuous (Lipschitz)."""
    if not (math.isfinite(dt) and dt > 0):
        raise InputError(f"simulation.dt must be > 0 (seconds); got {dt!r}")
    steps = step_count(t_final, dt)
    h = t_final / steps
    every = max(1, int(round(output_dt / h))) if output_dt >= h else 1
    comm = controller.commutation

    def f(t, s, mode):
        m, dm, ddm = path.evaluate(t)
        inputs, _ = control_at(controller, t, s, mode, m, dm, ddm)
        if wheel_limit is None:
            return extended_rhs(s, inputs), inputs
        return limited_rhs(s, inputs, wheel_limit)[0], inputs

    mode = initial_mode(x0[:, XI], comm)
    init_modes = mode.copy()
    switches: list[SwitchEvent] = []
    s = x0.copy()
    ts, ss, us, ms = [], [], [], []
    all_s, all_u = [], []  # every step: the metric samples
    progress = RunProgress("rk4 on the numpy reference", t_final)
    for k in range(steps + 1):
        t = k * h
        progress(t)
        new = next_mode(mode, s[:, XI], comm) if k else mode
        switches.extend(switch_events(t, mode, new))
        mode = new
        k1, inputs = f(t, s, mode)
        all_s.append(s), all_u.append(inputs)
        if k % every == 0 or k == steps:
            ts.append(t), ss.append(s.copy()), us.append(inputs), ms.append(mode.copy())
        if k == steps:
            break
        k2, _ = f(t + h / 2, s + h / 2 * k1, mode)
        k3, _ = f(t + h / 2, s + h / 2 * k2, mode)
        k4, _ = f(t + h, s + h * k3, mode)
        s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        check_bounded(t + h, s)
    t_all = np.arange(steps + 1) * h
    all_s, all_u = np.array(all_s), np.array(all_u)
    ss, us = np.array(ss), np.array(us)
    scale = realised = None
    if wheel_limit is not None:
        scale = wheel_limit.scale(all_s[..., XI], all_u[..., 1])
        realised = wheel_limit.scale(ss[..., XI], us[..., 1])[..., None] * np.stack([ss[..., XI], us[..., 1]], -1)
    samples = MetricSamples.of(
        controller.formation, t_all, trapezoid_weights(t_all), all_s, all_u, path.evaluate(t_all)[0], scale=scale
    )
    return SimulationResult.assemble(
        controller,
        path,
        np.array(ts),
        ss,
        us,
        np.array(ms),
        init_modes,
        switches,
        "rk4",
        samples=samples,
        realised=realised,
    )
