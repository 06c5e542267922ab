"""Derived error dynamics (eqs. 10-12) against independent oracles.

Oracles: roots of the gain polynomials s^2 + k1 s + k0, s^2 + c1 s + c0 (numpy.roots) and the determinant
det(sI - M) at random s; the matrices written out by hand from the laws' brackets (7)-(9) for trees;
a finite-difference Jacobian of the *simulated* nonlinear closed loop.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.analysis_helpers import chain, controller, tree
from unimarch.model.paths import Parabola
from unimarch.model.unicycle import output_velocity
from unimarch.sim.simulate import simulate
from unimarch.theory.error_dynamics import block_roots, derive_error_dynamics, stability

LAWS = ("eta1", "eta2", "eta3")
gain = st.floats(0.05, 50.0)


def _multiset_close(a, b, tol):
    """Greedy matching of two multisets of complex numbers."""
    a, b = list(a), list(b)
    assert len(a) == len(b)
    for x in a:
        j = int(np.argmin([abs(x - y) for y in b]))
        assert abs(x - b[j]) <= tol * (1 + abs(x)), (x, b[j])
        b.pop(j)


@settings(max_examples=40, deadline=None)
@given(law=st.sampled_from(LAWS), n=st.integers(1, 8), k0=gain, k1=gain, c0=gain, c1=gain)
def test_eigenvalues_are_roots_of_the_gain_polynomials(law, n, k0, k1, c0, c1):
    dyn = derive_error_dynamics(controller(law, chain(n), k0, k1, c0, c1))
    spec = stability(dyn)
    expected = list(np.roots([1, k1, k0])) * (n - 1) + list(np.roots([1, c1, c0]))
    # np.roots splits a double root by ~sqrt(eps); compare with a tolerance that allows for it
    _multiset_close(spec.eigenvalues, expected, 1e-6)
    assert spec.hurwitz and spec.block_triangular
    # multiplicities, without eigen-solvers: det(sI - M) = p_k(s)^(n-1) p_c(s) at random complex s
    # (s in the right half-plane, at distance >= 1 from every root, so the determinant is well conditioned)
    rng = np.random.default_rng(n)
    for s in 1 + np.abs(rng.normal(size=3)) + 1j * rng.normal(size=3):
        det = np.linalg.det(s * np.eye(2 * n) - dyn.M)
        poly = (s * s + k1 * s + k0) ** (n - 1) * (s * s + c1 * s + c0)
        assert det == pytest.approx(poly, rel=1e-8)


@settings(max_examples=40, deadline=None)
@given(
    law=st.sampled_from(LAWS),
    n=st.integers(2, 6),
    data=st.data(),
    gains=st.tuples(*[st.sampled_from([-2.0, -0.5, 0.0, 0.7, 3.0])] * 4),
)
def test_hurwitz_verdict_matches_routh_hurwitz(law, n, data, gains):
    k0, k1, c0, c1 = gains
    perm = data.draw(st.permutations(range(n)))
    ranks = data.draw(st.lists(st.integers(0, 100), min_size=n - 1, max_size=n - 1))
    dyn = derive_error_dynamics(controller(law, tree(ranks, perm), k0, k1, c0, c1))
    spec = stability(dyn)
    followers_ok, leader_ok = k0 > 0 and k1 > 0, c0 > 0 and c1 > 0
    assert spec.hurwitz == (followers_ok and leader_ok)
    offending = {b.role for b in spec.offending}
    assert ("follower" in offending) == (not followers_ok)
    assert ("leader" in offending) == (not leader_ok)
    assert spec.spectral_abscissa == pytest.approx(
        max(r.real for a, b in ((k0, k1), (c0, c1)) for r in np.roots([1, b, a])), abs=1e-6
    )


def _hand_written(law, formation, k0, k1, c0, c1):
    """F, D written out from the brackets of eqs. (7)-(9), with e_k'' = z_k'' - z_parent''."""
    n = formation.n
    F, D = np.zeros((n, n)), np.zeros((n, n))
    leader = formation.leader
    F[leader, leader], D[leader, leader] = -c1, -c0
    for k, p in enumerate(formation.parents):
        if p < 0:
            continue
        F[k, k], D[k, k] = -k1, -k0
        p_lead = p == leader
        if law == "eta1":  # a_k - a_p with z_k' - z_p' = e_k'
            F[k, p], D[k, p] = (c1, c0) if p_lead else (k1, k0)
        elif law == "eta3":  # z_k' - m' = sum of e' over k and its ancestors
            F[k, p], D[k, p] = (c1 - k1, c0) if p_lead else (0.0, k0)
    return F, D


@settings(max_examples=30, deadline=None)
@given(law=st.sampled_from(LAWS), n=st.integers(1, 7), data=st.data(), k0=gain, k1=gain, c0=gain, c1=gain)
def test_trees_plug_into_the_same_derivation(law, n, data, k0, k1, c0, c1):
    perm = data.draw(st.permutations(range(n)))
    ranks = data.draw(st.lists(st.integers(0, 100), min_size=max(n - 1, 0), max_size=max(n - 1, 0)))
    formation = tree(ranks, perm)
    dyn = derive_error_dynamics(controller(law, formation, k0, k1, c0, c1))
    F, D = _hand_written(law, formation, k0, k1, c0, c1)
    np.testing.assert_allclose(dyn.F, F, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(dyn.D, D, rtol=1e-10, atol=1e-10)
    assert stability(dyn).block_triangular


def test_double_roots_are_exact():
    assert block_roots(8.0, 16.0) == (-4 + 0j, -4 + 0j)
    r = block_roots(0.0, -4.0)
    assert sorted(x.real for x in r) == [-2.0, 2.0]


def _errors_and_rates(formation, path, state):
    m, dm, _ = path.evaluate(0.0)
    zero = np.zeros((formation.n, 2))
    e = formation.errors(state[:, :2], m)
    e_dot = formation.errors(output_velocity(state), dm) - formation.errors(zero, np.zeros(2))
    return np.concatenate([e.ravel(), e_dot.ravel()])


def _simulated_e_ddot(ctrl, path, state, tau):
    """e'' at t = 0 by differencing e' along a simulated (RK4) nonlinear trajectory."""
    res = simulate(ctrl, path, state, 2 * tau, method="rk4", dt=tau, output_dt=tau)
    assert not res.switches and np.all(res.modes == 0)
    zero = np.zeros((ctrl.n, 2))
    b0 = ctrl.formation.errors(zero, np.zeros(2))
    rates = [ctrl.formation.errors(output_velocity(res.states[j]), res.path[j, 1]) - b0 for j in range(3)]
    return ((-3 * rates[0] + 4 * rates[1] - rates[2]) / (2 * tau)).ravel()


