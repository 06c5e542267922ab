"""The experiment's sampled-data loop: zero-order hold at ``control_period``, the plant integrated exactly.

Every ``control_period`` the controller reads the state, applies rule (16) and computes ``[u, w]``, which
are held until the next sample. Between samples the plant (3) is integrated in closed form
(:func:`~unimarch.model.unicycle.zoh_propagate`), so the only discretisation is the controller's.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InputError
from ..model.switching import initial_mode, next_mode
from ..model.unicycle import XI, zoh_propagate
from .closed_loop import control_at
from .progress import RunProgress
from .result import (
    METRIC_SUBSTEPS,
    MetricSamples,
    SimulationResult,
    SwitchEvent,
    check_bounded,
    switch_events,
    trapezoid_weights,
)
from .settings import step_count

__all__ = ["simulate_sampled"]


def simulate_sampled(controller, path, x0, t_final, control_period, output_dt):
    if not (math.isfinite(control_period) and control_period > 0):
        raise InputError(f"simulation.control_period must be > 0 (seconds); got {control_period!r}")
    comm = controller.commutation
    samples = step_count(t_final, control_period)
    sub = step_count(control_period, output_dt)
    mode = initial_mode(x0[:, XI], comm)
    init_modes = mode.copy()
    switches: list[SwitchEvent] = []
    s = x0.copy()
    ts, ss, us, ms = [], [], [], []
    frac = np.arange(sub) / sub
    qfrac = np.arange(METRIC_SUBSTEPS) / METRIC_SUBSTEPS
    qt, qs, qu = [], [], []  # the metric samples: METRIC_SUBSTEPS points per period, whatever output_dt
    progress = RunProgress("sampled on the numpy reference", t_final)
    for k in range(samples):
        t = k * control_period
        progress(t)
        period = min(control_period, t_final - t)
        new = next_mode(mode, s[:, XI], comm) if k else mode
        switches.extend(switch_events(t, mode, new))
        mode = new
        m, dm, ddm = path.evaluate(t)
        inputs, _ = control_at(controller, t, s, mode, m, dm, ddm)
        taus = frac * period
        traj = zoh_propagate(s[None], inputs[None], taus[:, None])
        ts.extend(t + taus), ss.extend(traj), us.extend([inputs] * sub), ms.extend([mode] * sub)
        qtaus = qfrac * period
        qt.extend(t + qtaus), qs.extend(zoh_propagate(s[None], inputs[None], qtaus[:, None]))
        qu.extend([inputs] * METRIC_SUBSTEPS)
        s = zoh_propagate(s, inputs, period)
        check_bounded(t + period, s)
    # The final sample: state at t_final with the input the controller would apply there.
    new = next_mode(mode, s[:, XI], comm)
    switches.extend(switch_events(t_final, mode, new))
    m, dm, ddm = path.evaluate(t_final)
    inputs, _ = controller.control(s, new, m, dm, ddm)
    ts.append(t_final), ss.append(s), us.append(inputs), ms.append(new)
    qt.append(t_final), qs.append(s), qu.append(inputs)
    qt = np.array(qt)
    samples = MetricSamples.of(
        controller.formation, qt, trapezoid_weights(qt), np.array(qs), np.array(qu), path.evaluate(qt)[0]
    )
    return SimulationResult.assemble(
        controller,
        path,
        np.array(ts),
        np.array(ss),
        np.array(us),
        np.array(ms),
        init_modes,
        switches,
        "sampled",
        samples=samples,
    )
