"""The repulsive field of unimarch.model.avoidance: its properties, its hooks, its validation and its options.

The simulations with it (safety distance kept, convergence, deadlock) are in test_avoidance_sim.py.
"""

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad

from tests.conftest import make_controller
from unimarch import load_preset
from unimarch.errors import InputError, ScenarioError
from unimarch.model.agent import agents_for
from unimarch.model.avoidance import (
    GAP_FLOOR,
    Avoidance,
    avoidance_acceleration,
    avoidance_inputs,
    closest_desired_distance,
    encounters,
    neighbour_acceleration,
    pair_acceleration,
    smoothstep,
)
from unimarch.model.formation import Formation
from unimarch.model.laws import AVOIDANCE_INFORMATION, REQUIRED_INFORMATION, Law
from unimarch.model.switching import Mode
from unimarch.model.unicycle import apply_decoupling

AV = Avoidance(detection_radius=0.2, safety_distance=0.1, radial_gain=0.5, tangential_gain=0.5, braking_gain=1.0)
R, D = AV.detection_radius, AV.safety_distance


def polar(rho, angle):
    return np.stack([rho * np.cos(angle), rho * np.sin(angle)], axis=-1)


# ------------------------------------------------------------------------------------------------ the field
@given(
    rho=st.floats(0.2 * (1 + 1e-12), 10.0),
    angle=st.floats(-np.pi, np.pi),
    v=st.tuples(st.floats(-5, 5), st.floats(-5, 5)),
)
def test_the_field_is_exactly_zero_beyond_the_detection_radius(rho, angle, v):
    assert np.all(pair_acceleration(polar(rho, angle), np.array(v), AV) == 0.0)


def test_robots_beyond_the_radius_leave_the_inputs_bit_for_bit_unchanged():
    ctrl = make_controller("eta2")  # line formation 0.3 m apart > R
    with_field = dataclasses.replace(ctrl, avoidance=AV)
    rng = np.random.default_rng(3)
    state = np.column_stack(
        [
            np.array([-0.6, -0.3, 0.0]) + rng.uniform(-0.04, 0.04, 3),
            rng.uniform(-0.04, 0.04, 3),
            rng.uniform(0.1, 0.3, 3),
            rng.uniform(-1, 1, 3),
        ]
    )
    path = (np.zeros(2), np.array([0.1, 0.0]), np.array([0.0, 0.02]))
    a, accel_a = ctrl.control(state, np.zeros(3, np.int8), *path)
    b, accel_b = with_field.control(state, np.zeros(3, np.int8), *path)
    assert np.array_equal(a, b) and np.array_equal(accel_a, accel_b)


@settings(max_examples=200)
@given(r=st.tuples(st.floats(-0.25, 0.25), st.floats(-0.25, 0.25)), v=st.tuples(st.floats(-2, 2), st.floats(-2, 2)))
def test_the_field_is_antisymmetric_between_two_robots(r, v):
    r, v = np.array(r), np.array(v)
    np.testing.assert_allclose(pair_acceleration(-r, -v, AV), -pair_acceleration(r, v, AV), rtol=1e-13, atol=0)


@settings(max_examples=50)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 7))
def test_the_group_term_sums_to_zero_and_matches_a_loop_over_pairs(seed, n):
    rng = np.random.default_rng(seed)
    z = rng.uniform(-0.25, 0.25, (n, 2))
    zd = rng.uniform(-1, 1, (n, 2))
    f = avoidance_acceleration(z, zd, AV)
    loop = np.array(
        [
            sum((pair_acceleration(z[i] - z[j], zd[i] - zd[j], AV) for j in range(n) if j != i), np.zeros(2))
            for i in range(n)
        ]
    )
    np.testing.assert_allclose(f, loop, rtol=1e-12, atol=1e-12)
    # Newton's third law: the term moves no robot's share of the centroid (unless robots are inside d,
    # where the clamped barrier is still antisymmetric)
    np.testing.assert_allclose(f.sum(axis=0), 0.0, atol=1e-9 * max(1.0, np.abs(f).max()))


