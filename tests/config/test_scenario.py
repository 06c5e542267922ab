"""Scenario validation: every bad input gives one clear line naming the field, the value and the fix."""

import copy
import tomllib

import numpy as np
import pytest
import tomli_w

from unimarch.config.presets import list_presets, load_preset
from unimarch.config.scenario import Scenario, apply_override, load_scenario
from unimarch.errors import ScenarioError
from unimarch.model.formation import Formation


@pytest.fixture
def base():
    return load_preset("paper-4.1").to_dict()


def _bad(data, match):
    with pytest.raises(ScenarioError, match=match) as info:
        Scenario.from_dict(data)
    assert "\n" not in str(info.value)
    return str(info.value)


def test_presets_listed_and_loadable():
    presets = list_presets()
    assert {"paper-4.1", "paper-4.3"} <= set(presets)
    for name in presets:
        scenario = load_preset(name)
        assert scenario.name == name


def test_paper_presets_hold_printed_setup():
    s41 = load_preset("paper-4.1")
    g = s41.controller.gains
    assert (g.k0, g.k1, g.c0, g.c1, g.q0, s41.controller.commutation.delta) == (5, 5, 3, 5, 2, 0.017)
    np.testing.assert_array_equal(s41.initial_state[:, :2], [[-0.63, 0.02], [-0.28, -0.04], [0.03, 0.03]])
    np.testing.assert_array_equal(s41.controller.formation.offsets[:2], [[-0.3, 0], [-0.3, 0]])
    s43 = load_preset("paper-4.3")
    g = s43.controller.gains
    assert (g.k0, g.k1, g.c0, g.c1, g.q0) == (16, 8, 16, 8, 2) and s43.controller.commutation.delta == 0.03
    assert str(s43.controller.law) == "eta2" and s43.simulation.method == "sampled"
    assert s43.simulation.control_period == 0.02
    # c21 = [-0.2, 0.2] (R1 w.r.t. R2), c32 = [0.2, 0.2] (R2 w.r.t. the leader R3)
    np.testing.assert_array_equal(s43.controller.formation.offsets[:2], [[-0.2, 0.2], [0.2, 0.2]])
    np.testing.assert_array_equal(s43.initial_state[:, 3], [0.34, 0.42, 0.76])


def test_resolved_scenario_round_trips(base, tmp_path):
    file = tmp_path / "s.toml"
    file.write_text(tomli_w.dumps(base))
    again = load_scenario(file)
    assert again.to_dict() == base
    assert "delta_exit" not in tomllib.loads(file.read_text())["controller"]  # not given: it follows delta
    lower = again.with_override("controller.delta", 0.01).controller.commutation
    assert lower.delta_exit == lower.delta == 0.01  # no hysteresis sneaks in


