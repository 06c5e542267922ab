"""The linear prediction against nonlinear simulations (robots kept moving, so no commutation)."""

from __future__ import annotations

import numpy as np
import pytest

from tests.analysis_helpers import chain, controller
from unimarch.errors import SimulationError
from unimarch.model.paths import StraightLine
from unimarch.model.unicycle import output_velocity
from unimarch.sim.simulate import simulate
from unimarch.theory.error_dynamics import derive_error_dynamics, linear_error_response, stability

PATH = StraightLine(start=(0.0, 0.0), velocity=(0.6, 0.25))


def _moving_start(formation, rng, scale=0.05):
    """Robots near their slots, already moving roughly with the path (|xi| far above delta)."""
    m, dm, _ = PATH.evaluate(0.0)
    z = m + formation.slots() + rng.normal(scale=scale, size=(formation.n, 2))
    v = dm + rng.normal(scale=scale, size=(formation.n, 2))
    return np.column_stack([z, np.hypot(v[:, 0], v[:, 1]), np.arctan2(v[:, 1], v[:, 0])])


def _initial_errors(formation, x0):
    m, dm, _ = PATH.evaluate(0.0)
    zero = np.zeros((formation.n, 2))
    return (
        formation.errors(x0[:, :2], m),
        formation.errors(output_velocity(x0), dm) - formation.errors(zero, np.zeros(2)),
    )


@pytest.mark.parametrize("law", ["eta1", "eta2", "eta3"])
def test_nonlinear_errors_follow_the_linear_prediction(law):
    formation = chain(4)
    ctrl = controller(law, formation, k0=16.0, k1=8.0, c0=16.0, c1=8.0)  # Sec. 4.3: Jordan chains for eta1/3
    x0 = _moving_start(formation, np.random.default_rng(1))
    res = simulate(ctrl, PATH, x0, 3.0, output_dt=0.01)
    assert not res.switches
    predicted = linear_error_response(derive_error_dynamics(ctrl), *_initial_errors(formation, x0), res.t)
    np.testing.assert_allclose(res.errors, predicted, atol=1e-7)


def test_error_decays_at_the_spectral_abscissa():
    formation = chain(3)
    # eta2 decouples the robots; followers' poles -2, -3, the leader's -1, -2: slowest rate 1/s
    ctrl = controller("eta2", formation, k0=6.0, k1=5.0, c0=2.0, c1=3.0)
    sigma = stability(derive_error_dynamics(ctrl)).spectral_abscissa
    assert sigma == pytest.approx(-1.0)
    x0 = _moving_start(formation, np.random.default_rng(2))
    res = simulate(ctrl, PATH, x0, 9.0, output_dt=0.01)
    assert not res.switches
    total = np.linalg.norm(res.errors.reshape(res.t.size, -1), axis=1)
    late = res.t >= 5.0
    slope = np.polyfit(res.t[late], np.log(total[late]), 1)[0]
    assert slope == pytest.approx(sigma, abs=0.03)


def test_unstable_leader_gain_diverges_in_simulation():
    formation = chain(3)
    ctrl = controller("eta1", formation, c0=-2.0, c1=1.0)  # leader block s^2 + s - 2: roots 1, -2
    spec = stability(derive_error_dynamics(ctrl))
    assert not spec.hurwitz and [b.role for b in spec.offending] == ["leader"]
    x0 = _moving_start(formation, np.random.default_rng(3))
    try:
        res = simulate(ctrl, PATH, x0, 6.0, output_dt=0.01)
    except SimulationError:
        return  # blew up to non-finite: diverged
    total = np.linalg.norm(res.errors.reshape(res.t.size, -1), axis=1)
    assert total[-1] > 20 * total[0]
    late = res.t >= 3.0  # grows at the unstable eigenvalue's rate, +1/s
    slope = np.polyfit(res.t[late], np.log(total[late]), 1)[0]
    assert slope == pytest.approx(spec.spectral_abscissa, abs=0.05)


