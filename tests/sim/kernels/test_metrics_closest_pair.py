"""The scalar kernels' closest pair from SWEEP_FROM robots (a sweep with a movement bound) against all pairs.

Oracle: numpy over ``numpy.triu_indices`` (every pair; the first of equal minima, as the reference's
:func:`unimarch.sim.proximity.closest_pairs`). Layouts: scattered, clustered, spread along either axis,
lattices (many equal distances, shuffled so index and space orders differ), coincident robots, n = 1, 2.
Exact calls (``floor = inf``) must give the oracle's pair and distance; calls with a floor may return a
bound (pair ``-1``) only where the true distance is at least the floor and the bound below it.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("numba")

from unimarch.sim.kernels.cache import compiled  # noqa: E402
from unimarch.sim.kernels.layout import MIN_DISTANCE, RUN_METRICS  # noqa: E402
from unimarch.sim.kernels.metrics import SWEEP_FROM, new_sweep, rows_nearest_pair  # noqa: E402


@compiled
def _sweep(n):
    return new_sweep(n)


@compiled
def _closest(s, sweep, run, contact, first, exact):
    return rows_nearest_pair(s, sweep, run, contact, first, exact)


def _nearest(s, sweep, floor):
    """The kernels' closest pair of ``s`` with the sweep: exact for ``floor = inf``, else with ``floor``
    the closest approach so far (no contact distance)."""
    run = np.zeros((RUN_METRICS, 1))
    run[MIN_DISTANCE, 0] = floor
    return _closest(s, sweep, run, np.nan, False, floor == np.inf)


def _oracle(z):
    n = z.shape[0]
    if n < 2:
        return np.inf, -1, -1
    i, j = np.triu_indices(n, 1)
    d = z[i] - z[j]
    d2 = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]
    best = int(np.argmin(d2))
    return d2[best], int(i[best]), int(j[best])


def _layout(kind, n, rng, trial):
    if kind == "scattered":
        return rng.uniform(-1, 1, (n, 2))
    if kind == "clustered":  # a few tight clusters far apart
        centres = rng.uniform(-5, 5, (4, 2))
        return centres[rng.integers(0, 4, n)] + rng.normal(0, 1e-3, (n, 2))
    if kind == "spread_x":
        return np.column_stack([np.arange(n) * 0.3 + rng.normal(0, 0.02, n), rng.normal(0, 0.02, n)])
    if kind == "spread_y":
        return np.column_stack([rng.normal(0, 0.02, n), np.arange(n) * 0.3 + rng.normal(0, 0.02, n)])
    if kind == "lattice":
        side = int(np.ceil(np.sqrt(n)))
        g = np.array([(a, b) for a in range(side) for b in range(side)], dtype=float)[:n] * 0.25
        return g[rng.permutation(n)] + (trial % 3) * 0.5
    # coincident: copies of a few points (distance 0 ties), the rest scattered
    z = rng.uniform(-1, 1, (n, 2))
    z[rng.choice(n, min(n, max(2, n // 4)), replace=False)] = z[0]
    return z


def _state(z):
    return np.ascontiguousarray(np.column_stack([z, np.zeros((z.shape[0], 2))]))


@pytest.mark.parametrize("kind", ["scattered", "clustered", "spread_x", "spread_y", "lattice", "coincident"])
@pytest.mark.parametrize("n", [1, 2, 3, SWEEP_FROM, 97])
def test_exact_calls_give_the_all_pairs_pair_and_distance(kind, n):
    """Fresh positions every call, the orders kept from call to call as in a run."""
    rng = np.random.default_rng(n * 7 + len(kind))
    sweep = _sweep(n)
    for trial in range(25):
        z = _layout(kind, n, rng, trial)
        d2, i, j = _nearest(_state(z), sweep, np.inf)
        want = _oracle(z)
        assert (i, j) == want[1:], (kind, n, trial)
        if n < 2:
            assert d2 == np.inf
        else:
            # the kernels may fuse dx*dx + dy*dy (one rounding less than numpy)
            assert d2 == pytest.approx(want[0], rel=4e-16, abs=0.0)
        assert all(sorted(row) == list(range(n)) for row in sweep.order)


@pytest.mark.parametrize("spread", [0.01, 0.3])
def test_a_bound_stands_in_only_where_the_true_distance_cannot_count(spread):
    """A random walk of 200 robots (bunched or spread, steps of 0.1 to 3 mm), the floor the closest
    approach so far."""
    rng = np.random.default_rng(11)
    n = 200
    z = np.column_stack([np.arange(n) * spread, rng.normal(0, spread, n)])
    sweep = _sweep(n)
    closest, bounded = np.inf, 0
    for step in range(300):
        z += rng.normal(0, [1e-4, 3e-3][step % 2], (n, 2))
        floor = np.inf if step == 0 else closest
        d2, i, j = _nearest(_state(z), sweep, floor)
        want = _oracle(z)
        if i == -1:
            bounded += 1
            assert np.sqrt(want[0]) >= floor and d2 <= want[0]
        else:
            assert (i, j) == want[1:] and d2 == pytest.approx(want[0], rel=4e-16, abs=0.0)
        closest = min(closest, np.sqrt(d2))
    assert bounded < 300 and (bounded > 0 or spread < 0.1)  # spread out: the bound is taken too


@pytest.mark.parametrize("method", ["rk4", "sampled"])
def test_a_large_formation_graph_reports_the_references_closest_approach(method):
    """30 robots on a formation graph (each follows the next two; the scalar kernels' graph forms with the
    sweep) against the numpy reference's proximity."""
    from unimarch.config.presets import load_preset
    from unimarch.config.scenario import Scenario
    from unimarch.sim.batch import run_batch
    from unimarch.sim.metrics import compute_metrics
    from unimarch.sim.simulate import simulate

    n = 30
    rng = np.random.default_rng(3)
    data = load_preset("graph-5").to_dict()
    edges = [{"robot": k, "neighbour": k + 1, "weight": 1.0, "offset": [-0.3, 0.0]} for k in range(1, n)]
    edges += [{"robot": k, "neighbour": k + 2, "weight": 0.5, "offset": [-0.6, 0.0]} for k in range(1, n - 1)]
    data["formation"] = {"kind": "graph", "edges": edges}
    data["robots"] = [
        {"x": -0.3 * (n - k) + float(rng.normal(0, 0.05)), "y": float(rng.normal(0, 0.05)), "xi": 0.0, "theta": 0.0}
        for k in range(1, n + 1)
    ]
    sc = Scenario.from_dict(data)
    c, p, x0 = sc.controller, sc.path, sc.initial_state
    want = compute_metrics(simulate(c, p, x0, 0.5, method=method, engine="numpy", output_dt=0.1))["proximity"]
    b = run_batch([c], [p], x0[None], method=method, t_final=0.5, kernel="scalar")
    assert b.min_distance[0] == pytest.approx(want["min_distance"], rel=1e-9)
    assert [f"R{int(q) + 1}" for q in b.min_distance_pair[0]] == want["min_distance_pair"]
    assert b.min_distance_t[0] == pytest.approx(want["min_distance_t"], abs=1e-12)
