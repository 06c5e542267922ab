"""Eqs. (7)-(9), (15), (17): single evaluations against a plain second implementation and by hand."""

import math

import numpy as np
import pytest

from tests.conftest import make_controller
from unimarch.errors import InputError
from unimarch.model.laws import REQUIRED_INFORMATION, Gains, Law
from unimarch.model.switching import Commutation, Mode, heading_reference, initial_mode, next_mode, wrap_angle
from unimarch.model.unicycle import apply_decoupling

G = Gains(k0=5.0, k1=5.0, c0=3.0, c1=5.0, q0=2.0)


def _plain_inputs(law, state, m, dm, ddm, offsets, gains):
    """Independent scalar implementation of (7)-(9) for the 3-robot chain, leader last."""
    n = len(state)
    z = [np.array(s[:2]) for s in state]
    zd = [np.array([s[2] * math.cos(s[3]), s[2] * math.sin(s[3])]) for s in state]
    acc = [None] * n
    out = [None] * n
    for i in reversed(range(n)):  # the leader first, then each follower after its predecessor
        if i == n - 1:
            a = ddm - gains.c1 * (zd[i] - dm) - gains.c0 * (z[i] - m)
        else:
            e = z[i] - z[i + 1] - offsets[i]
            if law == "eta1":
                a = ddm - gains.k1 * (zd[i] - zd[i + 1]) - gains.k0 * e
            elif law == "eta2":
                a = acc[i + 1] - gains.k1 * (zd[i] - zd[i + 1]) - gains.k0 * e
            else:
                a = ddm - gains.k1 * (zd[i] - dm) - gains.k0 * e
        th, xi = state[i][3], state[i][2]
        A = np.array([[math.cos(th), -xi * math.sin(th)], [math.sin(th), xi * math.cos(th)]])
        out[i] = np.linalg.solve(A, a)
        acc[i] = a
    return np.array(out)


