"""The baseline laws against closed forms: Kanayama on a line and a circle, the front point's linear error dynamics,
their information declarations, and how a scenario names them."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm

from unimarch.config.presets import load_preset
from unimarch.errors import InputError, ScenarioError
from unimarch.model.baselines import BASELINE_INFORMATION, BaselineController, BaselineLaw, required_information
from unimarch.model.formation import Formation
from unimarch.model.frontpoint import FrontPointGains, front_point
from unimarch.model.paths import Circle, StraightLine
from unimarch.model.tracking import TrackingGains
from unimarch.sim.simulate import simulate
from unimarch.theory.frontpoint_dynamics import derive_frontpoint_dynamics, frontpoint_response

CHAIN = Formation.chain([(-0.3, 0.0), (-0.3, 0.0)])


def tracking(formation=CHAIN, **kw):
    gains = {"kx": 10.0, "ky": 64.0, "ktheta": 16.0, "velocity_gain": 50.0, **kw}
    return BaselineController(law="tracking", formation=formation, gains=TrackingGains(**gains))


def frontpoint(formation=CHAIN, **kw):
    gains = {"lookahead": 0.05, "k": 2.0, "c": 3.0, "velocity_gain": 50.0, **kw}
    return BaselineController(law="frontpoint", formation=formation, gains=FrontPointGains(**gains))


# ---------------------------------------------------------------------------------------------- Kanayama
def test_kanayama_along_track_error_obeys_the_closed_form_of_law_and_servo_on_a_straight_line():
    """Heading aligned, no cross-track error: e_y and e_theta stay 0, and with d = xi - v_r the law and the servo
    give e_x' = -d, d' = k_v (k_x e_x - d): e_x'' + k_v e_x' + k_v k_x e_x = 0, solved exactly by expm."""
    ctrl = tracking(Formation.chain([]), kx=2.0, velocity_gain=20.0)
    v_r = 0.2
    path = StraightLine(start=(0.0, 0.0), velocity=(v_r, 0.0))
    x0 = np.array([[-0.1, 0.0, v_r, 0.0]])  # 0.1 m behind its target, at the reference speed
    res = simulate(ctrl, path, x0, 1.5, method="rk4", dt=2e-3, output_dt=0.01)
    ex = v_r * res.t - res.states[:, 0, 0]  # along-track error (x_r - x, heading 0)
    A = np.array([[0.0, 1.0], [-20.0 * 2.0, -20.0]])
    want = np.array([(expm(A * t) @ [0.1, 0.0])[0] for t in res.t])  # e_x(0) = 0.1, e_x'(0) = v_r - xi = 0
    assert np.max(np.abs(ex - want)) < 1e-7  # RK4 at h = 2 ms on rates <= 20/s: ~1e-9 of 0.1 m
    assert np.max(np.abs(res.states[:, 0, 1])) < 1e-12 and np.max(np.abs(res.states[:, 0, 3])) < 1e-12


def test_kanayama_brings_every_robot_onto_its_target_on_a_circle():
    ctrl = tracking()
    path = Circle(radius=0.6, period=12.0)
    m0, dm0, _ = path.evaluate(0.0)
    slots = CHAIN.slots()
    x0 = np.column_stack(
        [
            m0 + slots + [[0.05, -0.04], [-0.03, 0.06], [0.04, 0.03]],
            np.zeros(3),
            np.arctan2(dm0[1], dm0[0]) + np.array([0.4, -0.3, 0.2]),
        ]
    )
    res = simulate(ctrl, path, x0, 12.0, method="sampled", control_period=0.01, output_dt=0.05)
    final = np.linalg.norm(res.states[-1, :, :2] - (res.path[-1, 0] + slots), axis=-1)
    assert np.all(final < 1e-3), final  # from ~6 cm to ~1e-4 m (the 10 ms hold leaves a small lag)
    heading = np.arctan2(*path.evaluate(12.0)[1][::-1])
    assert np.max(np.abs(np.angle(np.exp(1j * (res.states[-1, :, 3] - heading))))) < 0.01


def test_kanayama_with_a_reversing_reference_converges_thanks_to_the_abs_vr_damping():
    """Under the atan reading a path moving to -x has v_r < 0: the target backs up. The heading damping uses
    |v_r| (the printed v_r k_theta would make the linearised (e_y, e_theta) block's trace positive)."""
    ctrl = tracking(Formation.chain([]))
    path = StraightLine(start=(0.0, 0.0), velocity=(-0.2, 0.0))
    x0 = np.array([[0.05, 0.05, 0.0, 0.2]])
    res = simulate(ctrl, path, x0, 10.0, method="sampled", control_period=0.01, output_dt=0.05)
    assert np.linalg.norm(res.errors[-1]) < 1e-3
    assert abs(res.states[-1, 0, 3]) < 1e-2  # it backs along the path, facing +x


