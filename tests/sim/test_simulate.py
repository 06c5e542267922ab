"""Simulation against independent oracles: the linear error dynamics (10), Theorem 2's exponential
decay, the exact hold solution, a second integration method, and rigid-motion invariance."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from tests.conftest import PAPER_X0, make_controller
from unimarch.errors import SimulationError
from unimarch.model.controller import GroupController
from unimarch.model.formation import Formation
from unimarch.model.laws import Gains
from unimarch.model.paths import Lemniscate, Parabola, StraightLine
from unimarch.model.switching import Commutation, Mode, heading_reference, wrap_angle
from unimarch.model.unicycle import extended_rhs, zoh_propagate
from unimarch.sim.metrics import J_integral
from unimarch.sim.simulate import simulate


def _error_matrices(law, n, k0, k1, c0, c1):
    """F, D of eq. (10) for the chain (leader last), derived by hand from (7)-(9) in the test itself."""
    F, D = np.zeros((n, n)), np.zeros((n, n))
    F[-1, -1], D[-1, -1] = -c1, -c0
    for i in range(n - 1):
        F[i, i], D[i, i] = -k1, -k0
        to_leader = i + 1 == n - 1
        if law == "eta1":
            F[i, i + 1], D[i, i + 1] = (c1, c0) if to_leader else (k1, k0)
        elif law == "eta3":
            F[i, i + 1], D[i, i + 1] = (c1 - k1, c0) if to_leader else (0.0, k0)
    return F, D


@pytest.mark.parametrize("law", ["eta1", "eta2", "eta3"])
def test_errors_follow_linear_error_dynamics_away_from_switching(law, rng):
    n, gains = 4, Gains(k0=2.0, k1=3.0, c0=1.5, c1=2.5, q0=2.0)
    offsets = rng.uniform(-0.5, 0.5, size=(n - 1, 2))
    ctrl = GroupController(
        law=law, formation=Formation.chain(offsets), gains=gains, commutation=Commutation(delta=0.017)
    )
    path = StraightLine(start=(0.0, 0.0), velocity=(0.6, 0.25))
    slots = ctrl.formation.slots()
    x0 = np.zeros((n, 4))
    x0[:, :2] = slots + rng.normal(scale=0.05, size=(n, 2))
    x0[:, 2] = 0.65 + rng.normal(scale=0.03, size=n)
    x0[:, 3] = math.atan2(0.25, 0.6) + rng.normal(scale=0.05, size=n)
    res = simulate(ctrl, path, x0, 6.0, output_dt=0.01)
    assert res.switches == () and np.all(res.modes == Mode.MARCHING)  # never near xi = 0
    F, D = _error_matrices(law, n, gains.k0, gains.k1, gains.c0, gains.c1)
    big = np.block([[np.zeros((n, n)), np.eye(n)], [D, F]])
    parent = ctrl.formation.parent_index()
    zd0 = np.stack([x0[:, 2] * np.cos(x0[:, 3]), x0[:, 2] * np.sin(x0[:, 3])], -1)
    m0, dm0, _ = path.evaluate(0.0)
    ed0 = zd0 - zd0[parent]
    ed0[-1] = zd0[-1] - dm0
    for axis in range(2):
        g0 = np.concatenate([res.errors[0, :, axis], ed0[:, axis]])
        predicted = np.array([(expm(big * t) @ g0)[:n] for t in res.t[::25]])
        np.testing.assert_allclose(res.errors[::25, :, axis], predicted, atol=2e-7)


@pytest.mark.parametrize(
    "path,reading",
    [(Parabola(), "atan"), (Lemniscate(amplitude=0.5, period=15.0), "atan2")],
    ids=["parabola-atan", "lemniscate-atan2"],
)
def test_eta4_derivative_reading_gives_theorem2_decay(path, reading):
    # delta far above any speed keeps every robot in eta4: eps = theta - theta_d must decay as exp(-q0 t).
    # (theta_d must be smooth: atan on the parabola, whose velocity reverses; atan2 on the lemniscate.)
    ctrl = make_controller("eta1", delta=50.0, theta_reading=reading)
    x0 = PAPER_X0.copy()
    x0[:, 3] = [0.4, -0.3, 0.9]
    x0[:, 2] = [0.1, 0.0, -0.05]
    res = simulate(ctrl, path, x0, 3.0, output_dt=0.01)
    assert np.all(res.modes == Mode.ETA4)
    ref = heading_reference(res.path[:, 1], res.path[:, 2], reading)
    eps = wrap_angle(res.states[..., 3] - ref.theta[:, None])
    eps_xi = res.states[..., 2] - ref.xi[:, None]
    decay = np.exp(-2.0 * res.t)[:, None]
    np.testing.assert_allclose(eps, eps[0] * decay, atol=1e-7)
    np.testing.assert_allclose(eps_xi, eps_xi[0] * decay, atol=1e-7)


def test_eta4_printed_reading_does_not_give_the_decay():
    ctrl = make_controller("eta1", delta=50.0, theta_reading="atan2", eta4_reading="printed")
    x0 = PAPER_X0.copy()
    x0[:, 3] = [0.4, -0.3, 0.9]
    res = simulate(ctrl, Lemniscate(amplitude=0.5, period=15.0), x0, 3.0, output_dt=0.01)
    ref = heading_reference(res.path[:, 1], res.path[:, 2], "atan2")
    eps = wrap_angle(res.states[..., 3] - ref.theta[:, None])
    assert np.max(np.abs(eps - eps[0] * np.exp(-2.0 * res.t)[:, None])) > 1e-2


@pytest.mark.parametrize("w", [0.0, 1e-9, 0.3, 4.0, 120.0])
def test_zoh_propagate_matches_ode_solution(w, rng):
    state = rng.normal(size=(3, 4))
    inputs = np.column_stack([rng.normal(size=3), w * rng.choice([-1.0, 1.0], 3)])
    tau = 0.02

    def rhs(_t, y):
        return extended_rhs(y.reshape(3, 4), inputs).ravel()

    ode = solve_ivp(rhs, (0, tau), state.ravel(), method="DOP853", rtol=1e-13, atol=1e-15).y[:, -1]
    np.testing.assert_allclose(zoh_propagate(state, inputs, tau).ravel(), ode, rtol=1e-11, atol=1e-13)


def test_zoh_straight_line_by_hand():
    # w = 0: the robot moves along its heading by xi0 tau + u tau^2 / 2.
    out = zoh_propagate(np.array([[1.0, 2.0, 0.5, math.pi / 6]]), np.array([[0.2, 0.0]]), 2.0)
    d = 0.5 * 2 + 0.2 * 4 / 2
    np.testing.assert_allclose(out, [[1 + d * math.cos(math.pi / 6), 2 + d * math.sin(math.pi / 6), 0.9, math.pi / 6]])


def test_paper_41_starts_in_eta4_and_events_are_located():
    ctrl = make_controller("eta1")
    res = simulate(ctrl, Parabola(), PAPER_X0, 3.5, output_dt=1e-4)
    assert np.all(res.initial_modes == Mode.ETA4)
    firsts = {}
    for ev in res.switches:
        firsts.setdefault(ev.robot, ev)
    assert all(ev.old == Mode.ETA4 and ev.new == Mode.MARCHING for ev in firsts.values())
    assert len(firsts) == 3
    for ev in res.switches:  # |xi| at every located switch equals delta (linear interpolation on a 0.1 ms grid)
        xi_at = np.interp(ev.t, res.t, np.abs(res.states[:, ev.robot, 2]))
        assert xi_at == pytest.approx(0.017, abs=2e-6)


def test_three_methods_agree_on_paper_41():
    ctrl = make_controller("eta1")
    t_f = 3.5  # includes the first turning point of the path (t = 2.5 s) and its switches
    cont = simulate(ctrl, Parabola(), PAPER_X0, t_f, output_dt=1e-3)
    rk4 = simulate(ctrl, Parabola(), PAPER_X0, t_f, method="rk4", dt=1e-3, output_dt=1e-3)
    samp = simulate(ctrl, Parabola(), PAPER_X0, t_f, method="sampled", control_period=5e-4, output_dt=5e-4)
    j = J_integral(cont)
    assert J_integral(rk4) == pytest.approx(j, rel=2e-3)
    assert J_integral(samp) == pytest.approx(j, rel=2e-3)
    np.testing.assert_allclose(rk4.states[-1, :, :2], cont.states[-1, :, :2], atol=2e-3)
    assert len(rk4.switches) == len(cont.switches) == len(samp.switches)
    for k in range(3):  # the same switches per robot, at times within one RK4 step
        a = [(ev.new, ev.t) for ev in rk4.switches if ev.robot == k]
        b = [(ev.new, ev.t) for ev in cont.switches if ev.robot == k]
        assert [m for m, _ in a] == [m for m, _ in b]
        assert np.all(np.abs(np.array([t for _, t in a]) - [t for _, t in b]) <= 1.5e-3)


class _Moved:
    """A path moved rigidly: m -> R m + p."""

    kind = "moved"

    def __init__(self, base, angle, shift):
        c, s = math.cos(angle), math.sin(angle)
        self.R, self.p, self.base = np.array([[c, -s], [s, c]]), np.asarray(shift), base

    def evaluate(self, t):
        m, dm, ddm = self.base.evaluate(t)
        return m @ self.R.T + self.p, dm @ self.R.T, ddm @ self.R.T


@settings(max_examples=12, deadline=None)
@given(
    angle=st.floats(-math.pi, math.pi),
    dx=st.floats(-5, 5),
    dy=st.floats(-5, 5),
    law=st.sampled_from(["eta1", "eta2", "eta3"]),
)
def test_rigid_motion_leaves_errors_unchanged(angle, dx, dy, law):
    # Rotations need the atan2 reading of (17): atan(y'/x') is not rotation-equivariant (it folds the
    # heading into (-pi/2, pi/2) relative to the x axis). Translations are checked with the default too.
    # The run stops before the path's turning point at t = 2.5 s: there atan2's theta_d jumps by pi, the
    # heading error sits at +-pi and the sign of the turn is decided by rounding (wrap at pi).
    x0 = PAPER_X0
    base = simulate(
        make_controller(law, theta_reading="atan2"),
        Parabola(),
        x0,
        2.4,
        method="sampled",
        control_period=0.01,
        output_dt=0.01,
    )
    c, s = math.cos(angle), math.sin(angle)
    R = np.array([[c, -s], [s, c]])
    offs = np.array([[-0.3, 0.0], [-0.3, 0.0]]) @ R.T
    moved_x0 = x0.copy()
    moved_x0[:, :2] = x0[:, :2] @ R.T + [dx, dy]
    moved_x0[:, 3] += angle
    moved = simulate(
        make_controller(law, offsets=offs, theta_reading="atan2"),
        _Moved(Parabola(), angle, (dx, dy)),
        moved_x0,
        2.4,
        method="sampled",
        control_period=0.01,
        output_dt=0.01,
    )
    np.testing.assert_allclose(np.linalg.norm(moved.errors, axis=-1), np.linalg.norm(base.errors, axis=-1), atol=1e-9)
    np.testing.assert_array_equal(moved.modes, base.modes)
    shifted_x0 = x0.copy()
    shifted_x0[:, :2] += [dx, dy]
    shifted = simulate(
        make_controller(law),
        _Moved(Parabola(), 0.0, (dx, dy)),
        shifted_x0,
        2.4,
        method="sampled",
        control_period=0.01,
        output_dt=0.01,
    )
    default = simulate(make_controller(law), Parabola(), x0, 2.4, method="sampled", control_period=0.01, output_dt=0.01)
    np.testing.assert_allclose(shifted.errors, default.errors, atol=1e-9)


@pytest.mark.parametrize("method", ["continuous", "sampled"])
def test_divergence_raises_domain_error_with_time_and_robot(method):
    gains = Gains(k0=-400.0, k1=-40.0, c0=3.0, c1=5.0, q0=2.0, allow_unstable=True)
    # hysteresis: with one threshold the unstable followers slide on |xi| = delta before they diverge
    ctrl = make_controller("eta2", gains=gains, delta_exit=0.03)
    with pytest.raises(SimulationError, match=r"diverged at t = [0-9.e+-]+ s.*robot R[12]"):
        simulate(ctrl, Parabola(), PAPER_X0, 60.0, method=method)


@pytest.mark.parametrize("rtol,atol", [(1e-7, 1e-9), (1e-9, 1e-11), (1e-11, 1e-11), (1e-12, 1e-14)])
def test_simultaneous_crossings_all_switch(rtol, atol):
    # In eta4 from the same xi(0) = 0 all three robots have identical xi(t) and cross delta together;
    # solve_ivp reports only the first terminal event, the others must still switch at that instant.
    ctrl = make_controller("eta1")
    res = simulate(ctrl, Parabola(), PAPER_X0, 0.5, rtol=rtol, atol=atol)
    assert sorted(ev.robot for ev in res.switches) == [0, 1, 2]
    assert len({ev.t for ev in res.switches}) == 1
    assert np.all(res.modes[-1] == Mode.MARCHING)


def test_J_insensitive_to_solver_tolerance():
    ctrl = make_controller("eta2")
    tolerances = ((1e-7, 1e-9), (1e-11, 1e-11))
    j = [J_integral(simulate(ctrl, Parabola(), PAPER_X0, 8.0, rtol=r, atol=a)) for r, a in tolerances]
    assert j[0] == pytest.approx(j[1], rel=1e-7)
