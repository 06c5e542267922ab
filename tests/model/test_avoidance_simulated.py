"""Simulations with collision avoidance: the safety distance kept, convergence kept, the presets unchanged.

The field itself is tested in test_avoidance.py. The guarantee of docs/avoidance.md is for the ideal
continuous model with every robot marching; the sampled-data runs (20 ms, as the paper's experiment) are
checked too, as measurements: nothing proves them.
"""

import dataclasses
import pathlib
import re

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from unimarch import compute_metrics, load_preset
from unimarch.config.scenario import Scenario
from unimarch.model.avoidance import Avoidance
from unimarch.model.controller import GroupController
from unimarch.model.formation import Formation
from unimarch.model.laws import Gains
from unimarch.model.paths import StraightLine
from unimarch.model.switching import Commutation
from unimarch.sim.simulate import simulate

CONTACT_RADIUS = 0.0375  # the assumed YSR-A body of paper-4.3: contact below 0.075 m
SAFETY = 0.1
AV = Avoidance(detection_radius=0.2, safety_distance=SAFETY, radial_gain=0.5, tangential_gain=0.5, braking_gain=1.0)


def closest(result) -> float:
    return compute_metrics(result)["proximity"]["min_distance"]


# ---------------------------------------------------------------------------------- off: nothing changes
# compute_metrics of the shipped presets as main computed them before avoidance existed (engine "auto",
# numba installed): J_integral, final formation error, closest approach. Same machine, same code path: the
# tolerance only allows for a different platform's last bits.
BEFORE = {
    ("paper-4.1", "eta1"): (0.1465413149001101, 1.0437637859282289e-07, 0.2999929946433063),
    ("paper-4.1", "eta2"): (0.14074609628106383, 1.0302099893903617e-07, 0.29954897838193983),
    ("paper-4.1", "eta3"): (0.13536898945757533, 4.2859881227619954e-07, 0.2969224185915455),
    # J and the closest approach: the numpy reference's (engine "numpy"), which the compiled sampled kernel
    # matches since it takes its metric points as the reference does; before, it gave J = 0.8444810699056076
    # (8.4e-8 relative off) and 0.018777589958045227 m
    ("paper-4.3", "eta2"): (0.8444809989727575, 4.2559332498961975e-05, 0.018785220013454437),
    ("paper-4.3-testbed", "eta2"): (1.0105129333989615, 0.002440211117059218, 0.08022502142528222),
}


@pytest.mark.parametrize("preset, law", sorted(BEFORE))
def test_with_avoidance_off_the_presets_give_todays_numbers(preset, law):
    pytest.importorskip("numba")
    sc = load_preset(preset).with_override("controller.law", law)
    m = compute_metrics(sc.run())
    J, final, near = BEFORE[(preset, law)]
    assert m["J_integral"] == pytest.approx(J, rel=1e-10)
    assert m["final_formation_error"] == pytest.approx(final, rel=1e-6)
    assert m["proximity"]["min_distance"] == pytest.approx(near, rel=1e-10)


def test_a_disabled_section_gives_the_same_run_bit_for_bit():
    sc = load_preset("paper-4.3").with_override("simulation.t_final", 3.0)
    data = sc.to_dict()
    data["avoidance"] = {"enabled": False, "detection_radius": 0.2, "safety_distance": 0.1}
    off = Scenario.from_dict(data)
    a, b = sc.run(), off.run()
    for name in ("t", "states", "inputs", "modes"):
        assert np.array_equal(getattr(a, name), getattr(b, name))
    assert a.notes == b.notes


# -------------------------------------------------------------------------------------- paper-4.3-avoid
@pytest.fixture(scope="module")
def preset_runs():
    out = {}
    for name in ("paper-4.3", "paper-4.3-avoid"):
        sc = load_preset(name)
        result = sc.run()
        out[name] = (result, compute_metrics(result, sc.robot))
    return out


