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
def reproduction_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("rep") / "reproduction"
    # the paper's full horizons and figures; no animations (8.5 of the command's 13.5 CPU-s; reproduction.json
    # is the same with or without them, and tests/viz/test_report.py's repro_dir makes reproduce's animations)
    proc = subprocess.run(
        [sys.executable, "-m", "unimarch", "reproduce", "--out", str(out), "--json", "--no-animate"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    on_disk = json.loads((out / "reproduction.json").read_text())
    assert json.loads(proc.stdout) == on_disk
    assert (out / "REPORT.md").exists()
    return out


@pytest.fixture(scope="module")
def reproduction(reproduction_dir):
    return json.loads((reproduction_dir / "reproduction.json").read_text())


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

    page = (pathlib.Path(__file__).parents[2] / "docs" / "reproduction.md").read_text(encoding="utf-8")
    for law, symbol in (("eta1", "η1"), ("eta2", "η2"), ("eta3", "η3")):
        row = re.search(rf"^\| {symbol} \| ([0-9.]+) \| ([0-9.]+) \| ([−+-][0-9.]+) % \|$", page, re.M)
        assert row, f"docs/reproduction.md has no row for {symbol}"
        e = reproduction["sec_4_2"][law]
        assert float(row.group(1)) == round(e["J_integral"], 4)
        assert float(row.group(2)) == e["J_paper"]
        assert float(row.group(3).replace("−", "-")) == round(100 * e["relative_deviation"], 1)


def test_control_period_table_converges_to_rk4_and_is_reported(reproduction):
    """Issue 19 item 4: J against the control period beside rk4, in reproduction.json, REPORT.md and a figure."""
    sens = reproduction["sec_4_3"]["control_period"]
    rows = {r["control_period"]: r for r in sens["rows"]}
    assert sorted(rows) == [0.001, 0.002, 0.005, 0.01, 0.02]
    j_rk4 = sens["rk4"]["J_integral"]
    assert reproduction["sec_4_3"]["J_integral"] == rows[0.02]["J_integral"]  # the preset's own run
    # a zero-order hold converges to the continuous loop as T -> 0 (rk4 at 1 ms is its independent estimate)
    assert abs(rows[0.001]["relative_to_rk4"]) < 0.03
    gap = {T: abs(r["relative_to_rk4"]) for T, r in rows.items()}
    assert gap[0.001] < gap[0.002] < gap[0.02]
    for r in rows.values():
        assert r["relative_to_rk4"] == pytest.approx((r["J_integral"] - j_rk4) / j_rk4)
        assert r["peak_rotation_per_period"] > 0
    # the held rotation is |w| T: it halves with the period while the peak |w| stays put (within 10 %)
    peak_w = [rows[T]["peak_rotation_per_period"] / T for T in sorted(rows)]
    assert max(peak_w) / min(peak_w) < 1.1
    assert reproduction["sec_4_3"]["warnings"] and "R1" in reproduction["sec_4_3"]["warnings"][0]


def test_report_md_and_docs_quote_the_measured_control_period_numbers(reproduction_dir, reproduction):
    import pathlib

    root = pathlib.Path(__file__).parents[2]
    sens = reproduction["sec_4_3"]["control_period"]
    report = (reproduction_dir / "REPORT.md").read_text(encoding="utf-8")
    for r in sens["rows"]:
        assert f"| sampled | {r['control_period'] * 1e3:g} ms | {r['J_integral']:.4f} |" in report
    assert f"| rk4 | (dt 1 ms) | {sens['rk4']['J_integral']:.4f} | reference |" in report
    assert f"against rk4's {sens['rk4']['J_integral']:.4f}" in report  # where J was printed bare
    assert (reproduction_dir / "sec43_control_period.png").stat().st_size > 10_000
    analysis = (root / "docs" / "analysis.md").read_text(encoding="utf-8")
    assert "hardly changes" not in analysis
    for r in sens["rows"]:
        assert f"{r['J_integral']:.4f}" in analysis
    assert f"{sens['rk4']['J_integral']:.4f}" in analysis


def test_the_reproduction_page_renders_each_set_up_from_its_saved_scenario(reproduction_dir, tmp_path):
    """The page's Sec. 4.1 and 4.3 set-ups come from the runs' scenario.toml, not retyped prose: an edited
    saved scenario changes the page (a copy of the directory, re-rendered)."""
    import shutil

    from unimarch.viz.reproduction_report import write_reproduction_report

    page = (reproduction_dir / "report.html").read_text()
    assert "3 robots in a chain with offsets c<sub>21</sub> = (-0.3, 0), c<sub>32</sub> = (-0.3, 0) m" in page
    assert "[0.1 sin(wt), 0.1 sin&sup2;(wt)], w = 2&pi;/10" in page
    assert "T<sub>s</sub> = 20 ms and zero-order hold" in page and "k0 = 16, k1 = 8, c0 = 16, c1 = 8" in page
    copy = tmp_path / "rep"
    shutil.copytree(reproduction_dir, copy)
    saved = copy / "sec_4_3" / "scenario.toml"
    saved.write_text(saved.read_text().replace("k0 = 16.0", "k0 = 12.5"))
    assert "k0 = 12.5, k1 = 8" in write_reproduction_report(copy).read_text()