@pytest.mark.parametrize("law", ["eta1", "eta2", "eta3"])
def test_marching_inputs_match_plain_implementation(law, rng):
    ctrl = make_controller(law)
    offsets = ctrl.formation.offsets
    for _ in range(5):
        state = rng.normal(size=(3, 4))
        state[:, 2] = rng.uniform(0.2, 1.0, 3) * rng.choice([-1, 1], 3)
        m, dm, ddm = rng.normal(size=(3, 2))
        inputs, accel = ctrl.control(state, np.zeros(3, np.int8), m, dm, ddm)
        np.testing.assert_allclose(inputs, _plain_inputs(law, state, m, dm, ddm, offsets, G), rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(apply_decoupling(state, inputs), accel, atol=1e-12)


def test_eta1_single_step_by_hand():
    # Follower R2 (index 1) at z = (1, 0), heading 0, xi = 1 (so A = I and [u, w] = a);
    # leader R3 at z = (0, 0) moving with z' = (1, 0). Offset c_32 = (0.5, 0), m'' = (0.2, -0.1).
    # e = (1, 0) - (0, 0) - (0.5, 0) = (0.5, 0); e' = 0. a = m'' - k0 e = (0.2 - 2.5, -0.1).
    ctrl = make_controller("eta1", offsets=((-0.3, 0.0), (0.5, 0.0)))
    state = np.array([[0.7, 0.0, 1.0, 0.0], [1.0, 0.0, 1.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
    inputs, _ = ctrl.control(state, np.zeros(3, np.int8), np.zeros(2), np.array([1.0, 0.0]), np.array([0.2, -0.1]))
    np.testing.assert_allclose(inputs[1], [0.2 - 2.5, -0.1], atol=1e-15)
    # Leader: z = m, z' = m' so a = m''.
    np.testing.assert_allclose(inputs[2], [0.2, -0.1], atol=1e-15)


def test_heading_reference_parabola_closed_form():
    from unimarch.model.paths import Parabola

    t = np.linspace(0, 10, 401)
    _, dm, ddm = Parabola().evaluate(t)
    w = 2 * math.pi / 10
    ref = heading_reference(dm, ddm, "atan")
    # y'/x' = 2 sin(wt) wherever cos(wt) != 0, so atan gives a smooth theta_d = atan(2 sin wt)
    np.testing.assert_allclose(ref.theta, np.arctan(2 * np.sin(w * t)), atol=1e-12)
    np.testing.assert_allclose(ref.theta_dot, 2 * w * np.cos(w * t) / (1 + 4 * np.sin(w * t) ** 2), atol=1e-9)
    # xi_d = x' cos + y' sin changes sign with cos(wt): the robots reverse along the path
    speed = np.linalg.norm(dm, axis=-1)
    np.testing.assert_allclose(np.abs(ref.xi), speed, atol=1e-12)
    assert np.all(np.sign(ref.xi[np.abs(np.cos(w * t)) > 1e-3]) == np.sign(np.cos(w * t)[np.abs(np.cos(w * t)) > 1e-3]))
    ref2 = heading_reference(dm, ddm, "atan2")
    np.testing.assert_allclose(ref2.xi, speed, atol=1e-12)  # atan2: never negative


def test_heading_reference_derivatives_finite_difference():
    from unimarch.model.paths import Lemniscate

    p = Lemniscate(amplitude=1.0, period=13.0)
    t, h = np.linspace(0.2, 12, 50), 1e-6
    for reading in ("atan", "atan2"):
        ref = heading_reference(*p.evaluate(t)[1:], reading)
        up = heading_reference(*p.evaluate(t + h)[1:], reading)
        dn = heading_reference(*p.evaluate(t - h)[1:], reading)
        smooth = np.abs(up.theta - dn.theta) < 0.1  # away from the atan reading's jumps by pi
        np.testing.assert_allclose(ref.theta_dot[smooth], ((up.theta - dn.theta) / (2 * h))[smooth], atol=1e-5)
        np.testing.assert_allclose(ref.xi_dot[smooth], ((up.xi - dn.xi) / (2 * h))[smooth], atol=1e-5)


def test_heading_reference_at_rest_uses_acceleration_direction():
    ref = heading_reference(np.array([0.0, 0.0]), np.array([-1.0, 1.0]), "atan")
    assert float(ref.theta) == pytest.approx(-math.pi / 4)
    assert float(ref.theta_dot) == 0.0 and float(ref.xi) == 0.0


def test_wrap_angle():
    wrapped = wrap_angle([math.pi, -math.pi, 3 * math.pi / 2, 0.1])
    np.testing.assert_allclose(wrapped, [math.pi, math.pi, -math.pi / 2, 0.1])


def test_commutation_rule_with_hysteresis():
    comm = Commutation(delta=0.1, delta_exit=0.2)
    mode = initial_mode(np.array([0.0, 0.15, 0.3]), comm)
    assert mode.tolist() == [Mode.ETA4, Mode.MARCHING, Mode.MARCHING]
    # inside the band nothing changes; below delta enters eta4; at/above delta_exit leaves it
    mode = next_mode(np.array([1, 0, 1, 0], np.int8), np.array([0.15, 0.15, 0.2, 0.099]), comm)
    assert mode.tolist() == [Mode.ETA4, Mode.MARCHING, Mode.MARCHING, Mode.ETA4]


def test_required_information_is_consistent():
    for law in Law:
        assert "pred_acceleration" in REQUIRED_INFORMATION[(law, "follower")] or law != Law.ETA2
        assert "pred_position" in REQUIRED_INFORMATION[(law, "follower")]
        assert "path_position" in REQUIRED_INFORMATION[(law, "leader")]
    assert "pred_acceleration" not in REQUIRED_INFORMATION[(Law.ETA1, "follower")]


def test_eta2_without_predecessor_acceleration_raises():
    from unimarch.model.laws import control_from_info

    ctrl = make_controller("eta2")
    state = np.array([[0.0, 0, 0.5, 0], [0.3, 0, 0.5, 0], [0.6, 0, 0.5, 0]])
    info = ctrl.local_info(state, np.zeros(2), np.ones(2), np.zeros(2))  # no predecessor acceleration
    with pytest.raises(InputError, match="needs pred_acceleration"):
        control_from_info(Law.ETA2, info, np.zeros(3, np.int8), G, ctrl.commutation)


@pytest.mark.parametrize("field", ["k0", "k1", "c0", "c1", "q0"])
def test_gains_must_be_positive(field):
    kwargs = {"k0": 1.0, "k1": 1.0, "c0": 1.0, "c1": 1.0, "q0": 1.0, field: -1.0}
    with pytest.raises(InputError, match=f"controller.{field} must be > 0.*got -1.0.*allow_unstable"):
        Gains(**kwargs)
    assert getattr(Gains(**kwargs, allow_unstable=True), field) == -1.0


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"delta": 0.0}, "controller.delta must be > 0"),
        ({"delta": 0.1, "delta_exit": 0.05}, "delta_exit must be >= controller.delta"),
        ({"delta": 0.1, "theta_reading": "tan"}, "theta_reading must be one of"),
        ({"delta": 0.1, "eta4_reading": "x"}, "eta4_reading must be one of"),
    ],
)
def test_commutation_validated(kwargs, match):
    with pytest.raises(InputError, match=match):
        Commutation(**kwargs)