def test_paper_4_3_avoid_keeps_the_safety_distance_and_converges(preset_runs):
    result, m = preset_runs["paper-4.3-avoid"]
    av = load_preset("paper-4.3-avoid").controller.avoidance
    near = m["proximity"]
    assert near["min_distance"] > av.safety_distance  # on the metric samples, 10 per period
    assert not near["contact"]
    assert m["final_formation_error"] < 1e-4
    # nothing to report: no pair inside d, no pair within R while a robot is in eta4
    assert [n for n in result.notes if "compiled engine" not in n] == []
    # without it the same set-up touches (the 0.019 m of issue 14)
    _, off = preset_runs["paper-4.3"]
    assert off["proximity"]["contact"] and off["proximity"]["min_distance"] < 0.02


def test_docs_report_what_the_presets_give(preset_runs):
    text = (pathlib.Path(__file__).parents[2] / "docs" / "avoidance.md").read_text(encoding="utf-8")
    for name in ("paper-4.3", "paper-4.3-avoid"):
        row = re.search(rf"^\| `{re.escape(name)}` \| ([0-9.]+) \| ([0-9.e+-]+) \| ([0-9.]+) \|", text, re.M)
        assert row, f"docs/avoidance.md has no row for {name}"
        _, m = preset_runs[name]
        assert float(row.group(1)) == round(m["J_integral"], 4)
        assert float(row.group(2)) == float(f"{m['final_formation_error']:.2e}")
        assert float(row.group(3)) == round(m["proximity"]["min_distance"], 4)


@pytest.mark.slow
@pytest.mark.parametrize(
    "method, settings_",
    [
        ("continuous", [("controller.delta_exit", 0.04)]),  # paper-4.3 slides on delta in continuous time
        ("rk4", [("simulation.dt", 0.005), ("simulation.t_final", 6.0)]),
    ],
)
def test_paper_4_3_avoid_keeps_the_safety_distance_with_the_other_methods(method, settings_):
    sc = load_preset("paper-4.3-avoid").with_overrides([("simulation.method", method), *settings_])
    m = compute_metrics(sc.run())
    assert m["proximity"]["min_distance"] > SAFETY
    assert m["final_formation_error"] < 1e-5


def test_paper_4_3_testbed_with_avoidance_runs_on_the_testbed_loop():
    sc = load_preset("paper-4.3-testbed").with_overrides(
        [("avoidance.enabled", True), ("avoidance.detection_radius", 0.2), ("avoidance.safety_distance", 0.1)]
    )
    off = compute_metrics(load_preset("paper-4.3-testbed").run())["proximity"]["min_distance"]
    result = sc.run()
    assert type(result).__name__ == "TestbedResult"
    m = compute_metrics(result)
    # measured, with camera noise and latency (no guarantee there): 0.127 m with it, 0.080 m without
    assert m["proximity"]["min_distance"] > SAFETY > off
    assert m["final_formation_error"] < 5e-3


# ----------------------------------------------------------------------------- randomised crossing paths
def star_crossing(n, radius, base, jitter, moving, law, thetas, avoidance, method="sampled", t_final=10.0):
    """n - 1 followers of a star tree start at the reflection of their slots through the leader, so every
    follower's way to its slot crosses the leader's position and the other followers' ways."""
    angles = base + 2 * np.pi * np.arange(n - 1) / (n - 1) + np.asarray(jitter[: n - 1])
    offsets = np.zeros((n, 2))
    offsets[: n - 1] = radius * np.column_stack([np.cos(angles), np.sin(angles)])
    formation = Formation(parents=(n - 1,) * (n - 1) + (-1,), offsets=offsets)
    x0 = np.zeros((n, 4))
    x0[:, :2] = -offsets  # the leader at m(0) = 0
    if moving:  # all with the path's velocity: marching from t = 0
        x0[:, 2] = 0.1
    else:  # at rest in eta4, headings anywhere
        x0[:, 3] = thetas[:n]
    ctrl = GroupController(
        law=law,
        formation=formation,
        gains=Gains(k0=5.0, k1=5.0, c0=5.0, c1=5.0, q0=2.0),
        commutation=Commutation(delta=0.017, delta_exit=0.025),
        avoidance=avoidance,
    )
    return simulate(
        ctrl,
        StraightLine(velocity=(0.1, 0.0)),
        x0,
        t_final,
        method=method,
        control_period=0.02,
        output_dt=0.02,
        engine="numpy",
    )


