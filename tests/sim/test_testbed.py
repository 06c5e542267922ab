"""Testbed realism: the realistic sampled-data loop against independent oracles.

Oracles: the ideal ``method="sampled"`` loop (zero realism must reproduce it), a hand-built delayed loop
written here from ``zoh_propagate`` and ``GroupController.control`` (latency), the continuous-time
solver (convergence order as T_s -> 0), closed-form first-order-lag solutions, and the recorded true
states (noise statistics, frame ages).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from unimarch.config.presets import load_preset
from unimarch.errors import InputError
from unimarch.model.switching import Mode, initial_mode, next_mode
from unimarch.model.unicycle import XI, DifferentialDrive, wheel_speeds, zoh_propagate
from unimarch.sim import testbed_loop as realistic
from unimarch.sim.simulate import simulate
from unimarch.sim.testbed import (
    ROBOT_PRESETS,
    CommandPath,
    Measurement,
    RobotLimits,
    Testbed,
    robot_preset,
    saturate_wheels,
    wheel_scale,
)
from unimarch.sim.testbed_loop import TestbedResult, _lag_propagate, switch_counts

T_S = 0.02
ROBOT = DifferentialDrive(wheel_radius=0.025, axle_length=0.07)


@pytest.fixture(scope="module")
def sc43():
    return load_preset("paper-4.3")


@pytest.fixture(scope="module")
def sc41():
    return load_preset("paper-4.1")


def run(sc, t_final, testbed=None, *, control_period=T_S, output_dt=0.005, x0=None):
    # engine="numpy": the ideal loop is the numpy reference, which the testbed loop reproduces bit for bit
    # (the compiled engine agrees with it to rounding only)
    return simulate(
        sc.controller,
        sc.path,
        sc.initial_state if x0 is None else x0,
        t_final,
        method="sampled",
        control_period=control_period,
        output_dt=output_dt,
        testbed=testbed,
        engine="numpy",
    )


NOISY = Testbed(
    measurement=Measurement(
        sigma_x=0.002, sigma_y=0.002, sigma_theta=0.02, camera_rate=64.0, latency=0.03, drop_probability=0.1
    ),
    command=CommandPath(loss_probability=0.1),
    robot=ROBOT,
    seed=3,
)


# ---------------------------------------------------------------------------------------------- zero realism
@pytest.mark.parametrize("preset", ["paper-4.1", "paper-4.3"])
@pytest.mark.parametrize("law", ["eta1", "eta2", "eta3"])
def test_zero_realism_equals_ideal_sampled(preset, law):
    sc = load_preset(preset).with_override("controller.law", law)
    ideal = run(sc, 2.0)
    real = run(sc, 2.0, Testbed())
    assert isinstance(real, TestbedResult) and not isinstance(ideal, TestbedResult)
    np.testing.assert_array_equal(real.t, ideal.t)
    np.testing.assert_array_equal(real.states, ideal.states)
    np.testing.assert_array_equal(real.inputs, ideal.inputs)
    np.testing.assert_array_equal(real.modes, ideal.modes)
    assert real.switches == ideal.switches
    np.testing.assert_array_equal(real.xi_command, ideal.states[..., XI])


def test_explicit_zero_options_and_free_running_camera_at_the_control_rate_equal_ideal(sc43):
    """Every option given but inactive: zero noise and latency, a 50 fps camera (= 1/T_s), no loss, no lag,
    a wheel limit far above what is asked for, a zero dwell."""
    tb = Testbed(
        measurement=Measurement(camera_rate=1.0 / T_S),
        command=CommandPath(on_loss="stop"),
        robot=ROBOT,
        limits=RobotLimits(max_wheel_speed=1e9),
        min_dwell=0.0,
        seed=123,
    )
    ideal, real = run(sc43, 2.0), run(sc43, 2.0, tb)
    np.testing.assert_allclose(real.states, ideal.states, rtol=0, atol=1e-12)
    np.testing.assert_allclose(real.inputs, ideal.inputs, rtol=0, atol=1e-9)
    assert real.switches == ideal.switches
    assert not real.saturated.any()


def test_testbed_needs_the_sampled_method(sc43):
    with pytest.raises(InputError, match="sampled"):
        simulate(sc43.controller, sc43.path, sc43.initial_state, 0.1, method="rk4", testbed=Testbed())


# ---------------------------------------------------------------------------------------------- seeds
def test_same_seed_identical_different_seed_differs(sc43):
    a, b = run(sc43, 1.0, NOISY), run(sc43, 1.0, NOISY)
    np.testing.assert_array_equal(a.states, b.states)
    np.testing.assert_array_equal(a.measured, b.measured)
    np.testing.assert_array_equal(a.packet_lost, b.packet_lost)
    c = run(sc43, 1.0, Testbed(measurement=NOISY.measurement, command=NOISY.command, robot=ROBOT, seed=4))
    assert not np.array_equal(a.measured, c.measured)
    assert not np.array_equal(a.packet_lost, c.packet_lost)
    assert np.max(np.abs(a.states - c.states)) > 1e-6


def true_pose_at_samples(r):
    return r.states[:: round(T_S / 0.005)][: r.sample_t.size][..., [0, 1, 3]]


def test_streams_are_independent_drops_do_not_reshuffle_noise(sc43):
    """The noise of a frame and the packet losses do not depend on whether other frames were dropped."""
    noise = {"sigma_x": 0.01, "sigma_y": 0.01, "sigma_theta": 0.01}
    command = CommandPath(loss_probability=0.3)
    a = run(sc43, 0.5, Testbed(measurement=Measurement(**noise), command=command, seed=9))
    b = run(sc43, 0.5, Testbed(measurement=Measurement(**noise, drop_probability=0.5), command=command, seed=9))
    fresh = b.pose_age < 1e-12  # samples at which b used a frame of that very instant
    fresh[0] = False  # (or, at t = 0 if that frame was dropped, the exact x0)
    assert 0 < fresh.sum() < fresh.size
    noise_a = (a.measured - true_pose_at_samples(a))[fresh]
    noise_b = (b.measured - true_pose_at_samples(b))[fresh]
    np.testing.assert_allclose(noise_a, noise_b, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(a.packet_lost, b.packet_lost)


def test_no_global_random_state_is_used(sc43):
    np.random.seed(0)  # noqa: NPY002 - deliberately perturbing the legacy global state
    a = run(sc43, 0.3, NOISY)
    np.random.seed(1)  # noqa: NPY002
    b = run(sc43, 0.3, NOISY)
    np.testing.assert_array_equal(a.states, b.states)


# ---------------------------------------------------------------------------------------------- saturation
finite = st.floats(-50, 50, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(v=finite, w=st.floats(-2000, 2000, allow_nan=False), limit=st.floats(0.5, 100))
def test_saturation_keeps_curvature_and_limit(v, w, limit):
    sv, sw, sigma = saturate_wheels(v, w, ROBOT, limit)
    right, left = wheel_speeds(sv, sw, ROBOT)
    assert max(abs(right), abs(left)) <= limit * (1 + 1e-12)
    assert 0 < sigma <= 1
    assert sv * w == pytest.approx(sw * v, abs=1e-12 * (1 + abs(v * w)))  # same curvature w / v
    r0, l0 = wheel_speeds(v, w, ROBOT)
    if max(abs(r0), abs(l0)) <= limit:
        assert sigma == 1.0 and sv == v and sw == w


def test_saturated_run_never_exceeds_the_wheel_limit_and_keeps_curvature(sc43):
    limit = 20.0
    tb = Testbed(robot=ROBOT, limits=RobotLimits(max_wheel_speed=limit))
    r = run(sc43, 2.0, tb)
    right, left = r.wheel_speeds()
    assert r.saturated.any(), "the set-up must actually saturate for this test to mean something"
    assert np.max(np.abs(right)) <= limit * (1 + 1e-12) and np.max(np.abs(left)) <= limit * (1 + 1e-12)
    v_set, w_set = r.setpoint[..., 0], r.setpoint[..., 1]
    v_real, w_real = r.realised[..., 0], r.realised[..., 1]
    np.testing.assert_allclose(v_real * w_set, w_real * v_set, rtol=0, atol=1e-12)
    # The controller's integrator runs on; the realised speed lags behind it where the wheels saturate.
    assert np.max(np.abs(r.xi_command - r.states[..., XI])) > 1e-3
    m = realistic.testbed_metrics(r, run(sc43, 2.0))
    assert m["saturated_samples"] == r.saturated.sum(axis=0).tolist()
    assert max(m["peak_wheel_speed_right"] + m["peak_wheel_speed_left"]) <= limit * (1 + 1e-12)
    assert max(m["peak_setpoint_wheel_speed"]) > limit


def test_wheel_limit_holds_with_velocity_loop_lag(sc43):
    limit = 20.0
    r = run(
        sc43, 1.0, Testbed(robot=ROBOT, limits=RobotLimits(max_wheel_speed=limit), command=CommandPath(wheel_lag=0.03))
    )
    right, left = r.wheel_speeds()
    assert r.saturated.any()
    assert max(np.max(np.abs(right)), np.max(np.abs(left))) <= limit * (1 + 1e-9)


def test_xi_and_u_limits_are_respected(sc43):
    r = run(sc43, 2.0, Testbed(limits=RobotLimits(max_xi=0.3, max_u=2.0)))
    assert np.max(np.abs(r.xi_command)) <= 0.3 + 1e-12
    assert np.max(np.abs(r.inputs[:-1, :, 0])) <= 2.0 + 1e-12
    assert np.max(np.abs(run(sc43, 2.0).states[..., XI])) > 0.3, "the limit must bind, else the test is empty"


def test_wheel_scale_is_one_inside_the_limit():
    assert wheel_scale(0.1, 0.0, ROBOT, 40.0) == 1.0
    np.testing.assert_allclose(wheel_scale(2.0, 0.0, ROBOT, 40.0), 40.0 / (2.0 / 0.025))


# ---------------------------------------------------------------------------------------------- latency
def delayed_reference(sc, t_final, k_delay, control_period=T_S):
    """Hand-built sampled loop whose controller uses the pose of ``k_delay`` samples ago (x0 before that)."""
    ctrl, comm = sc.controller, sc.controller.commutation
    s = sc.initial_state.copy()
    poses = [s[:, [0, 1, 3]].copy()]
    mode = initial_mode(s[:, XI], comm)
    for k in range(round(t_final / control_period)):
        t = k * control_period
        if k:
            mode = next_mode(mode, s[:, XI], comm)
        seen = s.copy()
        seen[:, [0, 1, 3]] = poses[max(k - k_delay, 0)]
        inputs, _ = ctrl.control(seen, mode, *sc.path.evaluate(t))
        s = zoh_propagate(s, inputs, control_period)
        poses.append(s[:, [0, 1, 3]].copy())
    return s


@pytest.mark.parametrize("k_delay", [1, 3])
def test_latency_of_k_samples_matches_hand_built_delayed_loop(sc43, k_delay):
    t_final = 1.0
    ref = delayed_reference(sc43, t_final, k_delay)
    r = run(sc43, t_final, Testbed(measurement=Measurement(latency=k_delay * T_S)))
    np.testing.assert_allclose(r.states[-1], ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(r.pose_age[k_delay:], k_delay * T_S, rtol=0, atol=1e-12)
    assert np.max(np.abs(r.states[-1] - run(sc43, t_final).states[-1])) > 1e-4, "latency must matter"


@pytest.mark.parametrize(("camera_rate", "latency"), [(None, 3 * T_S), (64.0, 0.037)])
def test_prediction_removes_pure_latency(sc43, camera_rate, latency):
    """Without noise, loss or limits, predicting the stale pose with the sent commands is exact, also from
    frames taken between control samples."""
    ideal = run(sc43, 1.0)
    tb = Testbed(measurement=Measurement(camera_rate=camera_rate, latency=latency, compensation="predict"))
    r = run(sc43, 1.0, tb)
    assert np.max(r.pose_age) >= latency - 1e-12
    np.testing.assert_allclose(r.states, ideal.states, rtol=0, atol=1e-9)


def test_free_running_camera_pose_age_matches_frame_clock(sc43):
    rate, latency = 64.0, 0.01
    r = run(sc43, 0.5, Testbed(measurement=Measurement(camera_rate=rate, latency=latency)))
    t = r.sample_t
    newest = np.floor((t - latency) * rate + 1e-9) / rate  # last frame delivered by t
    expected = np.where(t >= latency - 1e-12, t - newest, t)  # before that: the initial pose, age t
    np.testing.assert_allclose(r.pose_age, expected, rtol=0, atol=1e-9)


def test_dropped_frames_keep_last_pose_and_its_age(sc43):
    r = run(sc43, 2.0, Testbed(measurement=Measurement(drop_probability=0.3), seed=5))
    ages = np.round(r.pose_age / T_S).astype(int)
    np.testing.assert_allclose(r.pose_age, ages * T_S, atol=1e-12)
    assert r.frames_dropped > 0 and ages.max() >= 1
    k = np.arange(r.sample_t.size)
    np.testing.assert_array_equal(r.measured, true_pose_at_samples(r)[k - ages])
    # Share of samples using a stale pose: drop probability p (a frame per sample), binomial tolerance.
    assert abs(np.mean(ages > 0) - 0.3) < 4 * math.sqrt(0.3 * 0.7 / ages.size)


def test_noise_has_the_configured_standard_deviation(sc43):
    sigma = np.array([0.003, 0.001, 0.02])
    r = run(
        sc43, 4.0, Testbed(measurement=Measurement(sigma_x=sigma[0], sigma_y=sigma[1], sigma_theta=sigma[2]), seed=11)
    )
    err = (r.measured - true_pose_at_samples(r)).reshape(-1, 3)
    n = err.shape[0]
    np.testing.assert_allclose(err.std(axis=0), sigma, rtol=5 / math.sqrt(2 * n))
    np.testing.assert_allclose(err.mean(axis=0), 0.0, atol=5 * sigma.max() / math.sqrt(n))


# ---------------------------------------------------------------------------------------------- command path
def test_lost_packet_holds_last_setpoint(sc43):
    r = run(sc43, 2.0, Testbed(command=CommandPath(loss_probability=0.3), seed=2))
    sp = r.setpoint[:-1].reshape(-1, 4, 3, 2)  # (K, sub, n, [v, w])
    lost = r.packet_lost
    assert lost.any() and (~lost).any()
    for k, i in zip(*np.nonzero(lost), strict=True):
        if k == 0:
            continue
        prev = sp[k - 1, :, i]
        v_end = prev[0, 0] + (prev[1, 0] - prev[0, 0]) * 4  # extrapolate the previous ramp to its end
        np.testing.assert_allclose(sp[k, :, i, 0], v_end, atol=1e-12)
        np.testing.assert_allclose(sp[k, :, i, 1], prev[0, 1], atol=1e-12)


def test_stop_after_timeout(sc43):
    timeout = 0.04
    stop = CommandPath(loss_probability=0.5, on_loss="stop", stop_timeout=timeout)
    r = run(sc43, 2.0, Testbed(command=stop, seed=6))
    sp = r.setpoint[:-1].reshape(-1, 4, 3, 2)
    last_rx = np.zeros(3)
    checked = 0
    for k, t in enumerate(r.sample_t):
        for i in range(3):
            if not r.packet_lost[k, i]:
                last_rx[i] = t
            elif t - last_rx[i] >= timeout - 1e-9:
                np.testing.assert_array_equal(sp[k, :, i], 0.0)
                checked += 1
    assert checked > 0


def _rk4_lag(y0, v0, a, w_set, tau, t_end, steps):
    """Independent oracle: classical RK4 of [x, y, theta, v, w]' with a fine fixed step."""

    def f(s, y):
        return np.array(
            [y[3] * np.cos(y[2]), y[3] * np.sin(y[2]), y[4], (v0 + a * s - y[3]) / tau, (w_set - y[4]) / tau]
        )

    y, h = y0.astype(float).copy(), t_end / steps
    for k in range(steps):
        s = k * h
        k1 = f(s, y)
        k2 = f(s + h / 2, y + h / 2 * k1)
        k3 = f(s + h / 2, y + h / 2 * k2)
        k4 = f(s + h, y + h * k3)
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return y


