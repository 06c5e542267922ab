"""The compiled law pieces (``sim/kernels/law.py``) against the numpy reference functions they mirror."""

from __future__ import annotations

import math

import numpy as np
import pytest

numba = pytest.importorskip("numba")

from unimarch.model.laws import Gains, Law, follower_acceleration, leader_acceleration  # noqa: E402
from unimarch.model.switching import Commutation, HeadingReference, eta4_input, next_mode, wrap_angle  # noqa: E402
from unimarch.model.unicycle import apply_decoupling, apply_decoupling_inverse  # noqa: E402
from unimarch.sim.kernels import law as K  # noqa: E402
from unimarch.sim.kernels.layout import ETA1, ETA2, ETA3, LAW_CODES  # noqa: E402


@numba.njit
def _wrap_all(x, out):
    for i in range(x.shape[0]):
        out[i] = K.wrap_angle(x[i])


def test_the_vectorisable_angle_wrap_equals_numpys_to_the_bit():
    # numpy's float mod is fmod plus 2 pi where negative; the piece gets the same exact remainder from the
    # split 2 pi, so the results must be identical, including where pi - angle is next to a multiple of 2 pi
    rng = np.random.default_rng(0)
    k = np.arange(-160_000, 160_000, dtype=float)
    near = np.pi - k * (2 * np.pi)
    x = np.concatenate(
        [
            rng.uniform(-50, 50, 200_000),
            rng.uniform(-1e6, 1e6, 200_000),
            rng.normal(0, 3, 100_000),
            near,
            np.nextafter(near, np.inf),
            np.nextafter(near, -np.inf),
            [0.0, -0.0, np.pi, -np.pi, 3 * np.pi, -3 * np.pi, 1e-300, -1e-300, 5e-324],
        ]
    )
    out = np.empty_like(x)
    _wrap_all(x, out)
    ref = wrap_angle(x)
    assert np.array_equal(out, ref)
    assert np.all(np.abs(out) <= np.pi)  # numpy itself gives -pi where the remainder rounds up to 2 pi


def _gains():
    return Gains(k0=5.0, k1=4.0, c0=3.0, c1=2.5, q0=2.0)


@pytest.mark.parametrize("law", list(Law))
def test_the_marching_piece_is_the_reference_bracket_of_7_to_9(law):
    rng = np.random.default_rng(1)
    g = _gains()
    kg = K.LawGains(g.k0, g.k1, g.c0, g.c1, g.q0)
    for _ in range(50):
        z, v, zp, vp, ap, off, m, dm, ddm = (rng.normal(size=2) for _ in range(9))
        pt = K.PathPoint(m[0], m[1], dm[0], dm[1], ddm[0], ddm[1], 0.0, 0.0, 0.0, 0.0)
        follower = K.marching_acceleration(
            LAW_CODES[law], False, tuple(z), tuple(v), tuple(zp), tuple(vp), tuple(ap), tuple(off), pt, kg
        )
        ref = follower_acceleration(law, z, v, zp, vp, off, g, dm=dm, ddm=ddm, z_pred_ddot=ap)
        np.testing.assert_allclose(follower, ref, rtol=1e-14, atol=1e-14)
        leader = K.marching_acceleration(
            LAW_CODES[law], True, tuple(z), tuple(v), tuple(zp), tuple(vp), tuple(ap), tuple(off), pt, kg
        )
        np.testing.assert_allclose(leader, leader_acceleration(z, v, m, dm, ddm, g), rtol=1e-14, atol=1e-14)
    assert {ETA1, ETA2, ETA3} == set(LAW_CODES.values())


@pytest.mark.parametrize("angle_error", ["wrapped", "raw"])
@pytest.mark.parametrize("mode", [0, 1])
def test_robot_inputs_are_the_reference_inputs_and_realised_acceleration(angle_error, mode):
    rng = np.random.default_rng(2)
    comm = Commutation(delta=0.017, angle_error=angle_error)
    for _ in range(50):
        xi, theta = rng.choice([-1, 1]) * rng.uniform(0.05, 1.0), rng.uniform(-20, 20)
        ref_h = HeadingReference(*(np.array(v) for v in rng.normal(size=4)))
        a = rng.normal(size=2)
        pt = K.PathPoint(
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            float(ref_h.xi),
            float(ref_h.theta),
            float(ref_h.xi_dot),
            float(ref_h.theta_dot),
        )
        u, w, ax, ay = K.robot_inputs(
            mode, math.cos(theta), math.sin(theta), xi, theta, (a[0], a[1]), pt, 2.0, angle_error == "raw"
        )
        state = np.array([[0.0, 0.0, xi, theta]])
        if mode == 1:
            ref = eta4_input(state, ref_h, 2.0, comm)[0]
            np.testing.assert_allclose([ax, ay], apply_decoupling(state, ref[None])[0], rtol=1e-13, atol=1e-13)
        else:
            ref = apply_decoupling_inverse(state, a[None])[0]
            assert (ax, ay) == (a[0], a[1])
        np.testing.assert_allclose([u, w], ref, rtol=1e-13, atol=1e-13)


def test_a_marching_robot_at_rest_has_no_turn_rate():
    u, w = K.decoupling_inverse(1.0, 0.0, 0.0, (0.3, 0.2))
    assert u == 0.3 and math.isnan(w)


def test_rule_16_piece_is_the_reference_rule_with_hysteresis():
    comm = Commutation(delta=0.02, delta_exit=0.05)
    for speed in (0.0, 0.019, 0.02, 0.03, 0.05, 0.07, -0.01, -0.06, np.nan):
        for mode in (0, 1):
            ref = next_mode(np.array([mode]), np.array([speed]), comm)[0]
            assert K.next_mode(mode, speed, comm.delta, comm.delta_exit) == ref, (speed, mode)
            assert K.next_mode(float(mode), speed, comm.delta, comm.delta_exit) == float(ref)


def test_the_bound_check_flags_nan_inf_and_the_divergence_bound():
    from unimarch.sim.result import DIVERGENCE_BOUND

    assert [K.out_of_bound(v) for v in (0.0, -1e5, DIVERGENCE_BOUND, -DIVERGENCE_BOUND, np.inf, np.nan)] == [
        0,
        0,
        1,
        1,
        1,
        1,
    ]
    assert K.out_of_bound(np.nextafter(DIVERGENCE_BOUND, 0)) == 0