# ---------------------------------------------------------------------------------------------- front point
def test_the_front_point_error_dynamics_are_derived_exactly_and_match_their_closed_form():
    ctrl = frontpoint()
    dyn = derive_frontpoint_dynamics(ctrl)
    k, c = 2.0, 3.0
    want = np.array([[-k, k, 0.0], [0.0, -k, c], [0.0, 0.0, -c]])  # e_i' = -k e_i + (k or c) e_(i+1)
    np.testing.assert_allclose(dyn.G, want, atol=1e-12)
    assert sorted(e.real for e in dyn.eigenvalues) == [-c, -k, -k]
    graph = Formation.shape("wedge", 5, 0.3, neighbours="two-ahead")  # several neighbours: G = -k I + k W
    g = derive_frontpoint_dynamics(frontpoint(graph))
    W = graph.weight_matrix()
    lead = graph.leader
    expect = -k * np.eye(5) + k * W
    expect[:, lead] *= c / k
    expect[lead] = 0.0
    expect[lead, lead] = -c
    np.testing.assert_allclose(g.G, expect, atol=1e-12)


def test_front_point_errors_decay_as_the_linear_dynamics_predict_up_to_the_servo_lag():
    """From a started servo (xi = v), the simulated front-point errors follow expm(G t) e_p(0); what is left is
    the servo's lag, of order (k / k_v) |e|: it shrinks as k_v grows."""
    path = StraightLine(start=(0.0, 0.0), velocity=(0.15, 0.05))
    deviations = []
    for kv in (100.0, 400.0):
        ctrl = frontpoint(velocity_gain=kv)
        m0 = path.evaluate(0.0)[0]
        pose = np.column_stack(
            [m0 + CHAIN.slots() + [[0.04, -0.03], [-0.02, 0.05], [0.03, 0.02]], np.zeros(3), [0.3, -0.2, 0.1]]
        )
        pose[:, :2] -= 0.05 * np.column_stack([np.cos(pose[:, 3]), np.sin(pose[:, 3])])
        v, _ = ctrl.kinematic_command(pose, *path.evaluate(0.0))
        pose[:, 2] = v  # the servo starts settled
        res = simulate(ctrl, path, pose, 1.0, method="rk4", dt=2e-3, output_dt=0.01)
        dyn = derive_frontpoint_dynamics(ctrl)
        e_sim = CHAIN.errors(front_point(res.states, 0.05), res.path[:, 0])
        e_lin = frontpoint_response(dyn, e_sim[0], res.t)
        deviations.append(np.max(np.abs(e_sim - e_lin)) / np.max(np.abs(e_sim[0])))
    assert deviations[0] < 5 * 3.0 / 100.0  # within 5 (c / k_v) of the initial error
    assert deviations[1] < deviations[0] / 2.5  # and about 1/k_v: x4 in k_v, x~4 smaller


def test_front_point_headings_settle_at_the_closed_form_lag_on_a_circle_and_agree():
    """With eq. (5)'s world-frame offsets every front point moves with m' in the steady state, so every heading
    obeys theta' = (V / l) sin(phi - theta): on a circle of radius R (curvature 1/R) it settles at
    phi - arcsin(l / R), the same for all robots, at the rate (V / l) cos(arcsin(l / R))."""
    R, ell = 0.5, 0.05
    path = Circle(radius=R, period=10.0)
    ctrl = frontpoint(lookahead=ell, k=3.0, c=3.0)
    m0, dm0, _ = path.evaluate(0.0)
    phi0 = math.atan2(dm0[1], dm0[0])
    x0 = np.column_stack(
        [
            m0 + CHAIN.slots() + [[0.03, 0.02], [-0.02, 0.03], [0.02, -0.02]],
            np.zeros(3),
            phi0 + np.array([0.5, -0.4, 0.3]),
        ]
    )
    res = simulate(ctrl, path, x0, 5.0, method="sampled", control_period=0.004, output_dt=0.02)
    _, dm, _ = path.evaluate(res.t[-1])
    lag = np.angle(np.exp(1j * (math.atan2(dm[1], dm[0]) - res.states[-1, :, 3])))
    np.testing.assert_allclose(lag, math.asin(ell / R), atol=1e-4)  # 0.10017 rad; measured within 1e-6
    spread = np.ptp(res.states[-1, :, 3])
    assert spread < 1e-4
    # the midpoint sits l behind the front point: the leader's tracking error tends to l
    assert abs(np.linalg.norm(res.errors[-1, CHAIN.leader]) - ell) < 1e-4


# ---------------------------------------------------------------------------------------------- information
@pytest.mark.parametrize("law", list(BaselineLaw))
def test_a_robots_command_depends_only_on_the_signals_its_law_declares(law, rng):
    ctrl = frontpoint() if law == BaselineLaw.FRONTPOINT else tracking()
    state = np.column_stack([rng.normal(size=(3, 2)), rng.uniform(0.1, 0.3, 3), rng.uniform(-1, 1, 3)])
    m, dm, ddm = rng.normal(size=(3, 2))
    v, w = ctrl.kinematic_command(state, m, dm, ddm)
    for k in range(3):
        role = "leader" if k == CHAIN.leader else "follower"
        need = required_information(law, role)
        others = state.copy()
        changed = [j for j in range(3) if j != k and not (j == k + 1 and "pred_front_point" in need)]
        others[changed] += rng.normal(size=(len(changed), 4))
        ddm2 = ddm if "path_acceleration" in need else ddm + 1.0
        v2, w2 = ctrl.kinematic_command(others, m, dm, ddm2)
        assert (v2[k], w2[k]) == (v[k], w[k]), (law, k)
    assert "pred_front_point" in BASELINE_INFORMATION[(BaselineLaw.FRONTPOINT, "follower")]
    assert not any(s.startswith("pred_") for s in required_information("tracking", "follower"))


