"""Regression against the paper's published numbers (Sec. 4.2), with the tolerance and its reason.

Nothing is tuned to these numbers. The first run of the printed set-up gave J_integral 7-13 % below the
printed values (see REPORT.md of `unimarch reproduce`). The paper does not state its solver, step size,
switching implementation or how the error was sampled, and prints initial conditions to two decimals,
so we do not claim agreement tighter than that: the test accepts 15 % and requires the same ranking
eta3 < eta2 < eta1. It guards against changes that move us further from the paper.
"""

import json
import subprocess
import sys

import pytest

from unimarch.study.reproduce import PAPER_J


@pytest.fixture(scope="module")
def reproduction(tmp_path_factory):
    out = tmp_path_factory.mktemp("rep") / "reproduction"
    proc = subprocess.run([sys.executable, "-m", "unimarch", "reproduce", "--out", str(out), "--json"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    on_disk = json.loads((out / "reproduction.json").read_text())
    assert json.loads(proc.stdout) == on_disk
    assert (out / "REPORT.md").exists()
    return on_disk


def test_structure(reproduction):
    assert set(reproduction["sec_4_2"]) == {"eta1", "eta2", "eta3"}
    for law, e in reproduction["sec_4_2"].items():
        assert e["J_paper"] == PAPER_J[law]
        assert e["relative_deviation"] == pytest.approx((e["J_integral"] - e["J_paper"]) / e["J_paper"])
    s43 = reproduction["sec_4_3"]
    assert s43["law"] == "eta2" and len(s43["time_in_eta4"]) == 3
    assert "J" in reproduction["readings"] and "theta_d" in reproduction["readings"]


@pytest.mark.parametrize("law", ["eta1", "eta2", "eta3"])
def test_J_against_paper(reproduction, law):
    e = reproduction["sec_4_2"][law]
    assert abs(e["relative_deviation"]) < 0.15
    # The printed values are ~t_f = 20 times the normalised J: evidence for the bare-integral reading.
    assert e["J_paper"] / e["J_normalized"] == pytest.approx(20.0, rel=0.15)
    assert e["J_normalized"] == pytest.approx(e["J_integral"] / 20.0)


def test_ranking_matches_paper(reproduction):
    j = {law: e["J_integral"] for law, e in reproduction["sec_4_2"].items()}
    assert j["eta3"] < j["eta2"] < j["eta1"]


def test_theorem_1_and_2_outcomes(reproduction):
    # Formation and tracking errors converge; all three laws end in formation (Theorem 1).
    for e in reproduction["sec_4_2"].values():
        assert e["final_formation_error"] < 1e-4
    assert reproduction["sec_4_3"]["final_formation_error"] < 1e-3


def test_the_documented_table_is_what_the_code_prints(reproduction):
    """The table of docs/reproduction.md (the README's former section)."""
    import pathlib
    import re

    page = (pathlib.Path(__file__).parents[1] / "docs" / "reproduction.md").read_text(encoding="utf-8")
    for law, symbol in (("eta1", "η1"), ("eta2", "η2"), ("eta3", "η3")):
        row = re.search(rf"^\| {symbol} \| ([0-9.]+) \| ([0-9.]+) \| ([−+-][0-9.]+) % \|$", page, re.M)
        assert row, f"docs/reproduction.md has no row for {symbol}"
        e = reproduction["sec_4_2"][law]
        assert float(row.group(1)) == round(e["J_integral"], 4)
        assert float(row.group(2)) == e["J_paper"]
        assert float(row.group(3).replace("−", "-")) == round(100 * e["relative_deviation"], 1)