@pytest.mark.parametrize(("v0", "a", "w_set"), [(0.4, 0.0, -2.0), (0.1, 3.0, 150.0), (-0.2, -1.0, 0.0)])
def test_velocity_loop_lag_matches_fine_rk4(v0, a, w_set):
    y0 = np.array([[0.1, -0.2, 0.3, 0.05, 1.0]])
    tau = 0.02
    targets = np.array([0.0, 0.005, 0.013, 0.02])
    ys = _lag_propagate(y0, np.array([v0]), np.array([a]), np.array([w_set]), tau, targets)
    for target, y in zip(targets, ys, strict=True):
        ref = _rk4_lag(y0[0], v0, a, w_set, tau, target, 4000) if target > 0 else y0[0]
        np.testing.assert_allclose(y[0], ref, rtol=0, atol=1e-10)


def test_lag_vanishes_with_its_time_constant(sc43):
    """The deviation from the ideal run is O(tau) for small tau (at larger tau the commutation near rest
    makes it irregular, which is why only small values are compared)."""
    ideal = run(sc43, 1.0)
    devs = [
        np.max(
            np.abs(run(sc43, 1.0, Testbed(command=CommandPath(wheel_lag=tau))).states[..., :2] - ideal.states[..., :2])
        )
        for tau in (1e-3, 1e-4, 1e-5)
    ]
    assert devs[2] > 0
    ratios = np.array(devs[:-1]) / np.array(devs[1:])
    assert np.all((ratios > 5) & (ratios < 20)), (devs, ratios)


