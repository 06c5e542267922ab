"""Formation graphs: several neighbours per follower, trees bit for bit as before, validation, the preset.

Oracles: the tree code as it was before graphs (re-implemented here from eqs. 7-9 with one predecessor,
in the same floating-point operations), the desired point and the laws written out as formulas from the
generalised eq. (5), the fixed point of eta2 on a directed cycle, the decentralised message rounds of the
robots' own agents, and rigid motions of the whole scene.
"""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest

from unimarch.cli.main import main
from unimarch.config.presets import load_preset
from unimarch.config.scenario import Scenario
from unimarch.errors import InputError
from unimarch.model.agent import agents_for
from unimarch.model.controller import GroupController
from unimarch.model.formation import OFFSET_TOLERANCE, Formation
from unimarch.model.laws import Gains
from unimarch.model.paths import Parabola, StraightLine
from unimarch.model.switching import Commutation, Mode, eta4_input, heading_reference
from unimarch.model.unicycle import apply_decoupling, apply_decoupling_inverse, output_position, output_velocity
from unimarch.sim.simulate import simulate

GAINS = Gains(k0=5.0, k1=5.0, c0=3.0, c1=5.0, q0=2.0)
COMM = Commutation(delta=0.017)


def ctrl(law, formation, gains=GAINS, **commutation):
    comm = Commutation(**{"delta": 0.017, **commutation}) if commutation else COMM
    return GroupController(law=law, formation=formation, gains=gains, commutation=comm)


def ring(w: float = 1.0) -> Formation:
    """Leader R4; R1, R2, R3 on a circle behind it, each following the leader (weight 1) and the next one
    round the ring, R1 -> R2 -> R3 -> R1 (weight w): a directed cycle of followers."""
    ang = np.deg2rad([150.0, 210.0, 270.0])
    slots = np.vstack([np.c_[0.3 * np.cos(ang), 0.3 * np.sin(ang)], [0.0, 0.0]])
    edges = [(i, 3, 1.0, slots[i] - slots[3]) for i in range(3)]
    edges += [(i, (i + 1) % 3, w, slots[i] - slots[(i + 1) % 3]) for i in range(3)]
    return Formation(n=4, edges=edges)


def moving_start(formation, path, rng, scale=0.03):
    """Robots near their slots, already moving with the path (|xi| far above delta: no commutation)."""
    m, dm, _ = path.evaluate(0.0)
    z = m + formation.slots() + rng.normal(scale=scale, size=(formation.n, 2))
    v = dm + rng.normal(scale=scale, size=(formation.n, 2))
    return np.column_stack([z, np.hypot(v[:, 0], v[:, 1]), np.arctan2(v[:, 1], v[:, 0])])