# ---------------------------------------------------------------------------------------------- scenarios
def test_a_scenario_names_a_baseline_and_fills_in_its_defaults():
    sc = load_preset("paper-4.1").with_override("controller.law", "frontpoint")
    g = sc.controller.gains
    assert isinstance(sc.controller, BaselineController) and g.lookahead == 0.05
    slowest = lambda b, a: -max(np.roots([1, b, a]).real)  # noqa: E731
    assert g.k == pytest.approx(slowest(5.0, 5.0)) and g.c == pytest.approx(slowest(5.0, 3.0))
    assert sc.to_dict()["controller"]["frontpoint_k"] == pytest.approx(g.k)
    tr = load_preset("paper-4.1").with_override("controller.law", "tracking").controller.gains
    assert (tr.kx, tr.ky, tr.ktheta) == (10.0, 64.0, 16.0)


def test_bad_baseline_settings_are_refused_with_one_line():
    base = load_preset("paper-4.1").to_dict()
    ctrl = {"law": "frontpoint", "lookahead": 0.05}
    with pytest.raises(ScenarioError, match=r"controller.frontpoint_k is required for law frontpoint"):
        load_preset("paper-4.1").__class__.from_dict({**base, "controller": ctrl})
    with pytest.raises(ScenarioError, match=r"controller.lookahead must be > 0"):
        load_preset("paper-4.1").with_overrides([("controller.law", "frontpoint"), ("controller.lookahead", 0.0)])
    with pytest.raises(ScenarioError, match=r"controller.k0 is required"):
        load_preset("paper-4.1").__class__.from_dict({**base, "controller": {"law": "eta1"}})
    with pytest.raises(InputError, match=r"engine = 'numba' runs eta1-eta3 only"):
        load_preset("paper-4.1").with_overrides([("controller.law", "tracking"), ("simulation.engine", "numba")]).run()


def test_live_refuses_a_baseline_law_with_one_line():
    from unimarch.live.agents import HostedLaws

    with pytest.raises(InputError, match=r"unimarch live runs controller.law = eta1, eta2 or eta3; got 'tracking'"):
        HostedLaws(tracking(), [0])


def test_continuous_and_rk4_agree_on_a_baseline_run_without_any_mode_event():
    """The continuous method watches no rule-(16) crossing for a law without commutation (a front point may pass
    through xi = 0 freely); its result is RK4's to the step's accuracy and every robot stays marching."""
    sc = load_preset("paper-4.1").with_override("controller.law", "frontpoint")
    a = simulate(sc.controller, sc.path, sc.initial_state, 0.5, method="continuous", output_dt=0.01)
    b = simulate(sc.controller, sc.path, sc.initial_state, 0.5, method="rk4", dt=2e-3, output_dt=0.01)
    assert np.max(np.abs(a.states - b.states)) < 1e-7  # RK4's error at h = 2 ms on the 50/s servo: ~4e-8
    assert not a.switches and np.all(a.modes == 0) and np.all(b.modes == 0)


def test_analyze_gives_the_front_points_eigenvalues_and_refuses_tracking_with_one_line():
    from click.testing import CliRunner

    from unimarch.cli.main import cli

    res = CliRunner().invoke(cli, ["analyze", "--law", "frontpoint", "--no-simulate", "--json"])
    assert res.exit_code == 0, res.output
    import json

    rep = json.loads(res.output)
    k = -max(np.roots([1, 5.0, 5.0]).real)
    c = -max(np.roots([1, 5.0, 3.0]).real)
    assert sorted(e[0] for e in rep["eigenvalues"]) == pytest.approx(sorted([-c, -k, -k]))
    assert rep["heading"]["stops"] == 4  # the parabola stops every 5 s over t_f = 20 s
    res = CliRunner().invoke(cli, ["analyze", "--law", "tracking", "--no-simulate"])
    assert res.exit_code == 2 and "law tracking (Kanayama) has none" in res.output


def test_auto_runs_a_baseline_on_numpy_with_a_note_and_the_step_checks_know_its_rates():
    pytest.importorskip("numba")
    sc = load_preset("paper-4.1").with_overrides(
        [("controller.law", "tracking"), ("simulation.method", "sampled"), ("simulation.t_final", 0.1)]
    )
    assert any("law tracking ran on the numpy reference" in n for n in sc.run().notes)
    # the held-input loop of the servo u = k_v (v - xi) is stable for T < 2 / k_v: 0.02 s > 2 / 200
    with pytest.raises(InputError, match=r"control_period = 0.02 s is beyond the stability bound 0.01 s"):
        sc.with_override("controller.velocity_gain", 200.0).check()