# ---------------------------------------------------------------------------------------------- dwell
def test_min_dwell_holds_every_eta4_interval():
    sc = load_preset("paper-4.3")
    dwell = 0.2
    noisy = Measurement(sigma_x=0.005, sigma_y=0.005, sigma_theta=0.05)
    r = run(sc, 4.0, Testbed(measurement=noisy, min_dwell=dwell, seed=1))
    plain = run(sc, 4.0, Testbed(measurement=noisy, seed=1))
    for k in range(r.n):
        for a, b, m in r.mode_intervals(k)[:-1]:
            if m == Mode.ETA4:
                assert b - a >= dwell - 1e-9
    short = [b - a for k in range(plain.n) for a, b, m in plain.mode_intervals(k)[:-1] if m == Mode.ETA4]
    assert min(short) < dwell, "without the dwell some eta4 interval is shorter, else the test proves nothing"
    assert sum(switch_counts(r)) <= sum(switch_counts(plain))


# ---------------------------------------------------------------------------------------------- convergence
def test_sampled_error_tends_to_continuous_at_order_one(sc41):
    """Zero-order hold of the inputs with state feedback: the global error at t_f is O(T_s) (order 1).

    Initial speeds are non-zero and distinct so no robot commutes on [0, 1]: the measured order is that of
    the sample-and-hold alone, with and without one sample of latency (which also vanishes with T_s).
    """
    x0 = sc41.initial_state.copy()
    x0[:, XI] = [0.1, 0.12, 0.15]
    ref = simulate(sc41.controller, sc41.path, x0, 1.0, method="continuous", rtol=1e-11, atol=1e-13)
    assert not ref.switches
    steps = [0.01, 0.005, 0.0025]
    for latency_samples in (0, 1):
        errs = []
        for ts in steps:
            tb = Testbed(measurement=Measurement(latency=latency_samples * ts))
            r = run(sc41, 1.0, tb, control_period=ts, output_dt=ts, x0=x0)
            errs.append(np.max(np.abs(r.states[-1, :, :2] - ref.states[-1, :, :2])))
        orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
        assert np.all(np.abs(orders - 1.0) < 0.05), (latency_samples, errs, orders)


