"""A wheel limit means the same under every method (issue 19, item 3).

Oracles: the three methods integrate one model (x' = sigma xi cos theta, y' = sigma xi sin theta,
theta' = sigma w, xi' = u, sigma the curvature-keeping wheel scale): the continuous run (saturation
crossings as events) is compared with fixed-step RK4 and with the sampled testbed loop, whose first-order
error in the control period is removed by Richardson extrapolation 2 J(T/2) - J(T). The realised wheel
speeds are bounded by the limit while the commanded ones exceed it.
"""

import numpy as np
import pytest

from unimarch.config.scenario import Scenario
from unimarch.errors import InputError
from unimarch.sim.metrics import compute_metrics
from unimarch.sim.testbed import ROBOT_PRESETS, WheelLimit

LIMIT = ROBOT_PRESETS["turtlebot3-burger"].max_wheel_speed


@pytest.fixture(scope="module")
def moving():
    """Paper 4.1 on TurtleBot3 wheels, the robots already moving at 0.6 m/s (above the 0.22 m/s the
    wheels allow): saturated from t = 0, no mode switch."""
    from unimarch.config.presets import load_preset

    data = (
        load_preset("paper-4.1")
        .with_overrides(
            [("robot.preset", "turtlebot3-burger"), ("simulation.t_final", 0.5), ("simulation.engine", "numpy")]
        )
        .to_dict()
    )
    for r in data["robots"]:
        r["xi"] = 0.6
    return Scenario.from_dict(data)


def _run(sc, *overrides):
    sc = sc.with_overrides(list(overrides))
    result = sc.run()
    return result, compute_metrics(result, sc.robot)


@pytest.fixture(scope="module")
def continuous(moving):
    return _run(moving, ("simulation.method", "continuous"))


def test_a_preset_limit_acts_under_continuous_and_bounds_the_realised_wheels(moving, continuous):
    result, m = continuous
    assert moving.wheel_limit is not None and moving.wheel_limit.max_wheel_speed == LIMIT
    # realised within the limit (to the event tolerance), commanded far beyond it
    assert max(m["peak_wheel_speed_right"] + m["peak_wheel_speed_left"]) <= LIMIT * (1 + 1e-9)
    assert min(m["peak_commanded_wheel_speed"]) > 2.5 * LIMIT
    assert all(r <= c for r, c in zip(m["peak_abs_w_realised"], m["peak_abs_w"], strict=True))
    # the figure-facing arrays agree with the samples: realised = sigma * commanded on the output grid
    sigma = moving.wheel_limit.scale(result.states[..., 2], result.inputs[..., 1])
    assert np.allclose(result.realised[..., 0], sigma * result.states[..., 2])
    # today's code dropped the preset's limit here: the unlimited run is a different run
    _, free = _run(moving, ("simulation.method", "continuous"), ("robot.max_wheel_speed", 1e9))
    assert abs(free["J_integral"] - m["J_integral"]) > 0.05 * m["J_integral"]


def test_rk4_integrates_the_same_saturated_model(moving, continuous):
    J = continuous[1]["J_integral"]
    _, m = _run(moving, ("simulation.method", "rk4"), ("simulation.dt", 0.005))
    assert m["J_integral"] == pytest.approx(J, rel=1e-5)
    assert m["peak_wheel_speed_right"] == pytest.approx(continuous[1]["peak_wheel_speed_right"], rel=1e-9)


def test_the_sampled_testbed_converges_to_the_same_model(moving, continuous):
    J = continuous[1]["J_integral"]
    _, coarse = _run(moving, ("simulation.method", "sampled"), ("simulation.control_period", 0.005))
    _, fine = _run(moving, ("simulation.method", "sampled"), ("simulation.control_period", 0.0025))
    assert abs(fine["J_integral"] - J) < abs(coarse["J_integral"] - J)  # first order in T
    assert 2 * fine["J_integral"] - coarse["J_integral"] == pytest.approx(J, rel=2e-4)
    assert "peak_abs_w_realised" in fine and max(fine["peak_wheel_speed_right"]) <= LIMIT * (1 + 1e-9)


def test_an_explicit_limit_is_accepted_by_rk4_and_the_compiled_engine_says_why_it_is_not_used(moving):
    sc = moving.with_overrides(
        [("simulation.method", "rk4"), ("robot.max_wheel_speed", 5.0), ("simulation.t_final", 0.1)]
    )
    assert sc.wheel_limit.max_wheel_speed == 5.0 and sc.testbed is None
    pytest.importorskip("numba")
    auto = sc.with_override("simulation.engine", "auto").run()
    assert any("no wheel saturation" in n and "numpy reference" in n for n in auto.notes)
    with pytest.raises(InputError, match=r"simulation\.engine = 'numba' has no wheel saturation"):
        sc.with_override("simulation.engine", "numba").run()


def test_the_controller_side_clamps_still_ask_for_sampled(moving):
    with pytest.raises(InputError, match=r"robot\.max_xi\) are simulated with simulation\.method = 'sampled'"):
        moving.with_overrides([("simulation.method", "rk4"), ("robot.max_xi", 1.0)])


def test_wheel_limit_checks_its_input():
    from unimarch.model.unicycle import DifferentialDrive

    with pytest.raises(InputError, match=r"robot\.max_wheel_speed must be > 0"):
        WheelLimit(robot=DifferentialDrive(wheel_radius=0.03, axle_length=0.1), max_wheel_speed=0.0)
    lim = WheelLimit(robot=DifferentialDrive(wheel_radius=0.03, axle_length=0.1), max_wheel_speed=10.0)
    # 0.3 m/s straight is exactly 10 rad/s on both wheels; turning adds |w| L / 2 on the outer one
    assert lim.scale(0.3, 0.0) == pytest.approx(1.0)
    assert lim.scale(0.6, 0.0) == pytest.approx(0.5)
    assert lim.scale(0.3, 6.0) == pytest.approx(0.3 / 0.6)
    assert lim.scale(0.0, 0.0) == 1.0


def test_the_wheel_figure_states_the_metrics_peak(continuous, moving):
    pytest.importorskip("matplotlib")
    from unimarch.viz.figures import fig_wheels

    result, m = continuous
    fig = fig_wheels(result, "right", moving.robot)
    lines = [ln for ax in fig.axes for ln in ax.get_lines() if str(ln.get_gid()).startswith("wheel-right-R")]
    shown = max(float(np.max(np.abs(ln.get_ydata()))) for ln in lines)
    assert shown <= LIMIT * (1 + 1e-9)  # the realised wheels are drawn, not the commanded ones
    assert shown == pytest.approx(max(m["peak_wheel_speed_right"]), rel=1e-3)