@pytest.mark.parametrize(
    "mutate,match",
    [
        (lambda d: d["controller"].update(k00=1.0), r"unknown key 'controller.k00'; did you mean 'k0'\?"),
        (lambda d: d.update(simulaton={}), r"unknown key 'simulaton'; did you mean 'simulation'\?"),
        (lambda d: d["robots"][0].update(thetta=0.0), r"did you mean 'theta'"),
        (lambda d: d["controller"].update(k0="five"), r"controller.k0 must be a number; got 'five'"),
        (lambda d: d["controller"].update(k0=True), r"controller.k0 must be a number; got True"),
        (
            lambda d: d["controller"].update(k0=-1.0),
            r"controller.k0 must be > 0 \(Theorem 1 needs positive gains\); "
            r"got -1.0; set controller.allow_unstable",
        ),
        (lambda d: d["controller"].update(c1=0.0), r"controller.c1 must be > 0"),
        (lambda d: d["controller"].update(q0=-2.0), r"controller.q0 must be > 0 \(Theorem 2 needs q0 > 0\)"),
        (lambda d: d["controller"].update(delta=0.0), r"controller.delta must be > 0"),
        (lambda d: d["controller"].update(delta=float("nan")), r"controller.delta must be a finite number; got nan"),
        (
            lambda d: d["controller"].update(law="eta5"),
            r"controller.law must be one of 'eta1', 'eta2', 'eta3', 'frontpoint', 'tracking'; got 'eta5'",
        ),
        (lambda d: d["controller"].update(theta_reading="atan3"), r"got 'atan3' \(did you mean 'atan2?'\?\)"),
        (lambda d: d["simulation"].update(t_final=0.0), r"simulation.t_final must be > 0; got 0.0"),
        (lambda d: d["simulation"].update(t_final=-5), r"simulation.t_final must be > 0"),
        (lambda d: d["simulation"].update(method="euler"), r"simulation.method must be one of"),
        (
            lambda d: d["robots"].append({"x": 0.0, "y": 0.0}),
            r"formation.offsets has 2 entries .* 4 \[\[robots\]\] tables",
        ),
        (lambda d: d["robots"].pop(), r"so the chain has 3 robots, but there are 2"),
        (lambda d: d["robots"][1].update(x=float("inf")), r"robots\[2\]\.x must be a finite number; got inf"),
        (lambda d: d["path"].update(kind="spiral"), r"path.kind must be one of"),
        (lambda d: d.pop("path"), r"needs a \[path\] table"),
        (lambda d: d["controller"].pop("k1"), r"controller.k1 is required"),
        (lambda d: d["formation"].update(offsets=[[0, 0], [1]]), r"formation.offsets must be a list of"),
        (lambda d: d["controller"].update(delta_exit=0.001), r"delta_exit must be >= controller.delta"),
    ],
)
def test_bad_inputs_give_one_line(base, mutate, match):
    data = copy.deepcopy(base)
    mutate(data)
    _bad(data, match)


def test_unstable_gains_need_explicit_opt_in(base):
    data = apply_override(base, "controller.k0", -1.0)
    _bad(data, "allow_unstable")
    data["controller"]["allow_unstable"] = True
    assert Scenario.from_dict(data).controller.gains.k0 == -1.0


def test_named_shapes_and_trees(base):
    data = copy.deepcopy(base)
    data["formation"] = {"kind": "line", "spacing": 0.3}
    line = Scenario.from_dict(data).controller.formation
    np.testing.assert_allclose(line.offsets[:2], [[-0.3, 0.0], [-0.3, 0.0]])  # the paper's Sec. 4.1 offsets
    data["formation"] = {"kind": "wedge", "spacing": 0.2}
    wedge = Scenario.from_dict(data).controller.formation
    slots = wedge.slots()
    np.testing.assert_allclose(np.linalg.norm(slots[:2], axis=1), 0.2)  # both followers 0.2 from the leader
    assert slots[0, 1] == pytest.approx(-slots[1, 1])  # one on each arm
    data["formation"] = {"kind": "tree", "parents": [3, 3, 0], "offsets": [[-0.3, 0.1], [-0.3, -0.1], [0, 0]]}
    tree = Scenario.from_dict(data).controller.formation
    assert tree.parents == (2, 2, -1) and not tree.is_chain
    data["formation"] = {"kind": "tree", "parents": [2, 1, 0], "offsets": [[0, 0]] * 3}
    _bad(data, "no cycles")
    data["formation"] = {"kind": "tree", "parents": [0, 0, 1], "offsets": [[0, 0]] * 3}
    _bad(data, "exactly one leader")


def test_shape_slots_are_consistent():
    for name in ("line", "column", "wedge", "triangle"):
        f = Formation.shape(name, 5, 0.25)
        slots = f.slots()
        assert np.allclose(slots[f.leader], 0.0)
        gaps = [np.linalg.norm(slots[k] - slots[f.parents[k]]) for k in range(4)]
        assert min(gaps) > 0


def test_unreadable_and_invalid_files(tmp_path):
    with pytest.raises(ScenarioError, match="cannot read scenario file"):
        load_scenario(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[controller\nk0 = 1")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(bad)
    with pytest.raises(ScenarioError, match="did you mean 'paper-4.1'"):
        load_preset("paper-41")


def test_override_unknown_key(base):
    with pytest.raises(Exception, match="did you mean 'controller.k0'"):
        apply_override(base, "controler.k0", 1.0)