crossings = st.fixed_dictionaries(
    {
        "n": st.integers(2, 5),
        "radius": st.floats(0.3, 0.5),
        "base": st.floats(-np.pi, np.pi),
        "jitter": st.lists(st.floats(-0.2, 0.2), min_size=4, max_size=4),
        "moving": st.booleans(),
        "law": st.sampled_from(["eta1", "eta2", "eta3"]),
        "thetas": st.lists(st.floats(-np.pi, np.pi), min_size=5, max_size=5),
    }
)


@pytest.mark.slow
@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=crossings)
@example(
    case={
        "n": 3,
        "radius": 0.4375,
        "base": 2.0,
        "jitter": [-0.0625, 0.0, 0.0, 0.0],
        "moving": False,
        "law": "eta3",
        "thetas": [0.0, 1.5, 0.0, 0.0, 0.0],
    }
)
def test_crossing_robots_keep_the_safety_distance_and_converge_with_the_field(case):
    without = simulate_metrics(star_crossing(**case, avoidance=None))
    assert without["contact"], "the scenario does not bring robots into contact without the field"
    # the detour delays convergence (the field's guarantee is asymptotic): found by hypothesis, an eta3 star
    # from rest is at 3.0e-3 m after 10 s and 9.8e-9 m after 20 s
    result = star_crossing(**case, avoidance=AV, t_final=20.0)
    m = compute_metrics(result)
    assert m["proximity"]["min_distance"] > SAFETY
    assert m["final_formation_error"] < 1e-3
    assert not any("inside avoidance.safety_distance" in note for note in result.notes)


def simulate_metrics(result):
    from unimarch.model.unicycle import DifferentialDrive

    body = DifferentialDrive(wheel_radius=0.025, axle_length=0.07, radius=CONTACT_RADIUS)
    return compute_metrics(result, body)["proximity"]


@pytest.mark.slow
@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=crossings)
def test_crossing_robots_keep_the_safety_distance_in_continuous_time(case):
    # the ideal model of the guarantee (adaptive solver, switches located)
    m = compute_metrics(star_crossing(**case, avoidance=AV, method="continuous"))
    assert m["proximity"]["min_distance"] > SAFETY
    assert m["final_formation_error"] < 1e-3


# ----------------------------------------------------------------------------------- head-on, collinear
def head_on(tangential_gain, method):
    """R2 (the leader) drives +x along the path; R1 starts 0.3 m ahead of it, reversing toward its slot
    0.3 m behind: exactly on the x-axis (theta = 0, so no rounding leaves the axis)."""
    av = dataclasses.replace(AV, tangential_gain=tangential_gain)
    ctrl = GroupController(
        law="eta1",
        formation=Formation.chain([[-0.3, 0.0]]),
        gains=Gains(k0=5.0, k1=5.0, c0=5.0, c1=5.0, q0=2.0),
        commutation=Commutation(delta=0.017, delta_exit=0.025),
        avoidance=av,
    )
    x0 = np.array([[0.3, 0.0, -0.1, 0.0], [0.0, 0.0, 0.1, 0.0]])
    return simulate(ctrl, StraightLine(velocity=(0.1, 0.0)), x0, 20.0, method=method, output_dt=0.01, engine="numpy")


@pytest.mark.parametrize("method", ["sampled", "continuous"])
def test_a_head_on_collinear_meeting_deadlocks_a_radial_field_and_the_focus_resolves_it(method):
    radial = head_on(0.0, method)
    m = compute_metrics(radial)
    assert np.all(radial.states[..., 1] == 0.0)  # never leaves the line
    assert m["proximity"]["min_distance"] > SAFETY
    assert m["final_formation_error"] > 0.3  # stuck ahead of the leader
    for sign in (1.0, -1.0):
        focus = head_on(sign * 0.5, method)
        m = compute_metrics(focus)
        assert m["proximity"]["min_distance"] > SAFETY
        assert m["final_formation_error"] < 1e-6
        # where they pass (same x), k_t > 0 has each veer to its right: R1 (reversing toward -x) at +y
        k = np.argmin(np.abs(focus.states[:, 0, 0] - focus.states[:, 1, 0]))
        assert sign * (focus.states[k, 0, 1] - focus.states[k, 1, 1]) > 0.05