# ---------------------------------------------------------------------------------------------- the tree code as it was
class _TreeCode:
    """The tree controller before graphs: one parent, e = z - z_p - c, eta2 level by level."""

    def __init__(self, law, formation, gains=GAINS, commutation=COMM):
        self.law, self.formation, self.gains, self.commutation = law, formation, gains, commutation
        self.n, self.avoidance = formation.n, None
        f = formation
        self.parent = np.array(f.parents)
        self.parent[f.leader] = f.leader
        depth = np.zeros(f.n, dtype=int)
        order, frontier = [], [f.leader]
        while frontier:
            order += frontier
            frontier = [k for p in frontier for k in range(f.n) if f.parents[k] == p]
        for k in order[1:]:
            depth[k] = depth[f.parents[k]] + 1
        self.levels = [np.flatnonzero(depth == d) for d in range(depth.max() + 1)]

    def _one(self, state, mode, m, dm, ddm, idx, z_pred, z_pred_dot, z_pred_ddot):
        g = self.gains
        st = state[..., idx, :]
        z, z_dot = output_position(st), output_velocity(st)
        mm, mdm, mddm = (np.asarray(a, float)[..., None, :] for a in (m, dm, ddm))
        with np.errstate(invalid="ignore"):
            lead = mddm - g.c1 * (z_dot - mdm) - g.c0 * (z - mm)
            e = z - z_pred - self.formation.offsets[idx]
            if self.law == "eta1":
                follow = mddm - g.k1 * (z_dot - z_pred_dot) - g.k0 * e
            elif self.law == "eta2":
                follow = z_pred_ddot - g.k1 * (z_dot - z_pred_dot) - g.k0 * e
            else:
                follow = mddm - g.k1 * (z_dot - mdm) - g.k0 * e
        a = np.where((idx == self.formation.leader)[:, None], lead, follow)
        marching = mode[..., idx] == Mode.MARCHING
        ref = heading_reference(dm, ddm, self.commutation.theta_reading)
        eta4 = eta4_input(st, ref, g.q0, self.commutation)
        with np.errstate(divide="ignore", invalid="ignore"):
            march = apply_decoupling_inverse(st, a)
        return (
            np.where(marching[..., None], march, eta4),
            np.where(marching[..., None], a, apply_decoupling(st, eta4)),
        )

    def control(self, state, mode, m, dm, ddm):
        state, mode = np.asarray(state, float), np.asarray(mode)
        z, zd = output_position(state), output_velocity(state)
        inputs = np.empty(state.shape[:-1] + (2,))
        accel = np.full(state.shape[:-1] + (2,), np.nan)
        with np.errstate(over="ignore", invalid="ignore"):
            levels = self.levels if self.law == "eta2" else [np.arange(self.n)]
            for idx in levels:
                p = self.parent[idx]
                inputs[..., idx, :], accel[..., idx, :] = self._one(
                    state, mode, m, dm, ddm, idx, z[..., p, :], zd[..., p, :], accel[..., p, :]
                )
        return inputs, accel


BRANCHING_TREE = dict(
    parents=(2, 4, 4, 5, -1, 4), offsets=[[-0.2, 0.1], [-0.25, -0.2], [-0.3, 0.3], [0.2, -0.3], [0, 0], [0.1, 0.25]]
)


def _tree_as_graph(weights=(2.5, 1.0, 0.4, 7.0, 1.0)) -> Formation:
    """BRANCHING_TREE given as edges, in a shuffled order and with weights != 1 (one edge per follower)."""
    parents, offsets = BRANCHING_TREE["parents"], np.array(BRANCHING_TREE["offsets"])
    edges = [(k, p, 1.0, offsets[k]) for k, p in enumerate(parents) if p >= 0]
    edges = [(i, j, w, c) for (i, j, _, c), w in zip(edges[::-1], weights, strict=True)]
    return Formation(n=len(parents), edges=edges)


@pytest.mark.parametrize("law", ["eta1", "eta2", "eta3"])
@pytest.mark.parametrize("method", ["continuous", "rk4", "sampled"])
def test_a_tree_given_as_a_graph_runs_bit_for_bit_like_the_tree_code(law, method):
    graph = _tree_as_graph()
    tree = Formation(**BRANCHING_TREE)
    assert graph.is_tree and graph.parents == tree.parents and graph.order == tree.order
    rng = np.random.default_rng(7)
    x0 = np.column_stack([tree.slots() + rng.normal(scale=0.05, size=(6, 2)), np.zeros(6), rng.uniform(-1, 1, 6)])
    kw = dict(method=method, engine="numpy", dt=0.005, control_period=0.02, output_dt=0.02)
    hysteresis = Commutation(delta=0.017, delta_exit=0.03)  # from rest these robots would slide on delta
    new = simulate(ctrl(law, graph, delta_exit=0.03), Parabola(), x0, 3.0, **kw)
    old = simulate(_TreeCode(law, tree, commutation=hysteresis), Parabola(), x0, 3.0, **kw)
    assert new.switches == old.switches and len(new.switches) > 0  # the runs commute: eta4 is exercised
    for name in ("states", "inputs", "modes", "errors", "desired"):
        np.testing.assert_array_equal(getattr(new, name), getattr(old, name), err_msg=name)


