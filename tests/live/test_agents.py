"""The live controller's stacked laws against GroupController.control and RobotAgent.command."""

import numpy as np
import pytest

from unimarch.errors import InputError
from unimarch.live.agents import HostedLaws
from unimarch.model.agent import agents_for
from unimarch.model.controller import GroupController
from unimarch.model.formation import Formation
from unimarch.model.laws import Gains, Law
from unimarch.model.paths import Parabola
from unimarch.model.switching import Commutation
from unimarch.model.unicycle import output_velocity

# 1e-12: the stacked eta2 path adds the predecessor's acceleration after the rest of bracket (8) instead of
# before it; the two orders differ by a few ulps, amplified by 1/xi (>= 1/0.05 here) in A^{-1}.
TOL = 1e-12
FORMATIONS = {
    "chain3": Formation.chain([[-0.2, 0.2], [0.2, 0.2]]),
    "wedge7": Formation.shape("wedge", 7, 0.3),
    "tree6": Formation(parents=(-1, 0, 0, 1, 1, 2), offsets=np.random.default_rng(3).normal(size=(6, 2))),
}


def controller(law, formation, **comm):
    return GroupController(
        law=law,
        formation=formation,
        gains=Gains(k0=16.0, k1=8.0, c0=16.0, c1=8.0, q0=2.0),
        commutation=Commutation(delta=0.03, **comm),
    )


def random_case(rng, n):
    state = rng.normal(size=(n, 4))
    state[:, 2] = rng.choice([-1.0, 1.0], size=n) * rng.uniform(0.05, 1.0, size=n)  # xi away from 0
    mode = rng.integers(0, 2, size=n).astype(np.int8)
    t = rng.uniform(0, 20)
    return state, mode, Parabola(amplitude=0.1, period=10.0).evaluate(t)


@pytest.mark.parametrize("law", list(Law))
@pytest.mark.parametrize("shape", sorted(FORMATIONS))
@pytest.mark.parametrize("reading", ["atan", "atan2"])
def test_all_robots_in_one_process_equal_the_group_controller(law, shape, reading, rng):
    ctrl = controller(law, FORMATIONS[shape], theta_reading=reading)
    n = ctrl.n
    for _ in range(25):
        state, mode, (m, dm, ddm) = random_case(rng, n)
        want_u, want_a = ctrl.control(state, mode, m, dm, ddm)
        hosted = HostedLaws(ctrl, range(n))
        rows = [hosted.row(k) for k in range(n)]
        h_state, h_mode = state[hosted.hosted], mode[hosted.hosted]
        parent = ctrl.formation.parent_index()[hosted.hosted]
        out = hosted.evaluate(
            h_state,
            h_mode,
            np.ones(n, bool),
            state[parent, :2],
            np.full((n, 2), np.nan),
            np.full((n, 2), np.nan),
            m,
            dm,
            ddm,
        )
        np.testing.assert_allclose(out.inputs[rows], want_u, rtol=0, atol=TOL)
        np.testing.assert_allclose(out.acceleration[rows], want_a, rtol=0, atol=TOL)
        np.testing.assert_array_equal(out.velocity[rows], output_velocity(state))


@pytest.mark.parametrize("law", list(Law))
@pytest.mark.parametrize("shape", sorted(FORMATIONS))
def test_any_split_across_processes_equals_the_group_controller_given_the_remote_signals(law, shape, rng):
    """Robots whose predecessor is in another process receive its z' and z'' as messages."""
    ctrl = controller(law, FORMATIONS[shape])
    n = ctrl.n
    for _ in range(25):
        state, mode, (m, dm, ddm) = random_case(rng, n)
        want_u, want_a = ctrl.control(state, mode, m, dm, ddm)
        subset = sorted(rng.choice(n, size=rng.integers(1, n + 1), replace=False).tolist())
        hosted = HostedLaws(ctrl, subset)
        idx = np.array(hosted.hosted)
        parent = ctrl.formation.parent_index()[idx]
        # what the remote predecessors published: their velocity and realised acceleration
        out = hosted.evaluate(
            state[idx],
            mode[idx],
            np.ones(len(idx), bool),
            state[parent, :2],
            output_velocity(state)[parent],
            want_a[parent],
            m,
            dm,
            ddm,
        )
        np.testing.assert_allclose(out.inputs, want_u[idx], rtol=0, atol=TOL)
        np.testing.assert_allclose(out.acceleration, want_a[idx], rtol=0, atol=TOL)


