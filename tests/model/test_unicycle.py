"""Eqs. (1)-(4) and wheel kinematics against hand computations and algebraic identities."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from unimarch.errors import InputError
from unimarch.model.unicycle import (
    DifferentialDrive,
    apply_decoupling,
    apply_decoupling_inverse,
    body_velocities,
    decoupling_inverse,
    decoupling_matrix,
    extended_rhs,
    output_velocity,
    unicycle_rhs,
    wheel_speeds,
)

angles = st.floats(-10, 10)
speeds = st.floats(-5, 5).filter(lambda v: abs(v) > 1e-3)


@given(angles, speeds)
def test_det_A_equals_xi(theta, xi):
    assert np.linalg.det(decoupling_matrix(theta, xi)) == pytest.approx(xi, rel=1e-12, abs=1e-12)


@given(angles, speeds)
def test_inverse_is_inverse(theta, xi):
    A, Ainv = decoupling_matrix(theta, xi), decoupling_inverse(theta, xi)
    np.testing.assert_allclose(A @ Ainv, np.eye(2), atol=1e-12)
    np.testing.assert_allclose(Ainv, np.linalg.inv(A), rtol=1e-10, atol=1e-12)


def test_inverse_refuses_rest():
    with pytest.raises(InputError, match="xi must be non-zero"):
        decoupling_inverse(0.3, 0.0)
    assert np.isnan(apply_decoupling_inverse(np.array([0, 0, 0.0, 0.3]), np.array([1.0, 1.0]))[1])


def test_apply_matches_matrix(rng):
    state = rng.normal(size=(7, 3, 4))
    inputs = rng.normal(size=(7, 3, 2))
    A = decoupling_matrix(state[..., 3], state[..., 2])
    np.testing.assert_allclose(apply_decoupling(state, inputs), np.einsum("...ij,...j->...i", A, inputs))
    np.testing.assert_allclose(
        apply_decoupling_inverse(state, apply_decoupling(state, inputs)), inputs, rtol=1e-9, atol=1e-9
    )


def test_extended_rhs_by_hand():
    # x, y, xi, theta = 1, 2, 0.5, pi/2 with u = 0.3, w = -0.7: x' = 0, y' = 0.5, xi' = 0.3, theta' = -0.7
    d = extended_rhs(np.array([[1.0, 2.0, 0.5, math.pi / 2]]), np.array([[0.3, -0.7]]))
    np.testing.assert_allclose(d, [[0.0, 0.5, 0.3, -0.7]], atol=1e-15)
    np.testing.assert_allclose(output_velocity(np.array([1.0, 2.0, 0.5, math.pi / 2])), [0.0, 0.5], atol=1e-15)


def test_unicycle_rhs_by_hand():
    d = unicycle_rhs(np.array([[0.0, 0.0, math.pi]]), np.array([2.0]), np.array([0.1]))
    np.testing.assert_allclose(d, [[-2.0, 0.0, 0.1]], atol=1e-15)


def test_dynamic_extension_acceleration_is_A_times_input(rng):
    # z'' = d/dt (xi [cos, sin]) = u [cos, sin] + xi w [-sin, cos]  (eq. 4), checked by finite differences.
    state, inputs, h = rng.normal(size=4), rng.normal(size=2), 1e-6
    zd = lambda s: output_velocity(s)  # noqa: E731
    ds = extended_rhs(state, inputs)
    fd = (zd(state + h * ds) - zd(state - h * ds)) / (2 * h)
    np.testing.assert_allclose(apply_decoupling(state, inputs), fd, rtol=1e-6, atol=1e-8)


def test_wheel_speeds_by_hand():
    robot = DifferentialDrive(wheel_radius=0.02, axle_length=0.08)
    right, left = wheel_speeds(0.1, 1.0, robot)
    assert right == pytest.approx((0.1 + 0.04) / 0.02)
    assert left == pytest.approx((0.1 - 0.04) / 0.02)
    v, w = body_velocities(right, left, robot)
    assert (v, w) == (pytest.approx(0.1), pytest.approx(1.0))


@pytest.mark.parametrize("field,value", [("wheel_radius", 0.0), ("axle_length", -1.0), ("wheel_radius", float("nan"))])
def test_robot_geometry_validated(field, value):
    kwargs = {"wheel_radius": 0.02, "axle_length": 0.07, field: value}
    with pytest.raises(InputError, match=f"robot.{field} must be a finite number > 0"):
        DifferentialDrive(**kwargs)
