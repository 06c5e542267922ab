"""Text from a scenario is a label: it never chooses a path, never reaches a page unescaped, and is bounded
(issue 19, item 1 and the text limits of item 7)."""

import json
import os
from pathlib import Path

import pytest
import tomli_w
from click.testing import CliRunner
from hypothesis import given
from hypothesis import strategies as st

from unimarch.cli.main import cli
from unimarch.config.presets import load_preset
from unimarch.config.scenario import TEXT_LIMITS, Scenario, load_scenario
from unimarch.errors import InputError
from unimarch.study.output import RESULTS, default_directory
from unimarch.validate import slug

HOSTILE_NAMES = [
    "",
    "x" * 5000,
    "../../x",
    "/etc/cron.d/x",
    "..",
    ".",
    "-rf",
    ".hidden",
    "a/../../b",
    "C:\\x",
    "Ωμέγα δοκιμή",
    "名前",
    "e\u0301t\u00e9",
    "tab\there",
    "nul\x00byte",
    "esc\x1b[31mred",
    "rtl\u202eexe.txt",
    "\n\n",
    "\ufeffbom",
    "///",
    "a" * 200 + "/" + "b" * 200,
]


def _data(**top):
    data = load_preset("paper-4.1").to_dict()
    data["simulation"]["t_final"] = 0.2
    data.update(top)
    return data


@given(st.text(max_size=400))
def test_the_slug_of_any_text_is_one_visible_entry_inside_results(text):
    s = slug(text)
    assert s and "/" not in s and "\\" not in s and "\x00" not in s
    assert s not in (".", "..") and not s.startswith(("-", "."))
    assert len(s) <= 48 and len(s.encode("utf-8")) <= 120
    target = default_directory(text, "eta1", when=0)
    assert target.parent == RESULTS
    assert (Path("/base") / target).resolve().parent == Path("/base/results")
    assert len(target.name.encode("utf-8")) < 255  # one file-name component on every Linux file system


@pytest.mark.parametrize("name", HOSTILE_NAMES)
def test_every_hostile_name_gives_a_directory_directly_inside_results(name):
    target = default_directory(name, "eta1", when=0)
    assert target.parent == RESULTS and not target.name.startswith(("-", "."))
    assert all(ord(ch) >= 32 for ch in target.name)
    assert "/" not in target.name and ".." not in target.name


def test_the_slug_keeps_a_readable_name_readable():
    assert slug("paper-4.1") == "paper-4.1"
    assert slug("V on a figure-eight (10 robots)") == "V-on-a-figure-eight-10-robots"
    assert slug("Ωμέγα δοκιμή") == "Ωμέγα-δοκιμή"
    assert slug("../../outside") == "outside"
    assert slug("/etc/cron.d/x") == "etc-cron.d-x"
    assert slug("") == slug("///") == slug("..") == "unnamed"


@pytest.mark.parametrize(
    "name, accepted",
    [
        ("", True),
        ("../../x", True),
        ("/etc/cron.d/x", True),
        ("Ωμέγα δοκιμή", True),
        ("x" * 200, True),
        ("x" * 5000, False),
        ("esc\x1b[31mred", False),
        ("two\nlines", False),
        ("nul\x00byte", False),
        ("rtl\u202eexe.txt", False),
        ("tab\there", False),
    ],
)
def test_a_name_is_one_line_of_bounded_text(name, accepted):
    if accepted:
        assert Scenario.from_dict(_data(name=name)).name == name
    else:
        with pytest.raises(InputError, match=r"^scenario: name must be") as err:
            Scenario.from_dict(_data(name=name))
        assert "\n" not in str(err.value) and "\x1b" not in str(err.value)


def test_description_and_source_are_bounded():
    limit = TEXT_LIMITS["description"][0]
    assert Scenario.from_dict(_data(description="line one\n\tline two")).description.startswith("line one")
    with pytest.raises(InputError, match=rf"^scenario: description must be at most {limit} characters; got 50000000"):
        Scenario.from_dict(_data(description="d" * 50_000_000))
    with pytest.raises(InputError, match=r"^scenario: source must be one line"):
        Scenario.from_dict(_data(source="a\nb"))


def test_a_huge_scenario_file_is_refused_before_parsing(tmp_path):
    file = tmp_path / "big.toml"
    file.write_text(tomli_w.dumps(_data()) + "\n# " + "x" * 5_000_000 + "\n")
    with pytest.raises(InputError, match=r"is 5\.0 MB; a scenario is at most 4 MB"):
        load_scenario(file)


def test_a_50000_deep_toml_array_is_a_one_line_error(tmp_path):
    file = tmp_path / "deep.toml"
    file.write_text('name = "deep"\nx = ' + "[" * 50_000 + "]" * 50_000 + "\n")
    with pytest.raises(InputError, match=r"nested too deeply") as err:
        load_scenario(file)
    assert "\n" not in str(err.value)


def test_a_50000_deep_override_is_a_one_line_error():
    from unimarch.config.overrides import parse_override

    with pytest.raises(InputError, match=r"nested too deeply"):
        parse_override("path.waypoints=" + "[" * 50_000 + "]" * 50_000)


HTML_PAYLOAD = '<script>alert(1)</script>"><img src=x onerror=alert(2)>'


