"""A waypoint repeated at two times is a stop: the path holds the point (issue 19, item 7)."""

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from unimarch.model.paths import Waypoints

TIMES = [0.0, 2.0, 4.0, 6.0, 8.0]
POINTS = [[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [2.0, 1.0], [3.0, 1.0]]


def test_the_path_rests_on_a_repeated_point_between_its_two_times():
    path = Waypoints(times=TIMES, points=POINTS)
    t = np.linspace(2.0, 4.0, 41)
    m, dm, ddm = path.evaluate(t)
    assert np.array_equal(m, np.tile([1.0, 0.0], (t.size, 1)))
    assert not dm.any() and not ddm[1:-1].any()  # m'' jumps at the stop's two ends (C^1 there, as at the ends)
    # the pieces on both sides come to rest at the stop: the speed is continuous through it
    _, dm_near, _ = path.evaluate(np.array([2.0 - 1e-6, 4.0 + 1e-6]))
    assert np.abs(dm_near).max() < 1e-5


@pytest.mark.parametrize("boundary", ["clamped", "natural", "not-a-knot"])
def test_derivatives_match_finite_differences_and_knots_are_met(boundary):
    path = Waypoints(times=TIMES, points=POINTS, boundary=boundary)
    assert np.allclose(path.evaluate(np.array(TIMES))[0], POINTS, atol=1e-12)
    t = np.array([0.7, 1.9, 4.5, 5.5, 7.2])
    h = 1e-5
    m = lambda s: path.evaluate(s)[0]  # noqa: E731
    assert np.allclose((m(t + h) - m(t - h)) / (2 * h), path.evaluate(t)[1], atol=1e-7)
    d1 = lambda s: path.evaluate(s)[1]  # noqa: E731
    assert np.allclose((d1(t + h) - d1(t - h)) / (2 * h), path.evaluate(t)[2], atol=1e-5)


def test_without_a_repeated_point_the_path_is_the_plain_spline():
    times, points = [0.0, 1.0, 3.0, 4.0], [[0.0, 0.0], [1.0, 0.5], [2.0, -0.5], [3.0, 0.0]]
    t = np.linspace(0.0, 4.0, 97)
    ref = CubicSpline(times, points, axis=0, bc_type="clamped")
    m, dm, ddm = Waypoints(times=times, points=points).evaluate(t)
    assert np.allclose(m, ref(t)) and np.allclose(dm[1:-1], ref(t, 1)[1:-1]) and np.allclose(ddm, ref(t, 2))


def test_a_formation_stops_at_the_repeated_waypoint():
    from unimarch.config.presets import load_preset

    sc = load_preset("paper-4.1").with_overrides(
        [
            (
                "path",
                {
                    "kind": "waypoints",
                    "times": [0.0, 4.0, 8.0, 12.0],
                    "points": [[0, 0], [0.4, 0], [0.4, 0], [0.8, 0.2]],
                },
            ),
            ("simulation.t_final", 12.0),
            ("simulation.method", "rk4"),
        ]
    )
    result = sc.run()
    during = (result.t > 6.5) & (result.t < 8.0)
    leader = result.formation.leader
    assert np.abs(result.path[during, 1]).max() == 0.0  # m' = 0 while the point is held
    assert np.abs(result.states[during, leader, 2]).max() < 0.05  # the leader has nearly stopped (m/s)