# ---------------------------------------------------------------------------------------------- validation
@pytest.mark.parametrize(
    ("factory", "match"),
    [
        (lambda: Measurement(sigma_x=-1.0), r"measurement\.sigma_x must be >= 0; got -1\.0"),
        (lambda: Measurement(camera_rate=0.0), r"measurement\.camera_rate must be > 0"),
        (lambda: Measurement(drop_probability=1.0), r"measurement\.drop_probability must be a probability"),
        (lambda: Measurement(compensation="kalman"), r"measurement\.compensation must be one of"),
        (lambda: CommandPath(on_loss="brake"), r"command\.on_loss must be one of"),
        (lambda: CommandPath(wheel_lag=float("nan")), r"command\.wheel_lag must be a finite number"),
        (lambda: RobotLimits(max_wheel_speed=-3), r"robot\.max_wheel_speed must be > 0"),
        (lambda: Testbed(limits=RobotLimits(max_wheel_speed=3.0)), r"needs the robot's geometry"),
        (lambda: Testbed(seed=-1), r"simulation\.seed must be a whole number >= 0"),
        (lambda: Testbed(seed=1.5), r"simulation\.seed must be a whole number"),
        (lambda: Testbed(min_dwell=-0.1), r"controller\.min_dwell must be >= 0"),
        (lambda: robot_preset("ysr-a-asumed"), r"did you mean 'ysr-a-assumed'"),
    ],
)
def test_invalid_options_fail_with_one_line(factory, match):
    with pytest.raises(InputError, match=match) as info:
        factory()
    assert "\n" not in str(info.value)


def test_presets_document_their_sources_and_assumptions():
    for key, preset in ROBOT_PRESETS.items():
        assert preset.source, key
        preset.drive()  # valid geometry
        assert preset.max_wheel_speed > 0
    assert any("assumed" in a for a in ROBOT_PRESETS["ysr-a-assumed"].assumed)
    # e-puck: one wheel revolution per second (e-puck.org).
    assert ROBOT_PRESETS["e-puck"].max_wheel_speed == pytest.approx(2 * math.pi)