def test_a_batch_of_states_gives_what_each_state_gives():
    rng = np.random.default_rng(5)
    z = rng.uniform(-0.2, 0.2, (6, 4, 2))
    zd = rng.uniform(-1, 1, (6, 4, 2))
    batch = avoidance_acceleration(z, zd, AV)
    for k in range(6):
        np.testing.assert_array_equal(batch[k], avoidance_acceleration(z[k], zd[k], AV))


def test_the_radial_part_is_the_published_barrier_scaled_by_the_smoothstep():
    # closed form at rest (no closing speed) with k_t = 0: sigma(rho) k_r (R - d) / (rho - d) along n
    radial = dataclasses.replace(AV, tangential_gain=0.0)
    for rho in (0.11, 0.15, 0.19):
        s = (R - rho) / (R - D)
        sigma = 10 * s**3 - 15 * s**4 + 6 * s**5
        f = pair_acceleration(np.array([rho, 0.0]), np.zeros(2), radial)
        assert f == pytest.approx([sigma * 0.5 * (R - D) / (rho - D), 0.0], rel=1e-13)


def test_without_focus_and_braking_the_field_is_the_gradient_of_a_log_barrier():
    radial = dataclasses.replace(AV, tangential_gain=0.0, braking_gain=0.0)

    def potential(rho):  # U(rho) = int_rho^R k_r sigma(s) (R - d) / (s - d) ds, U -> inf as rho -> d
        return quad(lambda s: pair_acceleration(np.array([s, 0.0]), np.zeros(2), radial)[0], rho, R)[0]

    for rho in (0.105, 0.13, 0.18):
        h = 1e-6
        dU = (potential(rho + h) - potential(rho - h)) / (2 * h)
        assert pair_acceleration(np.array([rho, 0.0]), np.zeros(2), radial)[0] == pytest.approx(-dU, rel=1e-6)
    # logarithmic growth toward d, without bound: k_r (R - d) ln 10 per decade (sigma = 1 there)
    for near in (1e-4, 1e-7):
        decade = potential(D + near) - potential(D + 10 * near)
        assert decade == pytest.approx(0.5 * (R - D) * np.log(10), rel=1e-4)


def test_the_field_is_twice_continuously_differentiable_at_the_detection_radius():
    # f(R - h) = O(h^3): halving h divides it by 8, so f, f' and f'' vanish at R from inside as they do
    # outside (where f = 0); the velocity part too (a closing pair).
    for v in (np.zeros(2), np.array([-0.8, 0.3])):

        def f(rho, v=v):
            return pair_acceleration(np.array([rho, 0.0]), v, AV)

        for h in (1e-3, 1e-4):
            ratio = np.linalg.norm(f(R - h)) / np.linalg.norm(f(R - h / 2))
            assert ratio == pytest.approx(8.0, rel=2e-2)
        # the second difference across R tends to 0 like h (it would tend to a jump without the C^2 ramp)
        second = [np.linalg.norm(f(R + h) - 2 * f(R) + f(R - h)) / h**2 for h in (1e-2, 1e-3, 1e-4)]
        assert second[1] == pytest.approx(second[0] / 10, rel=0.2)
        assert second[2] == pytest.approx(second[1] / 10, rel=0.02)


def test_the_smoothstep_is_zero_and_one_at_the_ends_with_flat_derivatives():
    assert smoothstep(np.array(0.0)) == 0.0 and smoothstep(np.array(1.0)) == 1.0
    h = 1e-5
    for end in (0.0, 1.0):
        d1 = (smoothstep(np.array(end + h)) - smoothstep(np.array(end - h))) / (2 * h)
        assert abs(d1) < 1e-8
    assert smoothstep(np.array(0.5)) == pytest.approx(0.5)


def test_the_braking_part_grows_with_the_closing_speed_and_ignores_an_opening_one():
    r = np.array([0.15, 0.0])
    at_rest = pair_acceleration(r, np.zeros(2), AV)
    closing = pair_acceleration(r, np.array([-0.5, 0.0]), AV)  # i moves toward j
    opening = pair_acceleration(r, np.array([0.5, 0.0]), AV)
    sideways = pair_acceleration(r, np.array([0.0, 0.5]), AV)
    sigma = smoothstep(np.array((R - 0.15) / (R - D)))
    assert closing[0] - at_rest[0] == pytest.approx(sigma * 1.0 * 0.5**2 / (0.15 - D), rel=1e-13)
    np.testing.assert_array_equal(opening, at_rest)
    np.testing.assert_array_equal(sideways, at_rest)


