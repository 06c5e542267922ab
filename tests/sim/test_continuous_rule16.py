"""Rule (16) in continuous time on the users' own scenarios: kept, or refused at once with what to do.

Oracles: rule (16) itself checked on the solver's points; the fixed-step RK4 run at 1 ms (switching tied
to its step); the metrics of the same run saved on different output grids.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import unimarch.sim.continuous as continuous
from unimarch.config.scenario import Scenario
from unimarch.errors import SimulationError
from unimarch.model.switching import Mode
from unimarch.sim.metrics import compute_metrics

WEDGE5 = {  # the scenario of the report: eta2 on a circle, a wedge of five, robots at rest
    "controller": {"law": "eta2", "k0": 5.0, "k1": 5.0, "c0": 3.0, "c1": 5.0, "q0": 2.0, "delta": 0.017},
    "path": {"kind": "circle", "radius": 1.0, "period": 20.0, "center": [0.0, 0.0]},
    "formation": {"kind": "wedge", "spacing": 0.3},
    "simulation": {"method": "continuous", "t_final": 30.0},
    "robots": [
        {"x": 0.5, "y": -0.4, "theta": 0.5},
        {"x": 0.6, "y": 0.3},
        {"x": 0.7, "y": -0.1, "theta": 1.0},
        {"x": 0.8, "y": 0.2},
        {"x": 1.1, "y": 0.05, "theta": 1.57},
    ],
}


def _scenario(base=WEDGE5, **over) -> Scenario:
    sc = Scenario.from_dict(base)
    return sc.with_overrides(list(over.items())) if over else sc


def _rule_16_holds(result, comm, tol=1e-6):
    xi = np.abs(result.states[..., 2])
    eta4 = result.modes == Mode.ETA4
    assert not np.any(eta4 & (xi > comm.delta_exit + tol)), "a robot in eta4 above delta_exit"
    assert not np.any(~eta4 & (xi < comm.delta - tol)), "a robot marching below delta"


@pytest.mark.parametrize("law", ["eta1", "eta2", "eta3"])
def test_sliding_from_rest_is_refused_at_the_instant_it_starts(law):
    # Before: eta2 kept the leader in eta4 for 20 s with |xi| up to 0.31 and reported J = 4.84 (rk4: 0.43);
    # eta1/eta3 chattered for half a minute before failing.
    with pytest.raises(SimulationError, match=r"slides on \|xi\| = delta .* t = 0\.0278\d* s.*delta_exit"):
        _scenario(**{"controller.law": law}).run()


def test_with_hysteresis_the_wedge_keeps_rule_16_and_agrees_with_rk4():
    sc = _scenario(**{"controller.delta_exit": 0.02})
    cont = sc.run()
    _rule_16_holds(cont, sc.controller.commutation)
    rk4 = sc.with_overrides([("simulation.method", "rk4"), ("simulation.dt", 0.001)]).run()
    j_c, j_r = compute_metrics(cont)["J_integral"], compute_metrics(rk4)["J_integral"]
    assert j_c == pytest.approx(j_r, rel=0.02)  # rk4 switches on its 1 ms grid: O(h) in the switch times
    assert j_c < 1.0


def test_a_broken_rule_16_is_an_error_never_a_result(monkeypatch):
    # the invariant catches bookkeeping that leaves a robot in eta4 above its exit threshold, where no
    # event can fire any more: what the old burst handling did to the leader R5 (20 s in eta4 at |xi| = 0.31)
    real = continuous.settle_modes

    def forgetful(controller, path, t, state, mode, fired, tol):
        new = real(controller, path, t, state, mode, fired, tol)
        new[-1] = Mode.ETA4
        return new

    monkeypatch.setattr(continuous, "settle_modes", forgetful)
    sc = _scenario(**{"controller.delta_exit": 0.02, "simulation.t_final": 2.0})
    with pytest.raises(SimulationError, match=r"rule \(16\) broken"):
        sc.run()


def test_paper_presets_still_run_in_continuous_time():
    from unimarch.config.presets import load_preset

    for law in ("eta1", "eta2", "eta3"):
        sc = load_preset("paper-4.1").with_override("controller.law", law)
        res = sc.run()
        _rule_16_holds(res, sc.controller.commutation)
        assert res.switch_counts() == [9, 9, 9]


_PATHS = {
    "parabola": {"kind": "parabola", "amplitude": 0.1, "period": 10.0},
    "circle": {"kind": "circle", "radius": 1.0, "period": 20.0},
    "lemniscate": {"kind": "lemniscate", "amplitude": 1.0, "period": 30.0},
    "waypoints": {
        "kind": "waypoints",
        "times": [0.0, 2.0, 4.0, 6.0],
        "points": [[0.0, 0.0], [0.4, 0.2], [0.8, 0.0], [1.2, 0.3]],
    },
}


@st.composite
def scenarios(draw):
    n = draw(st.integers(3, 6))
    at_rest = draw(st.booleans())
    path = draw(st.sampled_from(sorted(_PATHS)))
    law = draw(st.sampled_from(["eta1", "eta2", "eta3"]))
    hysteresis = draw(st.booleans())
    shape = draw(st.sampled_from(["line", "wedge", "column"]))
    rng = np.random.default_rng(draw(st.integers(0, 2**31)))
    robots = []
    for k in range(n):
        robots.append(
            {
                "x": float(-0.3 * (n - 1 - k) + rng.normal(0, 0.05)),
                "y": float(rng.normal(0, 0.05)),
                "xi": 0.0 if at_rest else float(rng.uniform(0.05, 0.3)),
                "theta": float(rng.uniform(-np.pi, np.pi)),
            }
        )
    ctrl = {"law": law, "k0": 5.0, "k1": 5.0, "c0": 3.0, "c1": 5.0, "q0": 2.0, "delta": 0.017}
    if hysteresis:
        ctrl["delta_exit"] = 0.025
    return {
        "controller": ctrl,
        "path": _PATHS[path],
        "formation": {"kind": shape, "spacing": 0.3},
        "simulation": {"method": "continuous", "t_final": 3.0},
        "robots": robots,
    }


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenarios())
def test_random_scenarios_keep_rule_16_and_agree_with_rk4_or_stop_with_the_sliding_message(data):
    sc = Scenario.from_dict(data)
    try:
        cont = sc.run()
    except SimulationError as exc:
        assert "slides" in str(exc) or "chatter" in str(exc), str(exc)
        assert "delta_exit" in str(exc)
        return
    _rule_16_holds(cont, sc.controller.commutation)
    m = compute_metrics(cont)
    assert all(np.isfinite(v) for v in (m["J_integral"], m["final_formation_error"]))
    assert np.all(np.isfinite(cont.states)) and np.all(np.isfinite(cont.inputs))
    rk4 = sc.with_overrides([("simulation.method", "rk4"), ("simulation.dt", 0.001)]).run()
    # J within 5 %: rk4 switches only at its 1 ms steps, which shifts each switch by up to 1 ms
    assert m["J_integral"] == pytest.approx(compute_metrics(rk4)["J_integral"], rel=0.05)


@pytest.mark.parametrize(
    "preset, method, engine, t_final",
    # rk4 on the numpy reference (dt = 1 ms) over 4 s, not 6: ~15 CPU-s a run; the metrics of 4 s are those of
    # 6 s but J (settled at 1.74 s, the three commutations of each robot by 0.93 s, the same peaks)
    [
        ("paper-4.1", "continuous", "auto", 6.0),
        ("paper-4.3", "rk4", "numpy", 4.0),
        ("paper-4.3", "sampled", "numpy", 6.0),
    ],
)
def test_metrics_do_not_depend_on_the_output_grid(preset, method, engine, t_final):
    from unimarch.config.presets import load_preset

    keys = (
        "J_integral",
        "max_formation_error",
        "settling_time_2pct",
        "peak_abs_u",
        "peak_abs_w",
        "peak_abs_xi",
        "time_in_eta4",
        "mode_switches",
    )
    base = load_preset(preset).with_overrides(
        [("simulation.method", method), ("simulation.engine", engine), ("simulation.t_final", t_final)]
    )
    got = [
        compute_metrics(base.with_override("simulation.output_dt", dt).run(), base.robot) for dt in (0.002, 0.5, 2.0)
    ]
    for m in got[1:]:
        for k in keys:
            np.testing.assert_allclose(m[k], got[0][k], rtol=1e-12, err_msg=k)
    # the spikes of w near the commutation are seen whatever the grid (before: 1.5 instead of 15 rad/s)
    assert got[0]["peak_abs_w"][0] > 10
    # within the horizon the error settles and robots switch, so those metrics are compared too, not two nans
    assert np.isfinite(got[0]["settling_time_2pct"]) and sum(got[0]["mode_switches"]) > 0


def test_testbed_metrics_do_not_depend_on_the_output_grid():
    from unimarch.config.presets import load_preset

    base = load_preset("paper-4.3-testbed").with_override("simulation.t_final", 4.0)
    a, b = (compute_metrics(base.with_override("simulation.output_dt", dt).run()) for dt in (0.002, 2.0))
    for k in ("J_integral", "peak_abs_w", "peak_abs_u", "max_formation_error"):
        np.testing.assert_allclose(a[k], b[k], rtol=1e-12, err_msg=k)


def test_a_clamped_waypoint_path_starts_exactly_at_rest():
    # Before: m'(0) came out ~1e-16, eq. (17) read it as moving and gave theta_d' = -4e13 rad/s; rk4 and
    # sampled diverged at 1 ms, continuous ran for minutes.
    from unimarch.model.paths import path_from_spec
    from unimarch.model.switching import heading_reference

    path = path_from_spec(_PATHS["waypoints"])
    _m, dm, ddm = path.evaluate(np.array([0.0, 1e-7, 6.0]))
    assert np.all(dm[[0, 2]] == 0.0) and np.all(dm[1] != 0.0)
    ref = heading_reference(dm, ddm)
    assert np.all(np.abs(ref.theta_dot) < 10.0)
    data = {
        **WEDGE5,
        "path": _PATHS["waypoints"],
        "formation": {"kind": "line", "spacing": 0.3},
        "simulation": {"method": "rk4", "t_final": 6.0},
    }
    for method in ("rk4", "sampled"):
        res = Scenario.from_dict(data).with_override("simulation.method", method).run()
        assert compute_metrics(res)["final_formation_error"] < 0.05


def test_the_wedge_is_a_v_whose_arms_follow_towards_the_leader():
    from unimarch.model.formation import Formation

    f = Formation.shape("wedge", 5, 0.3)
    slots = f.slots()
    leader = f.leader
    for k in range(5):
        if k == leader:
            continue
        # every follower is spacing behind the robot it follows, on its own arm (same side of the axis)
        assert np.linalg.norm(slots[k] - slots[f.parents[k]]) == pytest.approx(0.3)
        p = f.parents[k]
        assert p == leader or np.sign(slots[k][1]) == np.sign(slots[p][1])
    assert sorted(np.sign(slots[:, 1]).tolist()) == [-1.0, -1.0, 0.0, 1.0, 1.0]
