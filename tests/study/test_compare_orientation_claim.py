"""The paper's claim measured: its laws drive the orientation disagreement max_ij |theta_i - theta_j| to zero;
the front-point law (its ref. [7]) does not control the heading. What the measurements say:

* eta1-eta3 on Sec. 4.1's set-up and on random circle scenarios: the disagreement goes to zero.
* The front point on a circle, with eq. (5)'s world-frame offsets: the disagreement goes to zero as well (every
  front point moves with m', so every heading obeys the same theta' = (V/l) sin(phi - theta)); the curvature sets
  where the common heading settles, arcsin(l kappa) behind the tangent, not a disagreement.
* The front point on Sec. 4.1's parabola, whose speed falls to zero and reverses every 5 s: the disagreement never
  settles, it swings up to about pi (robots end up on different periodic heading orbits).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from unimarch.config.presets import load_preset
from unimarch.config.scenario import Scenario
from unimarch.model.formation import Formation
from unimarch.model.paths import Circle
from unimarch.study.compare import orientation_disagreement as disagreement


def _paper(law, **over):
    items = [("controller.law", law), ("simulation.method", "rk4")] + list(over.items())
    return load_preset("paper-4.1").with_overrides(items)


def test_the_paper_laws_drive_the_orientation_disagreement_to_zero_on_section_4_1():
    for law, final in (("eta1", 1e-6), ("eta2", 1e-8), ("eta3", 1e-4)):
        res = _paper(law).run()
        d = disagreement(res.states[..., 3])
        assert d[-1] < final, (law, d[-1])  # measured 6.3e-8, 1.7e-11, 4.6e-6 rad at t_f = 20 s
        assert np.max(d[res.t >= 15.0]) < 1e3 * final, law  # and small over the last quarter, not by luck at t_f


def test_the_front_point_law_leaves_the_disagreement_unsettled_on_the_reversing_parabola():
    res = _paper("frontpoint", **{"simulation.method": "sampled"}).run()
    d = disagreement(res.states[..., 3])
    late = d[res.t >= 10.0]
    assert np.max(late) > 2.5  # measured ~3.0 rad (robots nearly opposite) around each reversal
    assert np.min(late) > 0.05  # and it never comes back below 0.05 rad in the last 10 s


def _circle_scenario(law, n, radius, period, slip, turn, extra=()):
    path = Circle(radius=radius, period=period)
    m0, dm0, _ = path.evaluate(0.0)
    base = load_preset("paper-4.1").to_dict()
    offsets = [[-0.3, 0.0]] * (n - 1)
    base["formation"] = {"kind": "chain", "offsets": offsets}
    base["path"] = {"kind": "circle", "radius": radius, "period": period}
    base["controller"]["theta_reading"] = "atan2"  # a circle's velocity turns through the vertical
    slots = Formation.chain(offsets).slots()
    heading = math.atan2(dm0[1], dm0[0])
    base["robots"] = [
        {
            "x": float(m0[0] + slots[k, 0] + slip[k][0]),
            "y": float(m0[1] + slots[k, 1] + slip[k][1]),
            "xi": 0.0,
            "theta": float(heading + turn[k]),
        }
        for k in range(n)
    ]
    sc = Scenario.from_dict(base)
    return sc.with_overrides([("controller.law", law), *extra])


scenarios = st.integers(2, 4).flatmap(
    lambda n: st.tuples(
        st.just(n),
        st.floats(0.3, 1.0),
        st.floats(8.0, 20.0),
        st.lists(st.tuples(st.floats(-0.05, 0.05), st.floats(-0.05, 0.05)), min_size=n, max_size=n),
        st.lists(st.floats(-0.5, 0.5), min_size=n, max_size=n),
    )
)


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=scenarios, law=st.sampled_from(["eta1", "eta2", "eta3"]))
def test_the_paper_laws_align_the_headings_on_random_circle_scenarios(case, law):
    sc = _circle_scenario(law, *case, extra=[("simulation.method", "rk4"), ("simulation.t_final", 20.0)])
    res = sc.run()
    assert disagreement(res.states[..., 3])[-1] < 1e-3


@pytest.mark.slow
@settings(max_examples=5, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=scenarios, ell=st.floats(0.02, 0.08))
def test_the_front_point_headings_agree_on_circles_but_lag_the_tangent_by_arcsin_l_kappa(case, ell):
    n, radius, period = case[:3]
    sc = _circle_scenario(
        "frontpoint",
        *case,
        extra=[
            ("simulation.method", "sampled"),
            ("simulation.control_period", 0.005),
            ("simulation.t_final", 10.0),
            ("controller.lookahead", ell),
            ("controller.frontpoint_k", 2.0),
            ("controller.frontpoint_c", 2.0),
        ],
    )
    res = sc.run()
    d = disagreement(res.states[..., 3])
    assert d[-1] < 1e-3
    dm = sc.path.evaluate(res.t[-1])[1]
    lag = np.angle(np.exp(1j * (math.atan2(dm[1], dm[0]) - res.states[-1, :, 3])))
    np.testing.assert_allclose(lag, math.asin(ell / radius), atol=2e-3)