def test_tree_errors_are_the_parent_formula_bit_for_bit():
    tree, graph = Formation(**BRANCHING_TREE), _tree_as_graph()
    z = np.random.default_rng(3).normal(size=(9, 6, 2))
    m = np.random.default_rng(4).normal(size=(9, 2))
    old = z - (np.take(z, tree.parent_index(), axis=-2) + tree.offsets)  # eq. (5)-(6) with one parent
    old[..., tree.leader, :] = z[..., tree.leader, :] - m
    np.testing.assert_array_equal(graph.errors(z, m), old)
    np.testing.assert_array_equal(tree.errors(z, m), old)


def test_named_shapes_with_the_default_pattern_are_the_former_trees():
    # line: each follows the next (the chain); wedge: each follows the robot 2 slots ahead on its arm
    assert Formation.shape("line", 4, 0.3).parents == (1, 2, 3, -1)
    wedge = Formation.shape("wedge", 5, 0.3)
    assert wedge.parents == (2, 3, 4, 4, -1)
    s = 0.3 / math.sqrt(2)
    np.testing.assert_array_equal(wedge.offsets, [[-s, -s], [-s, s], [-s, -s], [-s, s], [0, 0]])


# ---------------------------------------------------------------------------------------------- the generalised laws
def _graph_examples():
    return {
        "ring": ring(2.0),
        "braced": Formation.shape("wedge", 6, 0.3, neighbours="two-ahead", weights=(2, 1)),
        "platoon": Formation.shape("line", 5, 0.3, neighbours="both-sides", weights=(1, 0.5)),
        "plf": Formation.shape("column", 4, 0.3, neighbours="ahead+leader", weights=(1, 3)),
        "graph-5": load_preset("graph-5").controller.formation,
    }


