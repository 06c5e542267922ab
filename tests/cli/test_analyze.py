"""``unimarch analyze`` end to end, and ``run``'s refusal of non-positive gains."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from unimarch.cli.main import cli


def _invoke(*args):
    return CliRunner().invoke(cli, list(args))


def _eig(report):
    return sorted((complex(re, im) for re, im in report["eigenvalues"]), key=lambda z: (z.real, z.imag))


@pytest.mark.parametrize(
    "preset,follower,leader", [("paper-4.1", [1, 5, 5], [1, 5, 3]), ("paper-4.3", [1, 8, 16], [1, 8, 16])]
)
def test_presets_json(preset, follower, leader):
    res = _invoke("analyze", "--preset", preset, "--json", "--no-simulate")
    assert res.exit_code == 0, res.output
    rep = json.loads(res.output)
    expected = sorted(list(np.roots(follower)) * 2 + list(np.roots(leader)), key=lambda z: (z.real, z.imag))
    assert np.allclose(_eig(rep), expected, atol=1e-6)
    assert rep["hurwitz"] is True
    assert rep["spectral_abscissa"] == pytest.approx(max(r.real for r in expected), abs=1e-6)


def test_text_output_names_eigenvalues_and_verdict():
    res = _invoke("analyze", "--preset", "paper-4.3", "--no-simulate")
    assert res.exit_code == 0, res.output
    assert "eigenvalues of M" in res.output and "verdict: Hurwitz" in res.output
    assert "s^2 + 8 s + 16" in res.output


def test_simulated_settling_time_is_reported():
    rep = json.loads(_invoke("analyze", "--preset", "paper-4.3", "--json").output)
    s = rep["settling"]
    assert s["simulation"]["status"] == "ok"
    assert s["simulated"] > 0 and s["predicted_linear"] > 0


def test_negative_gain_accepted_by_analyze_and_reported():
    res = _invoke("analyze", "--set", "controller.c0=-1", "--json", "--no-simulate")
    assert res.exit_code == 0, res.output
    rep = json.loads(res.output)
    assert rep["hurwitz"] is False and rep["run_would_refuse"] is True
    assert len(rep["offending_blocks"]) == 1 and rep["offending_blocks"][0].startswith("R3 (leader)")
    assert "c0 = -1" in rep["offending_blocks"][0]


def test_zero_gain_reported_marginal():
    rep = json.loads(_invoke("analyze", "--law", "eta2", "--set", "controller.k1=0", "--json", "--no-simulate").output)
    assert rep["hurwitz"] is False and rep["spectral_abscissa"] == 0.0
    assert {b["robot"] for b in rep["blocks"] if not b["hurwitz"]} == {"R1", "R2"}


def test_run_refuses_non_positive_gains_unless_opted_in(tmp_path):
    res = _invoke("run", "--set", "controller.k0=0", "--out", str(tmp_path / "a"))
    assert res.exit_code == 2
    assert "controller.k0" in res.output and "allow_unstable" in res.output
    # sampled data: in continuous time the unstable followers slide on |xi| = delta (rule (16) undefined)
    res = _invoke(
        "run",
        "--set",
        "controller.allow_unstable=true",
        "--set",
        "controller.k0=-1",
        "--set",
        "simulation.t_final=0.5",
        "--set",
        "simulation.method=sampled",
        "--out",
        str(tmp_path / "b"),
    )
    assert res.exit_code == 0, res.output


def test_paper_check_lists_the_misprints():
    rep = json.loads(_invoke("analyze", "--paper-check", "--json", "--no-simulate").output)
    pc = rep["paper_check"]
    assert pc["misprinted"] == ["D2", "M1", "M2", "M3"]
    assert pc["velocity_claim"]["corrected_max_error"] < 1e-12


def test_gain_design_feeds_the_analysis():
    rep = json.loads(
        _invoke(
            "analyze", "--settling-time", "2", "--damping", "0.8", "--leader-poles=-3,-4", "--json", "--no-simulate"
        ).output
    )
    assert rep["gains"]["c0"] == pytest.approx(12.0) and rep["gains"]["c1"] == pytest.approx(7.0)
    follower = [b for b in rep["blocks"] if b["role"] == "follower"][0]
    assert follower["zeta"] == pytest.approx(0.8) and follower["settling_time_2pct"] == pytest.approx(2.0)


def test_resized_chain():
    rep = json.loads(_invoke("analyze", "--n", "5", "--json", "--no-simulate").output)
    assert rep["n"] == 5 and len(rep["eigenvalues"]) == 10


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--settling-time", "2"], "--damping"),
        (["--poles=-1+1j,-2"], "complex-conjugate"),
        (["--n", "0"], "--n"),
        (["--set", "controller.k00=1"], "did you mean 'k0'"),
    ],
)
def test_bad_input_exits_2_with_one_line(args, needle):
    res = _invoke("analyze", *args, "--no-simulate")
    assert res.exit_code == 2
    assert needle in res.output and res.output.count("\n") == 1


def _tree_scenario(tmp_path):
    import tomli_w

    from unimarch.config.presets import load_preset

    data = load_preset("paper-4.1").to_dict()
    data["formation"] = {
        "kind": "tree",
        "parents": [4, 4, 0, 3],
        "offsets": [[-0.3, 0.0], [0.0, -0.3], [0.0, 0.0], [0.0, 0.3]],
    }
    data["robots"].insert(2, {"x": -0.2, "y": 0.3, "xi": 0.0, "theta": 0.0})
    file = tmp_path / "tree.toml"
    file.write_bytes(tomli_w.dumps(data).encode())
    return str(file)


def test_tree_scenario(tmp_path):
    file = _tree_scenario(tmp_path)
    rep = json.loads(_invoke("analyze", file, "--law", "eta3", "--json", "--no-simulate").output)
    assert rep["formation"]["kind"] == "tree" and rep["block_triangular"]
    assert rep["order"][-1] == "R3"  # the leader last: descendants first
    expected = sorted(list(np.roots([1, 5, 5])) * 3 + list(np.roots([1, 5, 3])), key=lambda z: (z.real, z.imag))
    assert np.allclose(_eig(rep), expected, atol=1e-6)
    res = _invoke("analyze", file, "--paper-check", "--no-simulate")
    assert res.exit_code == 2 and "chain" in res.output


@pytest.mark.parametrize(
    "setting,needle",
    [
        ("simulation.engine=numba", "simulation.engine = 'numba'"),
        ("simulation.memory_limit=1e-9", "simulation.memory_limit"),
    ],
)
def test_the_simulated_check_runs_with_the_scenarios_engine_and_memory_limit(setting, needle):
    # the simulated settling time is a run of the scenario: it takes every [simulation] setting (the engine and
    # the memory limit were once dropped, so such a scenario silently ran on another engine or limit)
    res = _invoke("analyze", "--preset", "graph-5", "--set", "simulation.t_final=0.5", "--set", setting, "--json")
    assert res.exit_code == 2, res.output
    assert needle in res.output and res.output.count("\n") == 1