def test_the_focus_turns_counter_clockwise_for_a_positive_tangential_gain():
    # circulation of f around robot j on a circle of radius rho: 2 pi rho sigma(rho) k_t (the radial part
    # is curl-free), positive = counter-clockwise
    for rho in (0.12, 0.17):
        angles = np.linspace(0, 2 * np.pi, 2001)[:-1]
        r = polar(rho, angles)
        tangent = np.stack([-np.sin(angles), np.cos(angles)], axis=-1)
        circulation = np.sum(np.einsum("kc,kc->k", pair_acceleration(r, np.zeros_like(r), AV), tangent)) * (
            rho * 2 * np.pi / angles.size
        )
        sigma = smoothstep(np.array((R - rho) / (R - D)))
        assert circulation == pytest.approx(2 * np.pi * rho * sigma * AV.tangential_gain, rel=1e-9)
        clockwise = dataclasses.replace(AV, tangential_gain=-0.5)
        r0 = polar(rho, 0.3)

        def turn(params, r0=r0):  # z-component of r x f
            f = pair_acceleration(r0, np.zeros(2), params)
            return r0[0] * f[1] - r0[1] * f[0]

        assert turn(AV) > 0 > turn(clockwise)


def test_in_a_head_on_meeting_each_robot_veers_to_its_right():
    # i at -x heading +x, j at +x heading -x: i is pushed to -y (its right), j to +y (its right)
    z = np.array([[-0.08, 0.0], [0.08, 0.0]])
    zd = np.array([[0.3, 0.0], [-0.3, 0.0]])
    f = avoidance_acceleration(z, zd, AV)
    assert f[0, 1] < 0 < f[1, 1]
    assert f[0, 0] < 0 < f[1, 0]  # and both are pushed back


def test_inside_the_safety_distance_the_field_stays_finite_and_pushes_apart():
    # exact down to d (no cap in the field's domain) ...
    f = pair_acceleration(np.array([D + 1e-12, 0.0]), np.zeros(2), AV)
    assert f[0] == pytest.approx(0.5 * (R - D) / 1e-12, rel=1e-3)
    # ... and where it is undefined, its value at rho - d = GAP_FLOOR (R - d)
    at_floor = pair_acceleration(np.array([D + GAP_FLOOR * (R - D), 0.0]), np.array([-1.0, 0.0]), AV)
    for rho in (0.1, 0.09, 0.01):
        f = pair_acceleration(np.array([rho, 0.0]), np.array([-1.0, 0.0]), AV)
        assert f == pytest.approx(at_floor, rel=1e-6)
    assert np.all(pair_acceleration(np.zeros(2), np.zeros(2), AV) == 0.0)  # the robot itself


# --------------------------------------------------------------------------------------------- the hooks
def test_a_marching_robot_realises_exactly_the_marching_law_plus_the_field():
    ctrl = dataclasses.replace(make_controller("eta1", offsets=((-0.3, 0.0), (-0.3, 0.0))), avoidance=AV)
    base = dataclasses.replace(ctrl, avoidance=None)
    state = np.array([[-0.45, 0.02, 0.2, 0.1], [-0.3, -0.03, 0.25, -0.2], [0.0, 0.0, 0.3, 0.0]])
    mode = np.zeros(3, np.int8)
    path = (np.zeros(2), np.array([0.1, 0.0]), np.array([0.0, 0.05]))
    with_field, _ = ctrl.control(state, mode, *path)
    without, nominal = base.control(state, mode, *path)
    f = avoidance_acceleration(
        state[:, :2], state[:, 2:3] * np.column_stack([np.cos(state[:, 3]), np.sin(state[:, 3])]), AV
    )
    assert np.abs(f[0]).max() > 0.01  # R1 and R2 are 0.15 m apart
    np.testing.assert_allclose(
        apply_decoupling(state, with_field), apply_decoupling(state, without) + f, rtol=1e-12, atol=1e-12
    )


