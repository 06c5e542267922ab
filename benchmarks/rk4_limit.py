"""The per-core limit of a compiled RK4 run: the kernels' own closed loop with nothing else.

The same vector field (:func:`unimarch.sim.kernels.scalar.closed_loop_field`: the laws (7)-(9), (15)
and the path table), the same sin/cos and the same stage sums as the scalar kernel, and rule (16), but
no metric point, no output point, no time in eta4, no switch log and no divergence check: what a run
of the closed loop costs at least on one core with this arithmetic. ``benchmarks/run.py`` states each
paper-4.1 row's distance from it. Not part of the package (compiled here, not cached).
"""

from __future__ import annotations

import numba
import numpy as np

from unimarch.sim.kernels.integrate import rk4_first, rk4_last, rk4_next
from unimarch.sim.kernels.law import next_mode, path_point
from unimarch.sim.kernels.layout import DELTA, DELTA_EXIT, XI, LawParams
from unimarch.sim.kernels.scalar import closed_loop_field
from unimarch.sim.kernels.trig import shifted_sincos_rows, sincos_rows


@numba.njit(error_model="numpy", nogil=True, fastmath={"contract"})
def limit_rk4(x0, mode, law, formation, thresholds, table, h, steps):
    """RK4 of one run over ``steps`` steps; returns the final state."""
    s = x0.copy()
    n = s.shape[0]
    stage, deriv, total = np.empty_like(s), np.empty_like(s), np.empty_like(s)
    size = s.size
    flat_s, flat_stage, flat_d, flat_t = s.reshape(size), stage.reshape(size), deriv.reshape(size), total.reshape(size)
    inp, scratch, acc = np.empty((n, 2)), np.empty((n, 2)), np.empty((n, 2))
    c0, s0, c, sn = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    for k in range(steps):
        if k > 0:
            for i in range(n):
                mode[i] = next_mode(mode[i], s[i, XI], thresholds[DELTA], thresholds[DELTA_EXIT])
        sincos_rows(s, c0, s0)
        closed_loop_field(s, mode, formation, law, path_point(table, 2 * k), c0, s0, deriv, inp, acc)
        rk4_first(flat_s, flat_d, flat_t, flat_stage, h / 2)
        shifted_sincos_rows(stage, c0, s0, deriv, h / 2, c, sn)
        closed_loop_field(stage, mode, formation, law, path_point(table, 2 * k + 1), c, sn, deriv, scratch, acc)
        rk4_next(flat_s, flat_d, flat_t, flat_stage, h / 2)
        shifted_sincos_rows(stage, c0, s0, deriv, h / 2, c, sn)
        closed_loop_field(stage, mode, formation, law, path_point(table, 2 * k + 1), c, sn, deriv, scratch, acc)
        rk4_next(flat_s, flat_d, flat_t, flat_stage, h)
        shifted_sincos_rows(stage, c0, s0, deriv, h, c, sn)
        closed_loop_field(stage, mode, formation, law, path_point(table, 2 * k + 2), c, sn, deriv, scratch, acc)
        rk4_last(flat_s, flat_d, flat_t, h / 6)
    return s


def limit_case(controller, path, x0, t_final: float, dt: float = 0.001):
    """A callable that runs :func:`limit_rk4` for one run as ``run_batch(method="rk4")`` would set it up."""
    from unimarch.sim.batch import Grid, _bodies, _runs, _tables, kernel_formation

    grid = Grid.build("rk4", float(t_final), dt=dt, output_dt=0.002, control_period=0.02)
    x0s = np.ascontiguousarray(x0[None], dtype=float)
    tab, tab_idx = _tables([controller], [path], grid)
    runs, law = _runs([controller], x0s, tab_idx, _bodies(None, 1))
    one = LawParams(offsets=law.offsets[0], gains=law.gains[0], law=law.law[0], raw=law.raw[0])
    formation = kernel_formation(controller.formation)

    def run():
        return limit_rk4(runs.x0[0], runs.modes[0].copy(), one, formation, runs.thresholds[0], tab[0], grid.h,
                         grid.steps)

    return run