@pytest.mark.parametrize("law", list(Law))
def test_each_robot_alone_equals_its_robot_agent(law, rng):
    ctrl = controller(law, FORMATIONS["wedge7"])
    agents = agents_for(ctrl)
    for _ in range(25):
        state, mode, (m, dm, ddm) = random_case(rng, ctrl.n)
        _, accel = ctrl.control(state, mode, m, dm, ddm)
        for k, agent in enumerate(agents):
            p = ctrl.formation.parents[k]
            signals = (
                {
                    "pred_position": state[p, :2],
                    "pred_velocity": output_velocity(state[p]),
                    "pred_acceleration": accel[p],
                }
                if p >= 0
                else {}
            )
            signals = {key: v for key, v in signals.items() if key in agent.required}
            want_u, want_a = agent.command(
                state[k], int(mode[k]), path_position=m, path_velocity=dm, path_acceleration=ddm, **signals
            )
            alone = HostedLaws(ctrl, [k])
            nan = np.full((1, 2), np.nan)
            out = alone.evaluate(
                state[[k]],
                mode[[k]],
                np.ones(1, bool),
                state[[p], :2] if p >= 0 else nan,
                output_velocity(state[[p]]) if p >= 0 else nan,
                accel[[p]] if p >= 0 else nan,
                m,
                dm,
                ddm,
            )
            np.testing.assert_allclose(out.inputs[0], want_u, rtol=0, atol=TOL)
            np.testing.assert_allclose(out.acceleration[0], want_a, rtol=0, atol=TOL)


def test_signals_a_law_is_not_entitled_to_never_reach_it(rng):
    """eta3 followers need no predecessor velocity and eta1 followers no acceleration: garbage there is ignored."""
    for law, junk in ((Law.ETA3, "velocity"), (Law.ETA1, "acceleration"), (Law.ETA2, None)):
        ctrl = controller(law, FORMATIONS["chain3"])
        state, mode, (m, dm, ddm) = random_case(rng, 3)
        hosted = HostedLaws(ctrl, [0])  # R1 alone: its predecessor R2 is remote
        base = dict(pred_velocity=output_velocity(state[[1]]), pred_acceleration=rng.normal(size=(1, 2)))
        ref = hosted.evaluate(state[[0]], np.zeros(1, np.int8), [True], state[[1], :2], m=m, dm=dm, ddm=ddm, **base)
        spoiled = dict(base)
        if junk is not None:
            spoiled[f"pred_{junk}"] = np.full((1, 2), 1e9)
            again = hosted.evaluate(
                state[[0]], np.zeros(1, np.int8), [True], state[[1], :2], m=m, dm=dm, ddm=ddm, **spoiled
            )
            np.testing.assert_array_equal(again.inputs, ref.inputs)
        else:  # eta2 does use the acceleration
            spoiled["pred_acceleration"] = base["pred_acceleration"] + 1.0
            again = hosted.evaluate(
                state[[0]], np.zeros(1, np.int8), [True], state[[1], :2], m=m, dm=dm, ddm=ddm, **spoiled
            )
            assert not np.allclose(again.inputs, ref.inputs)


def test_inactive_robots_get_no_input_and_the_others_are_unchanged(rng):
    ctrl = controller(Law.ETA1, FORMATIONS["chain3"])
    state, mode, (m, dm, ddm) = random_case(rng, 3)
    mode[:] = 0
    hosted = HostedLaws(ctrl, range(3))
    nan = np.full((3, 2), np.nan)
    parent = ctrl.formation.parent_index()[hosted.hosted]
    full = hosted.evaluate(state[hosted.hosted], mode, np.ones(3, bool), state[parent, :2], nan, nan, m, dm, ddm)
    part = hosted.evaluate(
        state[hosted.hosted], mode, np.array([True, False, True]), state[parent, :2], nan, nan, m, dm, ddm
    )
    assert np.all(np.isnan(part.inputs[1]))
    np.testing.assert_array_equal(part.inputs[[0, 2]], full.inputs[[0, 2]])


def test_hosting_an_unknown_robot_is_refused():
    with pytest.raises(InputError, match="1..3"):
        HostedLaws(controller(Law.ETA1, FORMATIONS["chain3"]), [3])


@pytest.mark.parametrize("law", list(Law))
def test_the_per_robot_reference_path_equals_the_stacked_one(law, rng):
    ctrl = controller(law, FORMATIONS["tree6"])
    for _ in range(10):
        state, mode, (m, dm, ddm) = random_case(rng, ctrl.n)
        _, want_a = ctrl.control(state, mode, m, dm, ddm)
        hosted = HostedLaws(ctrl, [0, 1, 3, 4])
        idx = np.array(hosted.hosted)
        parent = ctrl.formation.parent_index()[idx]
        args = (
            state[idx],
            mode[idx],
            np.ones(len(idx), bool),
            state[parent, :2],
            output_velocity(state)[parent],
            want_a[parent],
            m,
            dm,
            ddm,
        )
        stacked, each = hosted.evaluate(*args), hosted.evaluate_each(*args)
        np.testing.assert_allclose(each.inputs, stacked.inputs, rtol=0, atol=TOL)
        np.testing.assert_allclose(each.acceleration, stacked.acceleration, rtol=0, atol=TOL)