def test_an_eta2_follower_receives_its_predecessors_marching_acceleration_without_the_field():
    ctrl = dataclasses.replace(make_controller("eta2"), avoidance=AV)
    base = dataclasses.replace(ctrl, avoidance=None)
    state = np.array([[-0.45, 0.02, 0.2, 0.1], [-0.3, -0.03, 0.25, -0.2], [0.0, 0.0, 0.3, 0.0]])
    path = (np.zeros(2), np.array([0.1, 0.0]), np.array([0.0, 0.05]))
    _, sent = ctrl.control(state, np.zeros(3, np.int8), *path)
    _, nominal = base.control(state, np.zeros(3, np.int8), *path)
    np.testing.assert_array_equal(sent, nominal)


def test_a_robot_in_eta4_applies_only_the_part_along_its_heading():
    ctrl = dataclasses.replace(make_controller("eta1"), avoidance=AV)
    base = dataclasses.replace(ctrl, avoidance=None)
    state = np.array([[-0.45, 0.0, 0.0, 0.4], [-0.3, 0.0, 0.0, -0.2], [0.0, 0.0, 0.0, 0.0]])
    mode = np.full(3, Mode.ETA4, np.int8)
    path = (np.zeros(2), np.array([0.1, 0.0]), np.zeros(2))
    with_field, _ = ctrl.control(state, mode, *path)
    without, _ = base.control(state, mode, *path)
    f = avoidance_acceleration(state[:, :2], np.zeros((3, 2)), AV)
    heading = np.column_stack([np.cos(state[:, 3]), np.sin(state[:, 3])])
    np.testing.assert_allclose(with_field[:, 0] - without[:, 0], np.sum(f * heading, axis=1), rtol=1e-13)
    np.testing.assert_array_equal(with_field[:, 1], without[:, 1])  # eq. (15)'s w: Theorem 2 kept
    np.testing.assert_array_equal(avoidance_inputs(state, mode, AV)[:, 1], 0.0)


