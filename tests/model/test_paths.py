"""Reference paths: analytic derivatives against finite differences and a symbolic second implementation."""

import math

import numpy as np
import pytest

from unimarch.errors import InputError
from unimarch.model.paths import Circle, ExpressionPath, Lemniscate, Parabola, StraightLine, Waypoints, path_from_spec

PATHS = [
    Parabola(amplitude=0.1, period=10.0),
    Circle(radius=0.8, period=12.0, center=(1.0, -2.0), phase=0.3),
    Circle(radius=0.5, period=7.0, clockwise=True),
    StraightLine(start=(1.0, 2.0), velocity=(0.3, -0.1)),
    Lemniscate(amplitude=1.5, period=20.0, center=(0.2, 0.1)),
    Waypoints(times=(0.0, 2.0, 5.0, 9.0), points=((0, 0), (1, 0.5), (1.5, 2.0), (0.0, 1.0))),
    ExpressionPath(x="0.2*cos(t) + t/10", y="exp(-t/5)*sin(2*t)"),
]


@pytest.mark.parametrize("path", PATHS, ids=lambda p: p.kind)
def test_derivatives_match_finite_differences(path):
    t = np.linspace(0.3, 8.7, 57)
    h = 1e-5
    m, dm, ddm = path.evaluate(t)
    mp, _, _ = path.evaluate(t + h)
    mm, _, _ = path.evaluate(t - h)
    _, dmp, _ = path.evaluate(t + h)
    _, dmm, _ = path.evaluate(t - h)
    np.testing.assert_allclose(dm, (mp - mm) / (2 * h), atol=1e-7)
    np.testing.assert_allclose(ddm, (dmp - dmm) / (2 * h), atol=1e-6)
    assert m.shape == dm.shape == ddm.shape == (57, 2)


def test_parabola_closed_form():
    p = Parabola(amplitude=0.1, period=10.0)
    t = 1.7
    w = 2 * math.pi / 10
    m, dm, ddm = p.evaluate(t)
    np.testing.assert_allclose(m, [0.1 * math.sin(w * t), 0.1 * math.sin(w * t) ** 2])
    # y = x^2 / a: the point stays on the parabola
    assert m[1] == pytest.approx(m[0] ** 2 / 0.1)
    # velocity vanishes at the turning points w t = pi / 2
    _, dm_turn, _ = p.evaluate(2.5)
    np.testing.assert_allclose(dm_turn, [0.0, 0.0], atol=1e-15)


def test_expression_path_equals_parabola_symbolically():
    expr = ExpressionPath(x="a*sin(2*pi*t/T)", y="a*sin(2*pi*t/T)**2", parameters={"a": 0.1, "T": 10.0}.items())
    t = np.linspace(0, 20, 101)
    for ours, ref in zip(expr.evaluate(t), Parabola().evaluate(t), strict=True):
        np.testing.assert_allclose(ours, ref, atol=1e-14)


def test_expression_constant_broadcasts():
    p = ExpressionPath(x="1", y="t")
    m, dm, ddm = p.evaluate(np.zeros(4))
    assert m.shape == (4, 2)
    np.testing.assert_allclose(dm, [[0.0, 1.0]] * 4)


def test_waypoints_interpolate_and_are_C2():
    times = (0.0, 1.0, 3.0, 4.0)
    pts = ((0.0, 0.0), (1.0, 1.0), (2.0, 0.0), (3.0, 1.0))
    wp = Waypoints(times=times, points=pts)
    m, dm, _ = wp.evaluate(np.array(times))
    np.testing.assert_allclose(m, pts, atol=1e-12)
    np.testing.assert_allclose(dm[[0, -1]], 0.0, atol=1e-12)  # clamped: starts and stops at rest
    eps = 1e-9
    for knot in times[1:-1]:
        left, right = wp.evaluate(knot - eps), wp.evaluate(knot + eps)
        for a, b in zip(left, right, strict=True):
            np.testing.assert_allclose(a, b, atol=1e-6)
    # held outside the time span
    m_after, dm_after, ddm_after = wp.evaluate(10.0)
    np.testing.assert_allclose(m_after, pts[-1])
    np.testing.assert_allclose([dm_after, ddm_after], 0.0)


@pytest.mark.parametrize(
    "spec,match",
    [
        ({"kind": "parabolla"}, "did you mean 'parabola'"),
        ({"kind": "parabola", "amplitud": 0.1}, "did you mean 'amplitude'"),
        ({"kind": "parabola", "period": -1}, "path.period must be > 0"),
        ({"kind": "circle", "radius": float("nan")}, "path.radius must be a finite number"),
        ({"kind": "expression", "x": "sin(q*t)", "y": "t"}, "the unknown name 'q' at position 5"),
        ({"kind": "expression", "x": "sin(", "y": "t"}, "not a valid expression"),
        ({"kind": "waypoints", "times": [0, 0], "points": [[0, 0], [1, 1]]}, "strictly increasing"),
        ({"kind": "waypoints", "times": [0, 1], "points": [[0, 0]]}, "one per time"),
    ],
)
def test_bad_path_specs(spec, match):
    with pytest.raises(InputError, match=match):
        path_from_spec(spec)


@pytest.mark.parametrize("path", PATHS, ids=lambda p: p.kind)
def test_spec_round_trip(path):
    again = path_from_spec(path.to_spec())
    t = np.linspace(0, 5, 11)
    for a, b in zip(path.evaluate(t), again.evaluate(t), strict=True):
        np.testing.assert_allclose(a, b)