def test_undamped_followers_do_not_converge_in_simulation():
    formation = chain(3)
    ctrl = controller("eta2", formation, k0=4.0, k1=0.0)  # followers s^2 + 4: roots +-2j
    spec = stability(derive_error_dynamics(ctrl))
    assert not spec.hurwitz and spec.spectral_abscissa == 0.0
    x0 = _moving_start(formation, np.random.default_rng(4), scale=0.02)
    res = simulate(ctrl, PATH, x0, 6.0, output_dt=0.01)
    followers = np.linalg.norm(res.errors[:, :2].reshape(res.t.size, -1), axis=1)
    last = res.t >= 5.0
    assert followers[last].max() > 0.5 * followers[0]


# ---------------------------------------------------------------------------------------------- string stability
@pytest.mark.parametrize("k0, k1", [(5.0, 5.0), (2.0, 1.0), (9.0, 7.0)])
def test_link_gains_are_the_hand_derived_transfer_functions(k0, k1):
    # From the laws with robot and parent marching (docs/analysis.md): eta1 (k1 s + k0), eta2 0, eta3 k0,
    # over s^2 + k1 s + k0; the derivation reads them off the law code, so this is an independent check.
    from scipy.optimize import minimize_scalar

    from unimarch.theory.error_dynamics import link_gains, string_gain

    want = {"eta1": (k1, k0), "eta2": (0.0, 0.0), "eta3": (0.0, k0)}
    for law, (b1, b0) in want.items():
        dyn = derive_error_dynamics(controller(law, chain(5), k0=k0, k1=k1))
        inner = [g for g in link_gains(dyn) if not g.parent_is_leader]
        assert len(inner) == 3
        for g in inner:
            np.testing.assert_allclose(g.numerator, (b1, b0), atol=1e-9)
            np.testing.assert_allclose(g.denominator, (k1, k0), atol=1e-9)

        def neg_mag(w, b1=b1, b0=b0):
            s = 1j * w
            return -abs((b1 * s + b0) / (s * s + k1 * s + k0))

        best = minimize_scalar(neg_mag, bounds=(0.0, 50.0), method="bounded", options={"xatol": 1e-10})
        np.testing.assert_allclose(string_gain(dyn).peak, max(-best.fun, -neg_mag(0.0)), rtol=1e-6)


def test_eta1_loses_a_long_line_that_eta2_holds():
    # The link gain predicts it (eta1 peak 1.128 > 1 at the paper gains, eta2 0); the nonlinear loop with the
    # commutation shows it: 100 robots at rest in a line, 0.3 m apart, on the paper's path (compiled engine).
    from unimarch.config.presets import load_preset
    from unimarch.config.scenario import Scenario
    from unimarch.sim.batch import run_batch
    from unimarch.theory.error_dynamics import string_gain

    data = load_preset("paper-4.1").to_dict()
    n = 100
    rng = np.random.default_rng(0)
    data["formation"] = {"kind": "line", "spacing": 0.3}
    data["robots"] = [
        {"x": -0.3 * (n - 1 - k) + float(rng.normal(0, 0.02)), "y": float(rng.normal(0, 0.02)), "xi": 0.0, "theta": 0.0}
        for k in range(n)
    ]
    final = {}
    for law in ("eta1", "eta2"):
        sc = Scenario.from_dict(data).with_override("controller.law", law)
        # The link gain of a uniform line is every link's, whatever the length: derived on the line's front 3
        # and 10 robots (same law, gains and spacing). On all 100 the derivation took 7 CPU-s for eta1 and 80
        # for eta2 (2026-12-25) and gave the same peak (1.1284281466410062 and 0 at n = 3, 4, 10, 30, 100).
        fronts = [Scenario.from_dict({**data, "robots": data["robots"][-m:]}) for m in (3, 10)]
        peaks = [
            string_gain(derive_error_dynamics(f.with_override("controller.law", law).controller)).peak for f in fronts
        ]
        assert peaks[0] == pytest.approx(peaks[1], rel=1e-12, abs=1e-15)
        assert (peaks[0] > 1.0) == (law == "eta1")
        r = run_batch([sc.controller], [sc.path], sc.initial_state[None], method="rk4", t_final=20.0)
        final[law] = float(r.final_error[0])
    assert final["eta1"] > 1.0  # metres: the formation is lost
    assert final["eta2"] < 1e-5