@pytest.mark.parametrize("name", ["ring", "braced", "platoon", "plf", "graph-5"])
def test_desired_point_is_the_weighted_average_over_neighbours(name):
    f = _graph_examples()[name]
    rng = np.random.default_rng(5)
    z, m = rng.normal(size=(f.n, 2)), rng.normal(size=2)
    want = np.zeros((f.n, 2))
    for k in range(f.n):  # z*_k = sum_j w_kj (z_j + c_kj) / sum_j w_kj, the formula as stated
        edges = f.neighbours(k)
        want[k] = (
            sum(e.weight * (z[e.neighbour] + e.offset) for e in edges) / sum(e.weight for e in edges) if edges else m
        )
    np.testing.assert_allclose(f.desired_positions(z, m), want, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(f.errors(m + f.slots(), m), 0.0, atol=1e-15)  # the slots are the exact shape


@pytest.mark.parametrize("law", ["eta1", "eta2", "eta3"])
@pytest.mark.parametrize("name", ["ring", "braced", "platoon", "plf"])
def test_marching_accelerations_are_the_generalised_laws(law, name):
    f = _graph_examples()[name]
    c = ctrl(law, f, Gains(k0=2.0, k1=3.0, c0=5.0, c1=7.0, q0=1.0))
    rng = np.random.default_rng(11)
    state = np.column_stack([rng.normal(size=(f.n, 2)), rng.uniform(0.3, 1, f.n), rng.uniform(-3, 3, f.n)])
    m, dm, ddm = rng.normal(size=(3, 2))
    _, a = c.control(state, np.zeros(f.n, np.int8), m, dm, ddm)
    z, zd = output_position(state), output_velocity(state)
    W = f.weight_matrix()
    zstar = f.desired_positions(z, m)
    e, rel = z - zstar, zd - W @ zd
    g = c.gains
    lead = f.leader
    # eta2's z*'' is the weighted average of the neighbours' realised accelerations: a fixed point
    feed = {"eta1": np.broadcast_to(ddm, (f.n, 2)), "eta2": W @ a, "eta3": np.broadcast_to(ddm, (f.n, 2))}[law]
    damp = zd - dm if law == "eta3" else rel
    want = feed - g.k1 * damp - g.k0 * e
    want[lead] = ddm - g.c1 * (zd[lead] - dm) - g.c0 * (z[lead] - m)
    np.testing.assert_allclose(a, want, rtol=1e-12, atol=1e-12)


def test_eta2_on_a_cycle_with_a_robot_in_eta4_uses_its_own_acceleration():
    f = ring(3.0)
    c = ctrl("eta2", f)
    rng = np.random.default_rng(2)
    state = np.column_stack([rng.normal(size=(4, 2)), rng.uniform(0.3, 1, 4), rng.uniform(-3, 3, 4)])
    mode = np.array([Mode.MARCHING, Mode.ETA4, Mode.MARCHING, Mode.MARCHING], np.int8)
    m, dm, ddm = rng.normal(size=(3, 2))
    inputs, a = c.control(state, mode, m, dm, ddm)
    # the robot in eta4 realises A(theta, xi) [u, w] of eq. (15); the others the fixed point of eq. (8)
    np.testing.assert_allclose(a[1], apply_decoupling(state[1], inputs[1]), rtol=1e-12)
    np.testing.assert_allclose(apply_decoupling(state, inputs)[[0, 2, 3]], a[[0, 2, 3]], rtol=1e-11, atol=1e-12)
    z, zd = output_position(state), output_velocity(state)
    W = f.weight_matrix()
    want = W @ a - 5.0 * (zd - W @ zd) - 5.0 * (z - f.desired_positions(z, m))
    np.testing.assert_allclose(a[[0, 2]], want[[0, 2]], rtol=1e-11, atol=1e-12)
    # batched states with different modes per batch row give the rows one by one
    batch = np.stack([state, state + 0.1])
    modes = np.stack([mode, np.zeros(4, np.int8)])
    ib, ab = c.control(batch, modes, m, dm, ddm)
    for r in range(2):
        i1, a1 = c.control(batch[r], modes[r], m, dm, ddm)
        np.testing.assert_allclose(ib[r], i1, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(ab[r], a1, rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("law", ["eta1", "eta2", "eta3"])
@pytest.mark.parametrize("name", ["ring", "braced", "platoon"])
def test_each_robots_agent_with_only_its_neighbours_signals_equals_the_group(law, name):
    """Remark 1 on a graph: every robot runs its own law with each neighbour's signals; on a directed
    cycle under eta2 the robots exchange accelerations in rounds, which converge to the group's."""
    f = _graph_examples()[name]
    c = ctrl(law, f)
    agents = agents_for(c)
    rng = np.random.default_rng(9)
    state = np.column_stack([rng.normal(size=(f.n, 2)), rng.uniform(0.2, 1, f.n), rng.uniform(-3, 3, f.n)])
    mode = rng.integers(0, 2, f.n).astype(np.int8)
    path = dict(
        path_position=rng.normal(size=2), path_velocity=rng.normal(size=2), path_acceleration=rng.normal(size=2)
    )
    group_inputs, group_accel = c.control(state, mode, *path.values())
    z, zd = state[:, :2], output_velocity(state)
    sent = np.zeros((f.n, 2))  # the accelerations broadcast in the last round
    rounds = 200 if law == "eta2" else 1
    for _ in range(rounds):
        new = np.empty_like(sent)
        inputs = np.empty_like(sent)
        for k, agent in enumerate(agents):
            nb = list(agent.neighbours)
            available = {"pred_position": z[nb], "pred_velocity": zd[nb], "pred_acceleration": sent[nb], **path}
            inputs[k], new[k] = agent.command(state[k], int(mode[k]), **{s: available[s] for s in agent.required})
        if np.max(np.abs(new - sent)) < 1e-14:
            break
        sent = new
    np.testing.assert_allclose(inputs, group_inputs, rtol=1e-9, atol=1e-9)
    if law == "eta2":
        np.testing.assert_allclose(sent, group_accel, rtol=1e-9, atol=1e-9)


def test_an_agent_refuses_a_missing_neighbour_signal():
    agent = agents_for(ctrl("eta1", ring()))[0]
    assert agent.neighbours == (3, 1) and "pred_velocity" in agent.required
    with pytest.raises(InputError, match="needs pred_velocity"):
        agent.command(
            [0, 0, 0.5, 0],
            0,
            pred_position=[[0.3, 0], [0.1, 0.2]],
            pred_velocity=[[0.5, 0], [np.nan, 0]],
            path_velocity=[0.1, 0],
            path_acceleration=[0, 0],
        )


# ---------------------------------------------------------------------------------------------- rigid motions
class _Moved:
    """A path moved rigidly: m -> R m + p."""

    kind = "moved"

    def __init__(self, base, angle, shift):
        c, s = math.cos(angle), math.sin(angle)
        self.R, self.p, self.base = np.array([[c, -s], [s, c]]), np.asarray(shift), base

    def evaluate(self, t):
        m, dm, ddm = self.base.evaluate(t)
        return m @ self.R.T + self.p, dm @ self.R.T, ddm @ self.R.T


def _moved_formation(f: Formation, R: np.ndarray) -> Formation:
    return Formation(n=f.n, edges=[(e.follower, e.neighbour, e.weight, np.array(e.offset) @ R.T) for e in f.edges])


@pytest.mark.parametrize("law", ["eta1", "eta2", "eta3"])
@pytest.mark.parametrize("angle, shift", [(2.1, (3.0, -1.0)), (-0.7, (-4.0, 2.5))])
def test_rigid_motion_of_scene_and_offsets_leaves_the_errors_unchanged(law, angle, shift):
    # atan2 reading of (17): atan is not rotation-equivariant; stop before the path's turning point
    f = load_preset("graph-5").controller.formation
    platoon = _graph_examples()["platoon"]
    for form in (f, platoon):
        x0 = np.column_stack(
            [
                form.slots() + np.random.default_rng(1).normal(scale=0.04, size=(form.n, 2)),
                np.zeros(form.n),
                np.zeros(form.n),
            ]
        )
        base = simulate(
            ctrl(law, form, theta_reading="atan2"),
            Parabola(),
            x0,
            2.4,
            method="sampled",
            control_period=0.01,
            output_dt=0.01,
        )
        c, s = math.cos(angle), math.sin(angle)
        R = np.array([[c, -s], [s, c]])
        moved_x0 = x0.copy()
        moved_x0[:, :2] = x0[:, :2] @ R.T + shift
        moved_x0[:, 3] += angle
        moved = simulate(
            ctrl(law, _moved_formation(form, R), theta_reading="atan2"),
            _Moved(Parabola(), angle, shift),
            moved_x0,
            2.4,
            method="sampled",
            control_period=0.01,
            output_dt=0.01,
        )
        assert moved.switches and [ev[1:] for ev in moved.switches] == [ev[1:] for ev in base.switches]
        np.testing.assert_allclose(moved.errors @ R, base.errors, atol=1e-9)


# ---------------------------------------------------------------------------------------------- validation
def _graph_data(edges, **formation):
    data = load_preset("graph-5").to_dict()
    data["formation"] = {"kind": "graph", "edges": edges, **formation}
    return data


def _edge(robot, neighbour, offset=(0.0, 0.0), weight=1.0):
    return {"robot": robot, "neighbour": neighbour, "weight": weight, "offset": list(offset)}


GOOD = [
    _edge(4, 5, (-0.2, 0.2)),
    _edge(3, 5, (-0.2, -0.2)),
    _edge(2, 4, (-0.2, 0.2)),
    _edge(2, 3, (-0.2, 0.6)),
    _edge(1, 3, (-0.2, -0.2)),
    _edge(1, 4, (-0.2, -0.6)),
]


@pytest.mark.parametrize(
    "edges, match",
    [
        (GOOD, None),
        (
            [*GOOD[:2], _edge(2, 1, (0.0, 0.8)), _edge(1, 2, (0.0, -0.8))],
            "R1, R2 cannot reach the leader R5 by following the formation's edges",
        ),
        (GOOD[:4], "formation has 2 robots that follow no one (R1, R5): it needs exactly one leader"),
        ([*GOOD, _edge(5, 4, (0.2, -0.2))], "every robot of the formation follows another one"),
        ([*GOOD[:5], _edge(1, 1)], "formation.edges[6]: R1 follows itself (a self-loop)"),
        ([*GOOD[:5], _edge(1, 4, (-0.2, -0.6), weight=0.0)], "formation.edges[6].weight (R1 -> R4) must be > 0"),
        ([*GOOD[:5], _edge(1, 4, (-0.2, -0.6), weight=-2.0)], "got -2.0"),
        ([*GOOD, _edge(1, 4, (-0.2, -0.6))], "formation.edges[7] repeats the edge R1 -> R4 of formation.edges[6]"),
        (
            [*GOOD[:5], _edge(1, 4, (-0.2, -0.5))],
            "the offsets around the cycle R1 - R3 - R5 - R4 - R1 do not describe one rigid shape: going round it they "
            "add up to [0, -0.1] m instead of 0 (tolerance 1e-06 m)",
        ),
        ([*GOOD[:5], _edge(1, 7)], "formation.edges[6].neighbour must be a robot number 1..5"),
        ([*GOOD[:5], {"robot": 1, "neighbor": 4, "offset": [0, 0]}], "did you mean 'neighbour'"),
        ([*GOOD[:5], {"robot": 1, "neighbour": 4}], "formation.edges[6] needs an offset [x, y]"),
        ([], "formation kind = 'graph' needs [[formation.edges]] tables"),
    ],
)
def test_bad_graphs_are_refused_with_one_line(edges, match, tmp_path, capsys):
    import tomli_w

    file = tmp_path / "g.toml"
    file.write_text(tomli_w.dumps(_graph_data(edges)))
    if match is None:
        args = ["run", str(file), "--out", str(tmp_path / "o"), "--no-plots", "--set", "simulation.t_final=0.5"]
        assert main(args) == 0
        return
    code = main(["run", str(file), "--out", str(tmp_path / "out"), "--no-plots"])
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and err.startswith("error: ") and "Traceback" not in err, err
    assert match in err, err
    assert not (tmp_path / "out").exists()


def test_offsets_that_close_within_the_tolerance_are_accepted():
    for residual, ok in ((0.5 * OFFSET_TOLERANCE, True), (2 * OFFSET_TOLERANCE, False)):
        edges = [*GOOD[:5], _edge(1, 4, (-0.2, -0.6 + residual))]
        if ok:
            f = Scenario.from_dict(_graph_data(edges)).controller.formation
            assert not f.is_tree and len(f.edges) == 6
        else:
            with pytest.raises(InputError, match="do not describe one rigid shape"):
                Scenario.from_dict(_graph_data(edges))


def test_a_two_cycle_with_opposite_offsets_is_one_rigid_shape():
    f = Formation(n=3, edges=[(0, 2, 1, (-0.3, 0)), (0, 1, 1, (0, 0.2)), (1, 0, 1, (0, -0.2))])
    assert f.components == ((2,), (0, 1)) and not f.is_acyclic
    with pytest.raises(InputError, match=r"cycle R2 - R1 - R2 .* \[0, 0.1\] m"):
        Formation(n=3, edges=[(0, 2, 1, (-0.3, 0)), (0, 1, 1, (0, 0.2)), (1, 0, 1, (0, -0.3))])


def test_slots_give_the_offsets_and_the_saved_scenario_is_explicit():
    slots = [[-0.4, -0.4], [-0.4, 0.4], [-0.2, -0.2], [-0.2, 0.2], [0.0, 0.0]]
    edges = [{"robot": e["robot"], "neighbour": e["neighbour"], "weight": e["weight"]} for e in GOOD]
    sc = Scenario.from_dict(_graph_data(edges, slots=slots))
    np.testing.assert_allclose(
        sc.controller.formation.edges.offset,
        Scenario.from_dict(_graph_data(GOOD)).controller.formation.edges.offset,
        atol=1e-15,
    )
    again = Scenario.from_dict(sc.to_dict())  # offsets written out: re-loads as is
    assert "slots" not in sc.to_dict()["formation"] and all("offset" in e for e in sc.to_dict()["formation"]["edges"])
    assert again.controller.formation.structure == sc.controller.formation.structure
    with pytest.raises(InputError, match=r"formation.edges\[1\].offset does not go with formation.slots"):
        Scenario.from_dict(_graph_data(GOOD, slots=slots))


def test_named_patterns_with_two_neighbours():
    braced = Formation.shape("wedge", 5, 0.3, neighbours="two-ahead", weights=(2.0, 1.0))
    assert braced.links() == [(0, 2), (0, 3), (1, 3), (1, 2), (2, 4), (3, 4)]  # the rear rank follows both
    assert braced.is_acyclic and not braced.is_tree
    plf = Formation.shape("line", 4, 0.3, neighbours="ahead+leader")
    assert plf.links() == [(0, 1), (0, 3), (1, 2), (1, 3), (2, 3)]
    platoon = Formation.shape("line", 4, 0.3, neighbours="both-sides")
    assert platoon.components == ((3,), (0, 1, 2))
    for f in (braced, plf, platoon):  # the same slots as the tree of the shape
        np.testing.assert_allclose(f.slots(), Formation.shape(f.kind, f.n, 0.3).slots(), atol=1e-15)
    sc = load_preset("paper-4.1").with_override(
        "formation", {"kind": "wedge", "spacing": 0.3, "neighbours": "both-sides", "weights": [1, 0.5]}
    )
    assert sc.controller.formation.structure[1] == ((0, 2), (1, 2))  # 3 robots: no robot behind another
    with pytest.raises(InputError, match="formation.neighbours must be one of"):
        load_preset("paper-4.1").with_override("formation", {"kind": "line", "spacing": 0.3, "neighbours": "all"})
    with pytest.raises(InputError, match="formation.edges does not go with kind = 'chain'; use kind = 'graph'"):
        load_preset("paper-4.1").with_override("formation.edges", GOOD)


def test_parents_of_a_graph_is_refused_with_the_fix():
    f = ring()
    with pytest.raises(InputError, match="Formation.parents exists for trees only.*R1, R2, R3 follow several"):
        _ = f.parents


# ---------------------------------------------------------------------------------------------- engines, files
def test_the_compiled_engine_refuses_eta2_on_a_cycle_and_auto_runs_the_reference():
    """Graphs without a directed cycle (any law) and eta1/eta3 on any graph run compiled (tests/sim/test_batch.py);
    eta2 around a directed cycle needs the reference's joint solve."""
    pytest.importorskip("numba")
    c = ctrl("eta2", ring())
    p = Parabola(amplitude=0.1, period=10.0)
    x0 = moving_start(c.formation, p, np.random.default_rng(3))
    with pytest.raises(InputError, match="simulation.engine = 'numba' runs formation graphs .*directed cycle.*'auto'"):
        simulate(c, p, x0, 0.2, method="rk4", engine="numba", dt=0.01)
    auto = simulate(c, p, x0, 0.2, method="rk4", engine="auto", dt=0.01)
    ref = simulate(c, p, x0, 0.2, method="rk4", engine="numpy", dt=0.01)
    assert any("numpy reference" in note and "directed cycle" in note for note in auto.notes)
    np.testing.assert_array_equal(auto.states, ref.states)


def test_result_files_keep_the_graph(tmp_path):
    from unimarch.study.output import load_result, save_result_arrays

    sc = load_preset("graph-5").with_override("simulation.t_final", 0.5)
    res = sc.run()
    save_result_arrays(res, tmp_path / "r.npz")
    back = load_result(tmp_path / "r.npz")
    f, g = res.formation, back.formation
    assert g.structure == f.structure and g.kind == f.kind
    np.testing.assert_array_equal(g.edges.weight, f.edges.weight)
    np.testing.assert_array_equal(g.edges.offset, f.edges.offset)
    import pickle

    assert pickle.loads(pickle.dumps(f)).structure == f.structure


def test_networkx_round_trip():
    pytest.importorskip("networkx")
    import networkx as nx

    for f in (*_graph_examples().values(), Formation.chain([[-0.3, 0], [0.1, 0.2]])):
        g = f.to_networkx()
        assert isinstance(g, nx.DiGraph) and sorted(g.nodes) == list(range(1, f.n + 1))
        assert [v for v, d in g.nodes(data=True) if d["leader"]] == [f.leader + 1]
        back = Formation.from_networkx(g)
        assert back.structure == f.structure
        np.testing.assert_array_equal(back.edges.weight, f.edges.weight)
        np.testing.assert_array_equal(back.edges.offset, f.edges.offset)
    # offsets from the nodes' slots, weight 1 by default
    g = nx.DiGraph()
    g.add_node(3, slot=(0, 0))
    g.add_node(1, slot=(-0.3, 0.1))
    g.add_node(2, slot=(-0.3, -0.1))
    g.add_edges_from([(1, 3), (2, 3), (1, 2), (2, 1)])
    f = Formation.from_networkx(g)
    assert f.components == ((2,), (0, 1))
    np.testing.assert_allclose(f.slots(), [[-0.3, 0.1], [-0.3, -0.1], [0, 0]], atol=1e-15)
    with pytest.raises(InputError, match="needs a networkx.DiGraph"):
        Formation.from_networkx(nx.Graph([(1, 2)]))
    with pytest.raises(InputError, match="nodes must be the robot numbers 1..2"):
        Formation.from_networkx(nx.DiGraph([("a", "b")]))


def test_without_networkx_the_methods_name_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "networkx", None)
    with pytest.raises(InputError, match=r"needs networkx, which is not installed: pip install 'unimarch\[graphs\]'"):
        ring().to_networkx()
    with pytest.raises(InputError, match=r"Formation.from_networkx needs networkx"):
        Formation.from_networkx(object())


def test_figure_links_are_the_graph_edges():
    from unimarch.viz.glyphs import formation_links

    res = load_preset("graph-5").with_override("simulation.t_final", 0.2).run()
    assert formation_links(res) == [(0, 2), (0, 3), (1, 3), (1, 2), (2, 4), (3, 4)]


# ---------------------------------------------------------------------------------------------- the preset
def test_graph_5_runs_converges_and_has_followers_with_two_neighbours(tmp_path, capsys):
    sc = load_preset("graph-5")
    f = sc.controller.formation
    assert f.n == 5 and f.leader == 4 and not f.is_tree
    assert [k for k in range(5) if len(f.neighbours(k)) == 2] == [0, 1]
    np.testing.assert_allclose(f.slots(), [[-0.4, -0.4], [-0.4, 0.4], [-0.2, -0.2], [-0.2, 0.2], [0, 0]], atol=1e-15)
    assert main(["run", "--preset", "graph-5", "--out", str(tmp_path / "g5"), "--no-plots", "--json"]) == 0
    import json

    metrics = json.loads((tmp_path / "g5" / "metrics.json").read_text())
    assert metrics["final_formation_error"] < 1e-5
    assert metrics["J_integral"] == pytest.approx(0.1489, abs=2e-3)  # docs/graphs.md
    capsys.readouterr()


def test_eta2_directed_cycle_converges_in_simulation():
    f = ring(2.0)
    path = StraightLine(start=(0.0, 0.0), velocity=(0.6, 0.25))
    x0 = moving_start(f, path, np.random.default_rng(3))
    res = simulate(ctrl("eta2", f), path, x0, 12.0, output_dt=0.05)
    assert not res.switches
    total = np.linalg.norm(res.errors.reshape(res.t.size, -1), axis=1)
    assert total[-1] < 2e-3 * total[0]  # the leader's pole -0.697: e^(-0.697 * 12) = 2e-4