@pytest.mark.parametrize(
    "law,formation",
    [("eta1", chain(3)), ("eta2", chain(3)), ("eta3", chain(3)), ("eta3", tree([0, 0, 1], [2, 0, 3, 1]))],
)
def test_matches_finite_difference_jacobian_of_the_simulated_closed_loop(law, formation):
    ctrl = controller(law, formation, k0=2.0, k1=3.0, c0=5.0, c1=7.0)
    path = Parabola()
    n = formation.n
    rng = np.random.default_rng(7)
    state = np.column_stack(
        [rng.normal(scale=0.5, size=(n, 2)), rng.uniform(0.6, 1.2, n), rng.uniform(-np.pi, np.pi, n)]
    )
    eps, tau = 1e-5, 1e-3
    J_acc, J_err = np.empty((2 * n, 4 * n)), np.empty((4 * n, 4 * n))
    for j in range(4 * n):
        d = np.zeros(4 * n)
        d[j] = eps
        plus, minus = state + d.reshape(n, 4), state - d.reshape(n, 4)
        acc = [_simulated_e_ddot(ctrl, path, s, tau) for s in (plus, minus)]
        err = [_errors_and_rates(formation, path, s) for s in (plus, minus)]
        J_acc[:, j] = (acc[0] - acc[1]) / (2 * eps)
        J_err[:, j] = (err[0] - err[1]) / (2 * eps)
    DF = J_acc @ np.linalg.inv(J_err)  # e'' = [D (x) I2, F (x) I2] [e; e']
    dyn = derive_error_dynamics(ctrl)
    np.testing.assert_allclose(DF[:, : 2 * n], np.kron(dyn.D, np.eye(2)), atol=2e-3)
    np.testing.assert_allclose(DF[:, 2 * n :], np.kron(dyn.F, np.eye(2)), atol=2e-3)


@pytest.mark.parametrize("n", [1, 2, 4])
def test_jordan_chains_of_equal_gains(n):
    """Sec. 4.3's k = c (double pole -4): eta1/eta3 chain every block into one Jordan block of size 2n,
    eta2 keeps the robots decoupled (blocks of size 2, the critically damped pair)."""
    from unimarch.theory.error_dynamics import jordan_index

    for law, size in (("eta1", 2 * n), ("eta2", 2), ("eta3", 2 * n)):
        dyn = derive_error_dynamics(controller(law, chain(n), 16.0, 8.0, 16.0, 8.0))
        [(ev, mult, index)] = jordan_index(dyn.M, stability(dyn).eigenvalues)
        assert ev == -4 and mult == 2 * n and index == size
    dyn = derive_error_dynamics(controller("eta2", chain(n), 6.0, 5.0, 2.0, 3.0))  # distinct roots
    assert all(index == 1 for _, _, index in jordan_index(dyn.M, stability(dyn).eigenvalues))
