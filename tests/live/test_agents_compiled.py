"""The compiled per-robot step (``sim/kernels/agent.py``) against the numpy reference :meth:`RobotAgent.command`.

Tolerance: each output component within ``TOL * max(1, |reference vector|)``. The step uses the kernels'
sin/cos (fdlibm polynomials, <= 1 ulp from libm) and may fuse multiply-adds, so agreement is to rounding,
amplified by ``1/xi`` in ``A^{-1}`` near ``xi = delta``; observed <= 1e-14 here (8.8e-15).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

numba = pytest.importorskip("numba")

from unimarch.config.presets import load_preset  # noqa: E402
from unimarch.errors import InputError  # noqa: E402
from unimarch.live import agents as live_agents  # noqa: E402
from unimarch.live.agents import CompiledAgent, HostedLaws, path_rows  # noqa: E402
from unimarch.live.controller import ControlCore  # noqa: E402
from unimarch.live.settings import live_settings  # noqa: E402
from unimarch.model.agent import agents_for  # noqa: E402
from unimarch.model.avoidance import Avoidance  # noqa: E402
from unimarch.model.controller import GroupController  # noqa: E402
from unimarch.model.formation import Formation  # noqa: E402
from unimarch.model.laws import REQUIRED_INFORMATION, Gains, Law  # noqa: E402
from unimarch.model.paths import Parabola  # noqa: E402
from unimarch.model.switching import Commutation, Mode, next_mode  # noqa: E402
from unimarch.sim.kernels.agent import (  # noqa: E402
    ACC,
    POS,
    SIGNAL_BITS,
    SIGNAL_COLUMNS,
    VEL,
    agent_command,
    entitled_only,
    hosted_modes,
)

TOL = 1e-12
DELTA = 0.03
NS = 1_000_000_000
T0 = 1_765_000_000 * NS


def ring() -> Formation:
    """Leader R4; R1..R3 each follow the leader and the next one round a directed cycle (weights 1, 0.7)."""
    ang = np.deg2rad([150.0, 210.0, 270.0])
    slots = np.vstack([np.c_[0.3 * np.cos(ang), 0.3 * np.sin(ang)], [0.0, 0.0]])
    edges = [(i, 3, 1.0, slots[i] - slots[3]) for i in range(3)]
    edges += [(i, (i + 1) % 3, 0.7, slots[i] - slots[(i + 1) % 3]) for i in range(3)]
    return Formation(n=4, edges=edges)


FORMATIONS = {
    "chain3": Formation.chain([[-0.2, 0.2], [0.2, 0.2]]),
    "tree6": Formation(parents=(-1, 0, 0, 1, 1, 2), offsets=np.random.default_rng(3).normal(size=(6, 2))),
    "ring4": ring(),
}
READINGS = [
    dict(theta_reading=a, eta4_reading=b, angle_error=c)
    for a, b, c in itertools.product(("atan", "atan2"), ("derivative", "printed"), ("wrapped", "raw"))
]


def controller(law, formation, **comm):
    return GroupController(
        law=law,
        formation=formation,
        gains=Gains(k0=16.0, k1=8.0, c0=16.0, c1=8.0, q0=2.0),
        commutation=Commutation(delta=DELTA, **comm),
    )


WORST = [0.0]  # the largest scaled difference seen (printed by -s runs; the docstring quotes it)


def close(got, want):
    got, want = np.asarray(got), np.asarray(want)
    finite = np.isfinite(want)
    scale = max(1.0, float(np.max(np.abs(want[finite]), initial=0.0)))
    np.testing.assert_allclose(got, want, rtol=0, atol=TOL * scale)
    if finite.any():
        WORST[0] = max(WORST[0], float(np.max(np.abs(got[finite] - want[finite]))) / scale)


def teardown_module():
    print(f"\nlargest difference / scale: {WORST[0]:.2e}")


def random_xi(rng):
    """Moving, near delta (both sides), at rest."""
    kind = rng.integers(0, 4)
    sign = rng.choice([-1.0, 1.0])
    if kind == 0:
        return sign * rng.uniform(0.05, 1.5)
    if kind == 1:
        return sign * DELTA * (1.0 + rng.choice([-1.0, 1.0]) * 10.0 ** rng.uniform(-12, -2))
    if kind == 2:
        return sign * DELTA
    return 0.0


def random_path(rng):
    m, dm, ddm = rng.normal(size=(3, 2))
    kind = rng.integers(0, 4)
    if kind == 1:
        dm = np.zeros(2)  # at rest: (17) takes the direction from m''
    elif kind == 2:
        dm, ddm = np.zeros(2), np.zeros(2)
    elif kind == 3:
        dm[0] = 0.0  # velocity along y: atan's copysign branch
    return m, dm, ddm


def signals(rng, agent):
    d = max(len(agent.neighbours), 1)
    shape = (2,) if d == 1 and rng.random() < 0.5 else (d, 2)  # one neighbour may come as one pair
    return {
        "pred_position": rng.normal(size=shape),
        "pred_velocity": rng.normal(size=shape),
        "pred_acceleration": rng.normal(size=shape),
    }


@pytest.mark.parametrize("law", list(Law))
@pytest.mark.parametrize("shape", sorted(FORMATIONS))
@pytest.mark.parametrize("reading", range(len(READINGS)))
def test_the_compiled_step_equals_robot_agent_command(law, shape, reading, rng):
    ctrl = controller(law, FORMATIONS[shape], **READINGS[reading])
    for agent in agents_for(ctrl):
        fast = CompiledAgent(agent)
        assert fast.compiled and fast.why == ""
        for _ in range(12):
            state = rng.normal(size=4) * [1.0, 1.0, 1.0, 4.0]
            state[2] = random_xi(rng)
            m, dm, ddm = random_path(rng)
            kw = dict(path_position=m, path_velocity=dm, path_acceleration=ddm)
            if not agent.is_leader:
                kw |= {k: v for k, v in signals(rng, agent).items() if k in agent.required}
            for mode in (Mode.MARCHING, Mode.ETA4):
                with np.errstate(divide="ignore", invalid="ignore"):
                    want = agent.command(state, int(mode), **kw)
                got = fast.command(state, int(mode), **kw)
                for g, w in zip(got, want, strict=True):
                    if state[2] == 0.0 and mode == Mode.MARCHING:
                        assert np.isnan(g[1]) == np.isnan(w[1])  # A^-1 has no value at rest
                    close(g, w)


@pytest.mark.parametrize("law", list(Law))
def test_signals_a_law_is_not_entitled_to_are_not_read(law, rng):
    ctrl = controller(law, FORMATIONS["chain3"])
    agent = next(a for a in agents_for(ctrl) if not a.is_leader)
    fast = CompiledAgent(agent)
    state = np.array([0.1, -0.2, 0.4, 0.3])
    path = dict(path_position=(1.0, 2.0), path_velocity=(0.2, 0.1), path_acceleration=(0.0, -0.1))
    needed = {k: v for k, v in signals(rng, agent).items() if k in agent.required}
    extra = {k: (1e6, -1e6) for k in ("pred_position", "pred_velocity", "pred_acceleration") if k not in needed}
    assert extra or law == Law.ETA2
    base = fast.command(state, 0, **needed, **path)
    more = fast.command(state, 0, **needed, **extra, **path)
    for a, b in zip(base, more, strict=True):
        assert np.array_equal(a, b)


@pytest.mark.parametrize("law", list(Law))
def test_a_missing_signal_raises_the_references_error_and_only_in_the_marching_mode(law):
    ctrl = controller(law, FORMATIONS["chain3"])
    state = np.array([0.1, -0.2, 0.4, 0.3])
    for agent in agents_for(ctrl):
        fast = CompiledAgent(agent)
        full = {
            "pred_position": (0.0, 0.1),
            "pred_velocity": (0.1, 0.0),
            "pred_acceleration": (0.0, 0.0),
            "path_position": (0.0, 0.0),
            "path_velocity": (0.1, 0.0),
            "path_acceleration": (0.0, 0.0),
        }
        full = {k: v for k, v in full.items() if k in agent.required}
        for name in full:
            kw = {k: v for k, v in full.items() if k != name}
            with pytest.raises(InputError) as want:
                agent.command(state, 0, **kw)
            with pytest.raises(InputError) as got:
                fast.command(state, 0, **kw)
            assert str(got.value) == str(want.value)
            if name not in ("path_velocity", "path_acceleration"):  # eta4's (17) needs those
                fast.command(state, int(Mode.ETA4), **kw)


def test_avoidance_is_not_compiled_and_falls_back_to_the_reference_with_the_reason():
    f = Formation.chain([[-0.5, 0.0], [-0.5, 0.0]])
    ctrl = GroupController(
        law=Law.ETA1,
        formation=f,
        gains=Gains(k0=5, k1=5, c0=3, c1=5, q0=2),
        commutation=Commutation(delta=DELTA),
        avoidance=Avoidance(detection_radius=0.3, safety_distance=0.1, radial_gain=0.5, tangential_gain=0.5),
    )
    agent = agents_for(ctrl)[0]
    fast = CompiledAgent(agent)
    assert not fast.compiled and "avoidance" in fast.why
    kw = dict(
        pred_position=(0.5, 0.0),
        pred_velocity=(0.1, 0.0),
        path_velocity=(0.1, 0.0),
        path_acceleration=(0.0, 0.0),
        near_positions=[(0.1, 0.05)],
        near_velocities=[(0.0, 0.0)],
    )
    state = np.array([0.0, 0.0, 0.3, 0.1])
    for a, b in zip(fast.command(state, 0, **kw), agent.command(state, 0, **kw), strict=True):
        assert np.array_equal(a, b)


@numba.njit
def _entitled(needs, sig):
    entitled_only(needs, sig)


def test_signals_outside_the_needs_become_nan_before_the_law_runs():
    # the laws do not read them (test above); this is the guard that would make one that did give nan
    for law in Law:
        for role in ("leader", "follower"):
            need = REQUIRED_INFORMATION[(law, role)]
            sig = np.arange(12.0).reshape(2, SIGNAL_COLUMNS)
            _entitled(sum(SIGNAL_BITS[k] for k in need if k in SIGNAL_BITS), sig)
            for name, col in (("pred_position", POS), ("pred_velocity", VEL), ("pred_acceleration", ACC)):
                assert np.isnan(sig[:, col : col + 2]).all() == (name not in need)
                assert np.isfinite(sig[:, col : col + 2]).all() == (name in need)


@pytest.mark.parametrize("law", list(Law))
def test_a_padded_neighbour_slot_is_never_used_even_when_it_holds_nan(law, rng):
    # LocalInfo's padding rule (weight 0); RobotAgent has none, so the step is called directly
    from unimarch.sim.kernels.layout import LAW_CODES

    needs = sum(SIGNAL_BITS[k] for k in REQUIRED_INFORMATION[(law, "follower")] if k in SIGNAL_BITS)
    gains = np.array([16.0, 8.0, 16.0, 8.0, 2.0])
    table = path_rows(Parabola(amplitude=0.1, period=10.0), [3.0], Commutation(delta=DELTA))
    for _ in range(20):
        state = rng.normal(size=4)
        sig, off = rng.normal(size=(3, SIGNAL_COLUMNS)), rng.normal(size=(3, 2))
        w = np.array([0.4, 1.3, 0.0])
        padded = sig.copy()
        padded[2] = np.nan
        a, b = np.empty(4), np.empty(4)
        assert (
            agent_command(LAW_CODES[law], False, needs, state, 0, sig[:2], off[:2], w[:2], table, 0, gains, False, a)
            == 0
        )
        assert agent_command(LAW_CODES[law], False, needs, state, 0, padded, off, w, table, 0, gains, False, b) == 0
        assert np.array_equal(a, b)


def hosted_case(rng, ctrl, laws):
    n = laws.h
    state = rng.normal(size=(n, 4))
    state[:, 2] = [random_xi(rng) for _ in range(n)]
    mode = rng.integers(0, 2, size=n).astype(np.int8)
    active = rng.random(n) < 0.8
    for i in range(n):  # a follower of a held hosted predecessor holds (the watchdog's rule)
        if laws.local_row[i] >= 0 and not active[laws.local_row[i]]:
            active[i] = False
    pred_pos, pred_vel, pred_acc = rng.normal(size=(3, n, 2))
    return state, mode, active, pred_pos, pred_vel, pred_acc


@pytest.mark.parametrize("law", list(Law))
@pytest.mark.parametrize("shape", ["chain3", "tree6"])
@pytest.mark.parametrize("groups", ["all", "split"])
def test_the_hosted_compiled_step_equals_one_robot_agent_command_per_robot(law, shape, groups, rng):
    ctrl = controller(law, FORMATIONS[shape], theta_reading="atan2")
    n = ctrl.n
    hosted = [list(range(n))] if groups == "all" else [list(range(0, n, 2)), list(range(1, n, 2))]
    path = Parabola(amplitude=0.1, period=10.0)
    for robots in hosted:
        laws = HostedLaws(ctrl, robots)
        for _ in range(25):
            t = rng.uniform(0, 20)
            table = path_rows(path, [t], ctrl.commutation)
            m, dm, ddm = table[0, 0:2], table[0, 2:4], table[0, 4:6]  # the same path terms for both
            args = hosted_case(rng, ctrl, laws)
            want = laws.evaluate_each(*args, m, dm, ddm)
            got = laws.evaluate_compiled(*args, table, 0)
            for name in ("inputs", "acceleration", "velocity"):
                g, w = getattr(got, name), getattr(want, name)
                assert np.array_equal(np.isnan(g), np.isnan(w))
                close(g, w)


def test_rule_16_compiled_equals_next_mode_at_and_around_both_thresholds(rng):
    for exit_ in (DELTA, 0.05):
        comm = Commutation(delta=DELTA, delta_exit=exit_)
        edges = np.array([DELTA, exit_, 0.0])
        xi = np.concatenate(
            [edges, -edges, np.nextafter(edges, 1), np.nextafter(edges, -1), rng.uniform(-0.1, 0.1, 2000)]
        )
        xi = np.concatenate([xi, -xi])
        for old in (Mode.MARCHING, Mode.ETA4):
            mode = np.full(xi.size, old, dtype=np.int8)
            want = next_mode(mode, xi, comm)
            hosted_modes(mode, xi, comm.delta, comm.delta_exit, 0.0, 1.0, np.zeros(xi.size))
            assert np.array_equal(mode, want)


def core_run(sc, path, monkeypatch, ticks, prepare, seed=0):
    """One core hosting every robot, fed noisy poses (open loop: every path sees the same poses)."""
    monkeypatch.setenv("UNIMARCH_LIVE_LAWS", path)
    core = ControlCore(sc, live_settings(sc), range(sc.controller.n))
    assert core.laws_path == path
    if prepare:
        core.prepare(ticks)
    rng = np.random.default_rng(seed)
    out = []
    for k in range(ticks):
        stamp = T0 + k * core.T_ns
        for j in range(len(core.need)):
            core.receive_pose(j, stamp, *(0.01 * k + 0.1 * j + rng.normal(0, 0.02, 3)), rx=stamp)
        if k % 3 == 0:  # speeds around both thresholds: rule (16) switches often, min_dwell holds some
            core.xi = rng.choice([0.02, 0.04, 0.06, 0.3], size=core.h) * rng.choice([-1.0, 1.0], size=core.h)
        r = core.step(k, stamp, stamp)
        out.append((r.mode, np.c_[r.u, r.w, r.v, r.xi, r.acceleration]))
    return out, core


@pytest.mark.parametrize("law", list(Law))
def test_the_controller_core_gives_the_same_ticks_compiled_as_with_robot_agent_command(law, monkeypatch):
    # min_dwell and hysteresis exercise the compiled rule (16); 300 ticks cross a path-table chunk
    data = load_preset("paper-4.3").to_dict()
    data["controller"] |= {"law": str(law), "delta_exit": 0.05, "min_dwell": 0.1}
    from unimarch.config.scenario import Scenario

    sc = Scenario.from_dict(data)
    assert sc.testbed.min_dwell == 0.1
    want, ref = core_run(sc, "each", monkeypatch, 300, False)
    for prepare in (True, False):
        got, core = core_run(sc, "compiled", monkeypatch, 300, prepare)
        assert np.array_equal(core.eta4_since, ref.eta4_since)
        modes = np.array([m for m, _ in want])
        switches = np.sum(modes[1:] != modes[:-1])
        assert switches > 50, switches
        for (gm, gv), (wm, wv) in zip(got, want, strict=True):
            assert np.array_equal(gm, wm)
            close(gv, wv)


def test_without_the_compiled_step_the_core_runs_the_numpy_laws_and_says_why(monkeypatch):
    monkeypatch.setattr(live_agents, "compiled_step", lambda: (None, "the compiled step is unavailable (test)"))
    monkeypatch.delenv("UNIMARCH_LIVE_LAWS", raising=False)
    sc = load_preset("paper-4.3")
    core = ControlCore(sc, live_settings(sc), [0, 1, 2])
    assert core.laws_path == "stacked" and "unavailable" in core.note
    assert not CompiledAgent(agents_for(sc.controller)[0]).compiled