@pytest.mark.parametrize("field", ["name", "description", "source"])
def test_scenario_text_never_reaches_the_report_unescaped(tmp_path, monkeypatch, field):
    """`run` without --out from a deep working directory: everything written lies under ./results/, the
    hostile text is a harmless label in the report, and scenario.toml keeps it exactly."""
    work = tmp_path / "a" / "b"
    work.mkdir(parents=True)
    name = "../../outside" if field != "name" else f"../../{HTML_PAYLOAD}"
    file = work / "s.toml"
    file.write_text(tomli_w.dumps(_data(name=name, **({field: HTML_PAYLOAD} if field != "name" else {}))))
    monkeypatch.chdir(work)
    before = {p for p in tmp_path.rglob("*")}
    res = CliRunner().invoke(cli, ["run", str(file), "--no-plots"])
    assert res.exit_code == 0, res.output
    new = {p for p in tmp_path.rglob("*")} - before
    assert new and all(p.is_relative_to(work / "results") for p in new), sorted(map(str, new))
    (run_dir,) = (work / "results").iterdir()
    assert not run_dir.name.startswith((".", "-"))
    page = (run_dir / "report.html").read_text(encoding="utf-8")
    assert "<script>" not in page and "<img src=x" not in page
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in page
    assert json.loads((run_dir / "metrics.json").read_text())["J_integral"] > 0
    import tomllib

    saved = tomllib.loads((run_dir / "scenario.toml").read_text(encoding="utf-8"))
    assert saved["name"] == name and (field == "name" or saved[field] == HTML_PAYLOAD)


def test_a_live_default_directory_is_the_same_slug():
    target = default_directory("live-" + "/etc/cron.d/x", when=0)
    assert target.parent == RESULTS and target.name.startswith("live-etc-cron.d-x-")
    assert os.sep not in target.name


def test_a_note_is_plain_text_in_the_report(tmp_path):
    """The note above a report (a live run's, a scored bag's path) is escaped; backticks show code."""
    from unimarch.sim.metrics import compute_metrics
    from unimarch.study.output import save_run
    from unimarch.viz.report import write_run_report

    scenario = Scenario.from_dict(_data())
    result = scenario.run()
    save_run(tmp_path, scenario.to_dict(), result, compute_metrics(result, scenario.robot))
    page = write_run_report(tmp_path, note="Scored from the bag `/tmp/<script>x</script>/bag` <b>").read_text()
    assert "<script>" not in page and "<b>" not in page
    assert "<code>/tmp/&lt;script&gt;x&lt;/script&gt;/bag</code> &lt;b&gt;" in page


def test_swept_text_values_are_quoted_in_summary_csv(tmp_path):
    import csv

    pytest.importorskip("pyarrow")
    from unimarch.study.sweep import SweepPlan, Vary, run_sweep

    names = ("a,b", 'say "hi"')
    plan = SweepPlan(
        base=_data(),
        varies=(Vary("name", names),),
        runs=1,
        seed=0,
        perturb={"xy": 0.0, "xi": 0.0, "theta": 0.0},
        chunk_size=2,
        method="rk4",
    )
    run_sweep(plan, tmp_path / "s", progress=False, figures=False)
    with (tmp_path / "s" / "summary.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["name"] for r in rows] == list(names)
    assert all(float(r["J_integral_median"]) > 0 for r in rows)


def test_a_finished_sweep_leaves_no_empty_parts_directory(tmp_path):
    pytest.importorskip("pyarrow")
    from unimarch.study.sweep import SweepPlan, Vary, run_sweep

    plan = SweepPlan(
        base=_data(), varies=(Vary("controller.k0", (4.0, 5.0)),), runs=1, seed=0, chunk_size=1, method="rk4"
    )
    first = run_sweep(plan, tmp_path / "s", progress=False, figures=False)
    assert not (tmp_path / "s" / "parts").exists() and (tmp_path / "s" / "runs.parquet").exists()
    again = run_sweep(plan, tmp_path / "s", progress=False, figures=False)  # finished: nothing redone
    assert not (tmp_path / "s" / "parts").exists() and again["grid"] == first["grid"]


@pytest.mark.parametrize(
    "delta_exit, shown", [(None, "delta_exit = delta (one threshold)"), (0.035, "delta_exit = 0.035")]
)
def test_the_report_scenario_summary_names_the_commutation(tmp_path, delta_exit, shown):
    from unimarch.sim.metrics import compute_metrics
    from unimarch.study.output import save_run
    from unimarch.viz.report import write_run_report

    data = _data()
    if delta_exit is not None:
        data["controller"]["delta_exit"] = delta_exit
    scenario = Scenario.from_dict(data)
    result = scenario.run()
    save_run(tmp_path, scenario.to_dict(), result, compute_metrics(result, scenario.robot))
    page = write_run_report(tmp_path).read_text()
    summary = page[page.index("<h2>Scenario</h2>") : page.index("</dl>")]
    assert shown in summary and "theta_reading = atan" in summary


def test_the_report_subtitle_is_what_ran_after_law(tmp_path):
    res = CliRunner().invoke(
        cli, ["run", "--law", "eta3", "--set", "simulation.t_final=0.2", "--no-plots", "--out", str(tmp_path / "r")]
    )
    assert res.exit_code == 0, res.output
    page = (tmp_path / "r" / "report.html").read_text()
    lead = page[page.index('<p class="lead">') :]
    lead = lead[: lead.index("</p>")]
    assert "As run: eta3, continuous, t_f = 0.2 s, 3 robots" in lead and "eta1" not in lead
