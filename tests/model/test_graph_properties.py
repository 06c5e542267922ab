"""Properties over random connected formation graphs (hypothesis): valid structure, the closed form, no NaN,
and convergence whenever the analysis says Hurwitz (robots kept moving: the linear regime)."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from tests.model.test_graph import ctrl, moving_start
from tests.theory.test_error_dynamics_graphs import _multiset_gap
from unimarch.errors import SimulationError
from unimarch.model.formation import Formation
from unimarch.model.laws import Gains
from unimarch.model.paths import Parabola, StraightLine
from unimarch.sim.simulate import simulate
from unimarch.theory.closed_form import closed_form_eigenvalues, closed_form_matrices, pinned_laplacian_eigenvalues
from unimarch.theory.error_dynamics import derive_error_dynamics, stability

PATH = StraightLine(start=(0.0, 0.0), velocity=(0.6, 0.25))


@st.composite
def graphs(draw, max_n: int = 6) -> Formation:
    """A random formation graph: every follower follows some robot closer to the leader (so all reach it)
    and, at random, others anywhere (directed cycles), with random weights; offsets from random slots."""
    n = draw(st.integers(2, max_n))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    rank = rng.permutation(n)  # rank[0] leads
    slots = rng.uniform(-1.0, 1.0, size=(n, 2))
    edges = []
    for r in range(1, n):
        i = int(rank[r])
        first = int(rank[rng.integers(0, r)])
        extra = [int(j) for j in rng.permutation(n) if j not in (i, first) and rng.random() < 0.35]
        for j in [first, *extra]:
            edges.append((i, j, float(rng.uniform(0.1, 5.0)), slots[i] - slots[j]))
    return Formation(n=n, edges=edges)


gains_st = st.builds(
    Gains, k0=st.floats(0.5, 10), k1=st.floats(0.3, 10), c0=st.floats(0.5, 10), c1=st.floats(0.5, 10), q0=st.just(2.0)
)


@settings(max_examples=60, deadline=None)
@given(f=graphs())
def test_random_graphs_are_valid_formations(f):
    lam = pinned_laplacian_eigenvalues(f)
    assert np.min(np.abs(lam)) > 0 if lam.size else True  # L invertible: every robot reaches the leader
    assert np.all(lam.real > 0)  # Gershgorin: |lambda - 1| <= 1, lambda != 0
    position = {k: p for p, k in enumerate(f.order)}
    comp = {k: c for c in f.components for k in c}
    for e in f.edges:  # neighbours come first, except inside a directed cycle
        assert position[e.neighbour] < position[e.follower] or comp[e.neighbour] == comp[e.follower]
    m = np.array([0.3, -0.2])
    np.testing.assert_allclose(f.errors(m + f.slots(), m), 0.0, atol=1e-12)
    rows = f.weight_matrix().sum(axis=1)
    np.testing.assert_allclose(np.delete(rows, f.leader), 1.0, rtol=1e-14)


@settings(max_examples=40, deadline=None)
@given(f=graphs(), gains=gains_st, law=st.sampled_from(["eta1", "eta2", "eta3"]))
def test_derived_dynamics_equal_the_closed_form_on_random_graphs(f, gains, law):
    dyn = derive_error_dynamics(ctrl(law, f, gains))
    F, D = closed_form_matrices(law, gains, f)
    scale = 1.0 + max(gains.k0, gains.k1, gains.c0, gains.c1)
    np.testing.assert_allclose(dyn.F, F, atol=1e-9 * scale)
    np.testing.assert_allclose(dyn.D, D, atol=1e-9 * scale)
    # repeated eigenvalues inside one cycle's block split by ~sqrt(eps) in a general eigen-solver
    assert _multiset_gap(stability(dyn).eigenvalues, closed_form_eigenvalues(law, gains, f)) < 1e-6 * scale


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    f=graphs(max_n=5),
    law=st.sampled_from(["eta1", "eta2", "eta3"]),
    seed=st.integers(0, 2**32 - 1),
    method=st.sampled_from(["rk4", "sampled"]),
)
def test_random_graphs_never_give_nan(f, law, seed, method):
    # from rest (eta4 first, commutations), the paper's gains and path: finite results, or a domain error
    rng = np.random.default_rng(seed)
    x0 = np.column_stack(
        [
            f.slots() + rng.normal(scale=0.1, size=(f.n, 2)),
            rng.uniform(-0.05, 0.05, f.n),
            rng.uniform(-np.pi, np.pi, f.n),
        ]
    )
    try:
        res = simulate(ctrl(law, f), Parabola(), x0, 2.0, method=method, dt=0.01, control_period=0.02, output_dt=0.02)
    except SimulationError:
        return
    for name in ("states", "inputs", "errors", "desired"):
        assert np.all(np.isfinite(getattr(res, name))), name


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(f=graphs(max_n=5), gains=gains_st, law=st.sampled_from(["eta1", "eta2", "eta3"]), seed=st.integers(0, 2**32 - 1))
def test_hurwitz_verdicts_converge_in_the_linear_regime(f, gains, law, seed):
    c = ctrl(law, f, gains)
    sigma = stability(derive_error_dynamics(c)).spectral_abscissa
    assume(sigma < -0.3)
    t_final = min(15.0 / -sigma, 40.0)
    x0 = moving_start(f, PATH, np.random.default_rng(seed), scale=0.01)
    res = simulate(c, PATH, x0, t_final, output_dt=0.05)
    assume(not res.switches)  # the linear regime: every robot kept marching
    total = np.linalg.norm(res.errors.reshape(res.t.size, -1), axis=1)
    assert total[-1] < 1e-2 * max(total[0], 1e-3)