def test_an_agent_with_avoidance_needs_the_robots_in_range_and_computes_what_the_group_does():
    ctrl = dataclasses.replace(make_controller("eta2"), avoidance=AV)
    state = np.array([[-0.45, 0.02, 0.2, 0.1], [-0.3, -0.03, 0.0, -0.2], [0.0, 0.0, 0.3, 0.0]])
    mode = np.array([Mode.MARCHING, Mode.ETA4, Mode.MARCHING], np.int8)
    path = {
        "path_position": np.zeros(2),
        "path_velocity": np.array([0.1, 0.0]),
        "path_acceleration": np.array([0.0, 0.05]),
    }
    group, accel = ctrl.control(state, mode, *path.values())
    z = state[:, :2]
    zd = state[:, 2:3] * np.column_stack([np.cos(state[:, 3]), np.sin(state[:, 3])])
    for agent in sorted(agents_for(ctrl), key=lambda a: -a.index):  # the leader first (eta2)
        k = agent.index
        assert AVOIDANCE_INFORMATION <= agent.required
        given = dict(path)
        if not agent.is_leader:
            given.update(pred_position=z[k + 1], pred_velocity=zd[k + 1], pred_acceleration=accel[k + 1])
        others = [j for j in range(3) if j != k]
        inputs, sent = agent.command(
            state[k], int(mode[k]), near_positions=z[others], near_velocities=zd[others], **given
        )
        np.testing.assert_allclose(inputs, group[k], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(sent, accel[k], rtol=1e-12, atol=1e-12)
        with pytest.raises(InputError, match="near_positions"):
            agent.command(state[k], int(mode[k]), **given)
    lone = agents_for(ctrl)[0]
    assert neighbour_acceleration(z[0], zd[0], np.empty((0, 2)), np.empty((0, 2)), AV).tolist() == [0.0, 0.0]
    inputs, _ = lone.command(
        state[0],
        0,
        near_positions=[],
        near_velocities=[],
        pred_position=z[1],
        pred_velocity=zd[1],
        pred_acceleration=accel[1],
        **path,
    )
    assert np.all(np.isfinite(inputs))


def test_the_information_pattern_says_what_avoidance_adds():
    assert AVOIDANCE_INFORMATION == {"near_positions", "near_velocities"}
    for law in Law:
        assert not (REQUIRED_INFORMATION[(law, "follower")] & AVOIDANCE_INFORMATION)
    plain = agents_for(make_controller("eta3"))[0]
    assert not (plain.required & AVOIDANCE_INFORMATION)


# ------------------------------------------------------------------------------------------ validation
@pytest.mark.parametrize(
    "field, value, message",
    [
        ("detection_radius", -0.2, "avoidance.detection_radius must be > 0"),
        ("safety_distance", 0.0, "avoidance.safety_distance must be > 0"),
        ("safety_distance", 0.2, "avoidance.safety_distance must be < avoidance.detection_radius = 0.2 m"),
        ("radial_gain", 0.0, "avoidance.radial_gain must be > 0"),
        ("tangential_gain", float("nan"), "avoidance.tangential_gain must be a finite number"),
        ("braking_gain", -1.0, "avoidance.braking_gain must be >= 0"),
    ],
)
def test_bad_parameters_are_refused_in_one_line(field, value, message):
    with pytest.raises(InputError, match=message) as exc:
        dataclasses.replace(AV, **{field: value})
    assert "\n" not in str(exc.value)


def test_a_detection_radius_beyond_the_closest_desired_distance_is_refused():
    # paper-4.3's triangle: R1-R2 and R2-R3 0.283 m apart, R1-R3 0.4 m
    form = Formation.chain([[-0.2, 0.2], [0.2, 0.2]])
    assert closest_desired_distance(form) == pytest.approx((0.2 * np.sqrt(2), 0, 1))
    ctrl = make_controller("eta2", offsets=((-0.2, 0.2), (0.2, 0.2)))
    dataclasses.replace(ctrl, avoidance=dataclasses.replace(AV, detection_radius=0.28))
    with pytest.raises(
        InputError,
        match=r"avoidance.detection_radius = 0.3 m exceeds the smallest desired "
        r"distance in the formation, 0.2828 m \(R1-R2\).*set "
        r"avoidance.detection_radius <= 0.2828",
    ):
        dataclasses.replace(ctrl, avoidance=dataclasses.replace(AV, detection_radius=0.3))
    # a tree: the two followers of a wedge are closer to each other than to the leader
    wedge = Formation.shape("wedge", 3, 0.15)
    assert closest_desired_distance(wedge)[0] == pytest.approx(0.15)
    assert closest_desired_distance(Formation.chain(np.empty((0, 2)))) is None


def _with_avoidance(preset="paper-4.3", **values):
    data = load_preset(preset).to_dict()
    data["avoidance"] = {"enabled": True, "detection_radius": 0.2, "safety_distance": 0.1, **values}
    return data


def test_the_section_is_off_by_default_and_off_when_disabled():
    from unimarch.config.scenario import Scenario

    assert load_preset("paper-4.3").controller.avoidance is None
    data = _with_avoidance(enabled=False, detection_radius=5.0)  # not validated while off
    sc = Scenario.from_dict(data)
    assert sc.controller.avoidance is None and sc.to_dict()["avoidance"]["enabled"] is False


def test_the_section_fills_the_gains_from_k0_and_follows_an_override_of_k0():
    from unimarch.config.scenario import Scenario

    sc = Scenario.from_dict(_with_avoidance())
    av = sc.controller.avoidance
    assert (av.radial_gain, av.tangential_gain, av.braking_gain) == pytest.approx((1.6, 1.6, 1.0))
    again = sc.with_override("controller.k0", 8.0).controller.avoidance
    assert again.radial_gain == pytest.approx(0.8)
    explicit = Scenario.from_dict(_with_avoidance(radial_gain=2.0, tangential_gain=-1.0, braking_gain=0.0))
    assert explicit.controller.avoidance == Avoidance(
        detection_radius=0.2, safety_distance=0.1, radial_gain=2.0, tangential_gain=-1.0, braking_gain=0.0
    )
    back = Scenario.from_dict(explicit.to_dict())
    assert back.controller.avoidance == explicit.controller.avoidance


@pytest.mark.parametrize(
    "values, message",
    [
        ({"enabled": "yes"}, "avoidance.enabled must be true or false; got 'yes'"),
        ({"detection_radius": "wide"}, "avoidance.detection_radius must be a number"),
        ({"detection_raduis": 0.2}, "unknown key 'avoidance.detection_raduis'; did you mean 'detection_radius'"),
        ({"safety_distanse": 0.1}, "unknown key 'avoidance.safety_distanse'; did you mean 'safety_distance'"),
        ({"detection_radius": 0.3}, "avoidance.detection_radius = 0.3 m exceeds the smallest desired distance"),
        (
            {"safety_distance": 0.05},
            "avoidance.safety_distance = 0.05 m is below the contact distance 2 x robot.radius",
        ),
        ({"safety_distance": 0.25}, "avoidance.safety_distance must be < avoidance.detection_radius"),
    ],
)
def test_bad_sections_are_refused_in_one_line(values, message):
    from unimarch.config.scenario import Scenario

    with pytest.raises(ScenarioError, match=message) as exc:
        Scenario.from_dict(_with_avoidance(**values))
    assert "\n" not in str(exc.value)


def test_a_section_without_enabled_or_without_its_distances_says_what_is_missing():
    from unimarch.config.scenario import Scenario

    data = load_preset("paper-4.3").to_dict()
    data["avoidance"] = {"detection_radius": 0.2}
    with pytest.raises(ScenarioError, match="avoidance.enabled is required"):
        Scenario.from_dict(data)
    with pytest.raises(ScenarioError, match=r"avoidance.detection_radius is required when avoidance.enabled = true"):
        load_preset("paper-4.1").with_override("avoidance.enabled", True)


def test_the_compiled_engine_refuses_avoidance_and_auto_runs_numpy_with_a_note():
    pytest.importorskip("numba")
    from unimarch.sim.simulate import resolve_engine

    sc = load_preset("paper-4.3-avoid").with_override("simulation.t_final", 0.1)
    assert resolve_engine("auto", "sampled", sc.controller) == "numpy"
    assert resolve_engine("auto", "sampled", load_preset("paper-4.3").controller) == "numba"
    with pytest.raises(
        InputError,
        match=r"simulation.engine = 'numba' does not support collision avoidance.*"
        r"set simulation.engine = 'auto' or 'numpy'",
    ):
        sc.with_override("simulation.engine", "numba").run()
    notes = sc.run().notes
    assert any("compiled engine does not support it" in note for note in notes)
    assert not any("compiled" in note for note in sc.with_override("simulation.engine", "numpy").run().notes)


def test_encounters_report_pairs_inside_the_safety_distance_and_unprotected_times():
    t = np.linspace(0, 1, 101)
    gap = 0.3 - 0.25 * np.sin(np.pi * t)  # R1-R2 from 0.3 m to 0.05 m and back
    z = np.zeros((101, 3, 2))
    z[:, 1, 0] = gap
    z[:, 2, 0] = 5.0
    modes = np.zeros((101, 3), np.int8)
    modes[(t > 0.4) & (t < 0.6), 1] = Mode.ETA4
    notes = encounters(t, z, modes, AV)
    assert len(notes) == 2
    assert notes[0].startswith("avoidance: R1-R2 came 0.05 m apart at t = 0.5 s, inside avoidance.safety_distance")
    assert "R1-R2 were within avoidance.detection_radius for 0.19 s" in notes[1] and "not protected" in notes[1]
    assert encounters(t, z[:, :1], modes[:, :1], AV) == []


def test_the_live_loop_refuses_avoidance_rather_than_drop_it():
    from unimarch.live.agents import HostedLaws

    HostedLaws(make_controller("eta2"), [0, 1, 2])
    with pytest.raises(InputError, match=r"unimarch live does not support collision avoidance yet"):
        HostedLaws(dataclasses.replace(make_controller("eta2"), avoidance=AV), [0, 1, 2])
