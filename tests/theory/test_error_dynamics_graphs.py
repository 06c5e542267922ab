"""Stability per graph: the error dynamics derived from the law code against the closed form of the pinned
normalised Laplacian (docs/graphs.md), against the simulated decay, and weights that change the verdict and
the string gain."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.model.test_graph import ctrl, moving_start, ring
from unimarch.cli.main import main
from unimarch.config.presets import load_preset
from unimarch.model.formation import Formation
from unimarch.model.laws import Gains
from unimarch.model.paths import StraightLine
from unimarch.model.unicycle import output_velocity
from unimarch.sim.simulate import simulate
from unimarch.theory.closed_form import (
    closed_form_eigenvalues,
    closed_form_matrices,
    pinned_laplacian_eigenvalues,
    quadratic_hurwitz,
    quadratic_roots,
)
from unimarch.theory.error_dynamics import derive_error_dynamics, linear_error_response, stability, string_gain

PATH = StraightLine(start=(0.0, 0.0), velocity=(0.6, 0.25))
LAWS = ("eta1", "eta2", "eta3")
G = Gains(k0=2.0, k1=3.0, c0=5.0, c1=7.0, q0=1.0)  # distinct, so that no two symbols coincide


def examples() -> dict[str, Formation]:
    return {
        "ring": ring(2.0),
        "graph-5": load_preset("graph-5").controller.formation,
        "braced": Formation.shape("wedge", 6, 0.3, neighbours="two-ahead", weights=(2.0, 1.0)),
        "platoon": Formation.shape("line", 5, 0.3, neighbours="both-sides", weights=(1.0, 0.5)),
        "plf": Formation.shape("line", 4, 0.3, neighbours="ahead+leader", weights=(1.0, 3.0)),
        "tree": Formation(parents=(2, 4, 4, 5, -1, 4), offsets=np.zeros((6, 2))),
    }


def _multiset_gap(a, b) -> float:
    from scipy.optimize import linear_sum_assignment

    cost = np.abs(np.asarray(a)[:, None] - np.asarray(b)[None, :])
    r, c = linear_sum_assignment(cost)
    return float(cost[r, c].max())


@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize("name", ["ring", "graph-5", "braced", "platoon", "plf", "tree"])
def test_derived_error_dynamics_are_the_closed_form(law, name):
    f = examples()[name]
    dyn = derive_error_dynamics(ctrl(law, f, G))
    F, D = closed_form_matrices(law, G, f)
    np.testing.assert_allclose(dyn.F, F, atol=1e-9)  # 12 significant digits kept by the extraction
    np.testing.assert_allclose(dyn.D, D, atol=1e-9)
    spec = stability(dyn)
    assert _multiset_gap(spec.eigenvalues, closed_form_eigenvalues(law, G, f)) < 1e-8
    # directed cycles are separate blocks of M except under eta2, which decouples the robots
    cyclic = [c for c in f.components if len(c) > 1]
    assert [c.robots for c in spec.cycles] == ([] if law == "eta2" else [tuple(c) for c in cyclic])


def test_acyclic_graphs_have_the_chains_spectrum_whatever_the_weights():
    for name in ("graph-5", "braced", "plf", "tree"):
        lam = pinned_laplacian_eigenvalues(examples()[name])
        assert np.all(lam == 1.0)


@pytest.mark.parametrize("w", [0.3, 1.0, 4.0])
def test_the_rings_laplacian_is_a_circulant(w):
    # L = I - rho P on the ring (P the cyclic shift, rho = w / (1 + w)): lambda_k = 1 - rho e^(2 pi i k / 3)
    rho = w / (1.0 + w)
    want = 1.0 - rho * np.exp(2j * np.pi * np.arange(3) / 3)
    assert _multiset_gap(pinned_laplacian_eigenvalues(ring(w)), want) < 1e-14


@settings(max_examples=300, deadline=None)
@given(
    b=st.complex_numbers(max_magnitude=20, allow_nan=False, allow_infinity=False),
    a=st.complex_numbers(max_magnitude=20, allow_nan=False, allow_infinity=False),
)
def test_complex_routh_hurwitz_agrees_with_the_roots(b, a):
    roots = quadratic_roots(b, a)
    assert _multiset_gap(np.roots([1, b, a]), roots) <= 1e-6 * (1 + abs(b) + abs(a))
    margin = max(r.real for r in roots)
    if abs(margin) > 1e-6 * (1 + abs(b) + abs(a)):
        assert quadratic_hurwitz(b, a) == (margin < 0)


def _critical_ring_weight(k0: float, k1: float) -> float:
    """eta3 on the ring: s^2 + k1 s + k0 lambda is Hurwitz iff k1^2 Re(lambda) > k0 Im(lambda)^2; with
    lambda = 1 + rho/2 - j rho sqrt(3)/2 the boundary is 3 k0 rho^2 / 4 - k1^2 rho / 2 - k1^2 = 0."""
    rho = (k1**2 / 2 + math.sqrt(k1**4 / 4 + 3 * k0 * k1**2)) / (1.5 * k0)
    return rho / (1.0 - rho)


def test_a_weight_on_the_directed_cycle_changes_the_verdict():
    k0, k1 = 5.0, 1.0
    gains = Gains(k0=k0, k1=k1, c0=3.0, c1=5.0, q0=2.0)
    w_star = _critical_ring_weight(k0, k1)
    assert w_star == pytest.approx(1.4233, abs=1e-4)  # docs/graphs.md
    for w, hurwitz in ((0.97 * w_star, True), (1.03 * w_star, False)):
        spec = stability(derive_error_dynamics(ctrl("eta3", ring(w), gains)))
        assert spec.hurwitz == hurwitz
        assert not spec.cycles[0].hurwitz == (not hurwitz)
        # eta2 on the same graph is graph-independent: s^2 + k1 s + k0 (roots -0.5 +- 2.18j) and the leader's
        eta2 = stability(derive_error_dynamics(ctrl("eta2", ring(w), gains)))
        assert eta2.hurwitz and eta2.spectral_abscissa == pytest.approx(-0.5, abs=1e-12)
    # eta1 keeps the verdict for any weight at k1^2/k0 = 0.2 > 1/6, the supremum of Im^2 / (Re |lambda|^2)
    for w in (0.5, 5.0, 100.0):
        assert stability(derive_error_dynamics(ctrl("eta1", ring(w), gains))).hurwitz
    # ... and loses it for large weights at k1 = 0.8 (k1^2/k0 = 0.128)
    slow = Gains(k0=5.0, k1=0.8, c0=3.0, c1=5.0, q0=2.0)
    assert not stability(derive_error_dynamics(ctrl("eta1", ring(100.0), slow))).hurwitz
    assert stability(derive_error_dynamics(ctrl("eta1", ring(0.5), slow))).hurwitz


def _total(res):
    return np.linalg.norm(res.errors.reshape(res.t.size, -1), axis=1)


@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize("name", ["ring", "graph-5", "platoon"])
def test_nonlinear_errors_on_a_graph_follow_the_linear_prediction(law, name):
    f = examples()[name]
    c = ctrl(law, f, Gains(k0=16.0, k1=8.0, c0=16.0, c1=8.0, q0=2.0))
    x0 = moving_start(f, PATH, np.random.default_rng(1))
    res = simulate(c, PATH, x0, 3.0, output_dt=0.01)
    assert not res.switches
    m, dm, _ = PATH.evaluate(0.0)
    e0 = f.errors(x0[:, :2], m)
    e0_dot = f.errors(output_velocity(x0), dm) - f.errors(np.zeros((f.n, 2)), np.zeros(2))
    predicted = linear_error_response(derive_error_dynamics(c), e0, e0_dot, res.t)
    np.testing.assert_allclose(res.errors, predicted, atol=1e-7)


@pytest.mark.parametrize("w, law, k1", [(4.0, "eta3", 1.0), (1.0, "eta1", 1.0), (1.0, "eta3", 1.0)])
def test_the_error_decays_or_grows_at_the_spectral_abscissa(w, law, k1):
    gains = Gains(k0=5.0, k1=k1, c0=3.0, c1=5.0, q0=2.0)
    c = ctrl(law, ring(w), gains)
    sigma = stability(derive_error_dynamics(c)).spectral_abscissa
    x0 = moving_start(ring(w), PATH, np.random.default_rng(2), scale=0.01)
    res = simulate(c, PATH, x0, 14.0, output_dt=0.02)
    assert not res.switches
    late = res.t >= 7.0
    slope = np.polyfit(res.t[late], np.log(_total(res)[late]), 1)[0]
    assert slope == pytest.approx(sigma, abs=0.02)
    assert (_total(res)[-1] > _total(res)[0]) == (sigma > 0)


def _link_peak(k0: float, k1: float) -> float:
    w = np.concatenate([[0.0], np.logspace(-4, 4, 40_001)])
    s = 1j * w
    return float(np.max(np.abs((k1 * s + k0) / (s * s + k1 * s + k0))))


@pytest.mark.parametrize("beta", [0.0, 0.1, 0.2, 1.0])
def test_looking_at_the_leader_too_divides_the_string_gain(beta):
    # predecessor-leader following on a line under eta1: G_ij = W_ij (k1 s + k0) / (s^2 + k1 s + k0), so the
    # follower-to-follower gain is 1.128 / (1 + beta) at the paper's gains: string stable from beta = 0.128
    f = (
        Formation.shape("line", 5, 0.3)
        if beta == 0
        else Formation.shape("line", 5, 0.3, neighbours="ahead+leader", weights=(1.0, beta))
    )
    gains = Gains(k0=5.0, k1=5.0, c0=3.0, c1=5.0, q0=2.0)
    sg = string_gain(derive_error_dynamics(ctrl("eta1", f, gains)))
    assert sg.peak == pytest.approx(_link_peak(5.0, 5.0) / (1.0 + beta), rel=1e-9)
    assert (sg.peak <= 1.0) == (beta >= 0.1284)


def test_a_follower_with_two_follower_neighbours_sums_their_gains():
    f = Formation.shape("wedge", 6, 0.3, neighbours="two-ahead", weights=(2.0, 1.0))
    dyn = derive_error_dynamics(ctrl("eta1", f))
    sg = string_gain(dyn)
    assert len(sg.neighbours) == 2
    assert sg.peak == pytest.approx(_link_peak(5.0, 5.0), rel=1e-9)  # 2/3 + 1/3 of the same link


def test_analyze_reports_the_graph(capsys):
    assert main(["analyze", "--preset", "graph-5", "--law", "eta1", "--no-simulate", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["formation"]["kind"] == "graph" and not rep["formation"]["is_tree"]
    assert len(rep["formation"]["edges"]) == 6 and "parents" not in rep["formation"]
    assert rep["graph"]["agrees"] and rep["graph"]["pinned_laplacian_eigenvalues"] == [[1.0, 0.0]] * 4
    assert rep["hurwitz"] and rep["string_gain"]["link"] == "R4, R3 -> R2"
    assert [lk["weight"] for lk in rep["links"][:2]] == pytest.approx([2 / 3, 1 / 3])


def test_analyze_of_a_ring_names_the_cycle_and_its_verdict(tmp_path, capsys):
    import tomli_w

    data = load_preset("graph-5").to_dict()
    f = ring(4.0)
    data["formation"] = f.to_spec()
    data["robots"] = [{"x": float(x), "y": float(y)} for x, y in f.slots()]
    data["controller"] |= {"law": "eta3", "k1": 1.0}
    file = tmp_path / "ring.toml"
    file.write_text(tomli_w.dumps(data))
    assert main(["analyze", str(file), "--no-simulate"]) == 0
    text = capsys.readouterr().out
    assert "directed cycle R1, R2, R3 (one block of M, NOT Hurwitz)" in text
    assert "verdict: not Hurwitz (unstable)" in text and "agrees with the derived eigenvalues" in text
    assert "lambda = 0.2" in text
    # the string-gain line does not contradict the verdict, and a robot's own diagonal entry is not offered as
    # a factor of the spectrum when cycles couple the robots (found by a new-user review)
    assert "string instability" in text and "although M is Hurwitz" not in text
    assert "per-robot diagonal entries of M (eq. 12; M is NOT block triangular" in text
    assert "diagonal blocks of M" not in text and "settles in" not in text
