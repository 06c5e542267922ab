"""Figures, animation and report.html from the commands: run, reproduce, plot, animate.

The report is opened in headless Chromium (Debian's ``chromium``; ``make browser`` installs it): the page must
load without errors or blocked requests and every image must be displayed (non-zero natural size).
"""

from __future__ import annotations

import html
import json
import re
import shutil
import subprocess
import tempfile
from html.parser import HTMLParser
from pathlib import Path

import pytest
from PIL import Image

from tests.browser import CHROMIUM_FLAGS, chromium
from unimarch.cli.main import main
from unimarch.viz import animation
from unimarch.viz.files import RUN_FIGURES

SHORT = ["--set", "simulation.t_final=2.0"]
RUN_FIGS = list(RUN_FIGURES)
REPRO_FIGS = [
    "fig03_trajectories",
    "fig04_orientation",
    "fig05_inputs",
    "fig08_trajectories",
    "fig09_orientation",
    "fig10_right_wheels",
    "fig11_left_wheels",
    "compare_laws_errors",
]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "r"
    assert main(["run", "--out", str(out), *SHORT, "--animate", "--fps", "4", "--duration", "1.5"]) == 0
    return out


@pytest.fixture(scope="module")
def repro_dir(tmp_path_factory):
    """`unimarch reproduce` on 2-second versions of the presets, with small animations."""
    import unimarch.study.reproduce as rp

    out = tmp_path_factory.mktemp("repro") / "rep"
    real = rp.load_preset
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(rp, "load_preset", lambda name: real(name).with_override("simulation.t_final", 2.0))
        mp.setattr(animation, "DEFAULT_FPS", 3)
        mp.setattr(animation, "DEFAULT_DURATION", 1.0)
        assert main(["reproduce", "--out", str(out)]) == 0
    return out


# ------------------------------------------------------------------------------------ files per command
def test_run_writes_figures_animation_and_report(run_dir):
    for stem in RUN_FIGS:
        assert (run_dir / f"{stem}.png").stat().st_size > 1000
    assert not list(run_dir.glob("*.svg")) and not list(run_dir.glob("*.pdf")), "PNG only unless asked"
    assert Image.open(run_dir / "animation.gif").n_frames == 6
    assert (run_dir / "animation.mp4").stat().st_size > 0
    assert (run_dir / "report.html").stat().st_size > 10000


def test_run_no_plots_still_writes_report(tmp_path):
    out = tmp_path / "np"
    assert main(["run", "--out", str(out), *SHORT, "--no-plots"]) == 0
    assert not list(out.glob("*.png")) and not list(out.glob("*.gif"))
    assert "--no-plots" in (out / "report.html").read_text(encoding="utf-8")


def test_run_rejects_bad_fps_before_simulating(tmp_path, capsys):
    assert main(["run", "--out", str(tmp_path / "x"), *SHORT, "--animate", "--fps", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--fps" in err[0] and not (tmp_path / "x").exists()


def test_reproduce_writes_the_paper_figures(repro_dir):
    for stem in REPRO_FIGS:
        assert (repro_dir / f"{stem}.png").stat().st_size > 1000, stem
        assert not (repro_dir / f"{stem}.svg").exists(), stem
    for stem in ("animation_sec_4_1", "animation_sec_4_3"):
        assert Image.open(repro_dir / f"{stem}.gif").n_frames == 3
    assert (repro_dir / "report.html").exists()
    for sub in ("sec_4_2_eta1", "sec_4_2_eta2", "sec_4_2_eta3", "sec_4_3"):
        assert (repro_dir / sub / "report.html").exists()


def test_plot_redraws_from_result_npz_without_simulating(run_dir, tmp_path, monkeypatch):
    import unimarch.sim.simulate

    copy = tmp_path / "copy"
    shutil.copytree(run_dir, copy)
    for f in copy.glob("*.png"):
        f.unlink()
    (copy / "report.html").unlink()

    def boom(*_a, **_k):
        raise AssertionError("plot must not simulate")

    monkeypatch.setattr(unimarch.sim.simulate, "simulate", boom)
    assert main(["plot", str(copy)]) == 0
    for stem in RUN_FIGS:
        assert (copy / f"{stem}.png").exists()
    assert (copy / "report.html").exists()
    assert not [p for p in copy.iterdir() if p.name.startswith(".")], "temporary files left behind"


def test_plot_and_animate_a_reproduction_dir(repro_dir, tmp_path):
    copy = tmp_path / "rep"
    shutil.copytree(repro_dir, copy)
    (copy / "fig10_right_wheels.png").unlink()
    assert main(["plot", str(copy)]) == 0
    assert (copy / "fig10_right_wheels.png").exists()
    assert main(["animate", str(copy), "--fps", "2", "--duration", "1"]) == 0
    assert Image.open(copy / "animation_sec_4_3.gif").n_frames == 2


def test_animate_run_dir(run_dir, tmp_path):
    copy = tmp_path / "a"
    shutil.copytree(run_dir, copy)
    assert main(["animate", str(copy), "--fps", "5", "--duration", "1"]) == 0
    assert Image.open(copy / "animation.gif").n_frames == 5
    assert "data:image/gif;base64," in (copy / "report.html").read_text(encoding="utf-8")


@pytest.mark.parametrize("command", ["plot", "animate"])
def test_bad_run_dir_is_one_line_exit_2(command, tmp_path, capsys):
    assert main([command, str(tmp_path / "missing")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "does not exist" in err[0]
    (tmp_path / "empty").mkdir()
    assert main([command, str(tmp_path / "empty")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "result.npz" in err[0]


def test_corrupt_result_npz_is_input_error(run_dir, tmp_path, capsys):
    copy = tmp_path / "bad"
    shutil.copytree(run_dir, copy)
    (copy / "result.npz").write_bytes(b"not a zip")
    assert main(["plot", str(copy)]) == 2
    assert "result.npz" in capsys.readouterr().err


def _without_robot_table(file: Path) -> str:
    """The scenario's text without its [robot] table (to put another robot in)."""
    lines, out, skipping = file.read_text(encoding="utf-8").splitlines(keepends=True), [], False
    for line in lines:
        if line.startswith("["):
            skipping = line.startswith("[robot]")
        if not skipping:
            out.append(line)
    return "".join(out)


def test_run_uses_the_scenario_robot_geometry(tmp_path):
    scen = tmp_path / "s.toml"
    text = _without_robot_table(Path(__file__).parents[2] / "src/unimarch/scenarios/paper-4.3.toml")
    scen.write_text(text + "\n[robot]\nwheel_radius = 0.03\naxle_length = 0.08\n", encoding="utf-8")
    out = tmp_path / "geo"
    assert main(["run", str(scen), "--out", str(out), *SHORT, "--formats", "png,svg"]) == 0
    svg = (out / "wheels_right.svg").read_text(encoding="utf-8")
    assert "r = 0.03 m, L = 0.08 m" in svg and "ASSUMED" not in svg
    assert "wheel_radius = 0.03 m" in (out / "report.html").read_text(encoding="utf-8")


# ------------------------------------------------------------------------------------ figure formats
@pytest.fixture(scope="module")
def svg_dir(tmp_path_factory):
    """A run asked for SVG only (``--formats svg``)."""
    out = tmp_path_factory.mktemp("svg") / "s"
    assert main(["run", "--out", str(out), *SHORT, "--formats", "SVG"]) == 0
    return out


def test_formats_flag_writes_those_formats_and_the_scenario_records_them(svg_dir):
    import tomllib

    assert sorted(p.name for p in svg_dir.glob("*.svg")) == sorted(f"{s}.svg" for s in RUN_FIGS)
    assert not list(svg_dir.glob("*.png"))
    saved = tomllib.loads((svg_dir / "scenario.toml").read_text(encoding="utf-8"))
    assert saved["output"] == {"formats": ["svg"]}  # re-running the saved scenario writes the same files
    text = (svg_dir / "report.html").read_text(encoding="utf-8")
    assert text.count("data:image/svg+xml;base64,") == len(RUN_FIGS) and "data:image/png" not in text


def test_output_formats_from_a_scenario_file(tmp_path):
    scen = tmp_path / "s.toml"
    text = (Path(__file__).parents[2] / "src/unimarch/scenarios/paper-4.1.toml").read_text(encoding="utf-8")
    scen.write_text(text + '\n[output]\nformats = ["pdf", "png"]\n', encoding="utf-8")
    out = tmp_path / "o"
    assert main(["run", str(scen), "--out", str(out), *SHORT]) == 0
    for stem in RUN_FIGS:
        assert (out / f"{stem}.pdf").read_bytes()[:5] == b"%PDF-" and (out / f"{stem}.png").exists()
    report = (out / "report.html").read_text(encoding="utf-8")
    assert "data:image/png;base64," in report and "Also as <code>errors.pdf</code>" in report


@pytest.mark.parametrize(
    "value, shown", [('["jpg"]', "['jpg']"), ("[]", "[]"), ('["png", "png"]', "['png', 'png']"), ('"png"', "'png'")]
)
def test_bad_output_formats_are_one_line_exit_2(tmp_path, capsys, value, shown):
    scen = tmp_path / "s.toml"
    text = (Path(__file__).parents[2] / "src/unimarch/scenarios/paper-4.1.toml").read_text(encoding="utf-8")
    scen.write_text(text + f"\n[output]\nformats = {value}\n", encoding="utf-8")
    assert main(["run", str(scen), "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "output.formats" in err[0] and f"got {shown}" in err[0] and "'svg'" in err[0], err
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("command", ["run", "reproduce", "plot"])
def test_bad_formats_flag_is_one_line_exit_2_before_any_work(command, tmp_path, capsys, monkeypatch):
    import unimarch.sim.simulate

    def boom(*_a, **_k):
        raise AssertionError("a bad flag must stop the command before it simulates")

    monkeypatch.setattr(unimarch.sim.simulate, "simulate", boom)
    args = {
        "run": ["run", "--out", str(tmp_path / "x")],
        "reproduce": ["reproduce", "--out", str(tmp_path / "x")],
        "plot": ["plot", str(tmp_path)],
    }[command]
    assert main([*args, "--formats", "png,jpeg"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--formats" in err[0] and "'jpeg'" in err[0] and "png,svg" in err[0], err


def test_plot_redraws_every_format_a_directory_has(run_dir, tmp_path):
    copy = tmp_path / "c"
    shutil.copytree(run_dir, copy)
    assert main(["plot", str(copy), "--formats", "pdf"]) == 0
    assert all((copy / f"{s}.pdf").exists() for s in RUN_FIGS)
    (copy / "errors.pdf").unlink()
    for f in copy.glob("*.png"):
        f.unlink()
    assert main(["plot", str(copy)]) == 0  # the run's own format (png) and the pdf its figures have
    assert all((copy / f"{s}.png").exists() and (copy / f"{s}.pdf").exists() for s in RUN_FIGS)
    for f in copy.glob("*.png"):
        f.unlink()
    assert main(["plot", str(copy), "--formats", "pdf"]) == 0
    assert "Written as PDF only" in (copy / "report.html").read_text(encoding="utf-8")


def test_plot_a_reproduction_dir_in_svg(repro_dir, tmp_path):
    copy = tmp_path / "rep"
    shutil.copytree(repro_dir, copy)
    assert main(["plot", str(copy), "--formats", "svg"]) == 0
    for stem in REPRO_FIGS:
        assert b"<svg" in (copy / f"{stem}.svg").read_bytes()[:2000], stem
    text = (copy / "report.html").read_text(encoding="utf-8")
    assert 'id="fig03_trajectories"><img src="data:image/png;' in text
    assert "Also as <code>fig03_trajectories.svg" in text


# ------------------------------------------------------------------------------------ the report's content
class _Cells(HTMLParser):
    """Collect metrics cells: ``{run: {key: (exact JSON, shown text)}}``."""

    def __init__(self):
        super().__init__()
        self.tables: dict[str, dict] = {}
        self._run = None
        self._cell = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "table" and "metrics" in (a.get("class") or ""):
            self._run = a.get("data-run", "")
            self.tables[self._run] = {}
        elif tag == "td" and "data-key" in a and self._run is not None:
            self._cell = [a["data-key"], a["data-value"], ""]

    def handle_data(self, data):
        if self._cell is not None:
            self._cell[2] += data

    def handle_endtag(self, tag):
        if tag == "td" and self._cell is not None:
            key, exact, text = self._cell
            self.tables[self._run][key] = (json.loads(exact), text)
            self._cell = None
        elif tag == "table":
            self._run = None


def _check_table(cells: dict, metrics: dict):
    from unimarch.viz.html import format_value

    assert list(cells) == list(metrics)
    for key, value in metrics.items():
        exact, shown = cells[key]
        assert exact == value, key
        if isinstance(value, float) and value != 0:
            assert float(shown) == pytest.approx(value, rel=1e-3), key
        elif not isinstance(value, list):
            assert shown == format_value(value), key


def test_run_report_metrics_table_matches_metrics_json(run_dir):
    p = _Cells()
    p.feed((run_dir / "report.html").read_text(encoding="utf-8"))
    metrics = json.loads((run_dir / "metrics.json").read_text(encoding="utf-8"))
    assert list(p.tables) == [""]
    _check_table(p.tables[""], metrics)


def test_reproduction_report_tables_and_paper_values(repro_dir):
    text = (repro_dir / "report.html").read_text(encoding="utf-8")
    p = _Cells()
    p.feed(text)
    assert set(p.tables) == {"sec_4_2_eta1", "sec_4_2_eta2", "sec_4_2_eta3", "sec_4_3"}
    for run, cells in p.tables.items():
        _check_table(cells, json.loads((repro_dir / run / "metrics.json").read_text(encoding="utf-8")))
    rep = json.loads((repro_dir / "reproduction.json").read_text(encoding="utf-8"))
    for law, e in rep["sec_4_2"].items():
        assert f"{e['J_paper']:.4f}" in text and f"{100 * e['relative_deviation']:+.1f} %" in text, law
    for stem in REPRO_FIGS:
        assert f'id="{stem}"' in text, stem


def test_report_is_self_contained(run_dir, repro_dir):
    for file in (run_dir / "report.html", repro_dir / "report.html"):
        text = file.read_text(encoding="utf-8")
        srcs = re.findall(r'\b(?:src|href)="([^"#][^"]*)"', text)
        outside = [s[:40] for s in srcs if not s.startswith("data:")]
        assert srcs and not outside, outside
        assert "<script" not in text.lower()
        assert "Content-Security-Policy" in text


# ------------------------------------------------------------------------------------ in a real browser
_PROBE = """<script>
window.__errors = [];
window.addEventListener('error', function (e) {
  var t = e.target || {};
  var what = 'failed to load ' + (t.tagName || '?') + ' ' + String(t.src || '').slice(0, 40);
  window.__errors.push(e.message || what);
}, true);
document.addEventListener('securitypolicyviolation', function (e) {
  window.__errors.push('CSP blocked ' + e.violatedDirective + ' ' + e.blockedURI);
});
window.addEventListener('load', function () {
  var imgs = Array.prototype.map.call(document.images, function (i) {
    return {alt: i.alt, complete: i.complete, w: i.naturalWidth, h: i.naturalHeight};
  });
  var out = document.createElement('pre');
  out.id = '__probe';
  out.textContent = JSON.stringify({images: imgs, errors: window.__errors, title: document.title});
  document.body.appendChild(out);
});
</script>"""


def _open_in_chromium(report: Path, tmp_path: Path) -> dict:
    """Load a copy of ``report`` with a probe script in <head>; return what the probe saw."""
    text = report.read_text(encoding="utf-8")
    # The report allows no scripts at all; the copy allows inline scripts only, for the probe.
    probed = text.replace("default-src 'none';", "default-src 'none'; script-src 'unsafe-inline';", 1)
    probed = probed.replace("<head>", "<head>" + _PROBE, 1)
    page = tmp_path / f"probe-{report.parent.name}.html"
    page.write_text(probed, encoding="utf-8")
    profile = tempfile.mkdtemp(prefix="chromium-profile-", dir=tmp_path)
    cmd = [chromium(), *CHROMIUM_FLAGS, f"--user-data-dir={profile}", "--dump-dom", page.as_uri()]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)
    m = re.search(r'<pre id="__probe">(.*?)</pre>', proc.stdout, re.S)
    assert m, f"no probe output (exit {proc.returncode}); stderr tail: {proc.stderr[-800:]}"
    return json.loads(html.unescape(m.group(1)))


def _assert_page_ok(seen: dict, min_images: int):
    assert seen["errors"] == []
    assert len(seen["images"]) >= min_images
    bad = [i for i in seen["images"] if not (i["complete"] and i["w"] > 0 and i["h"] > 0)]
    assert not bad, bad


def test_run_report_renders_in_chromium(run_dir, tmp_path):
    seen = _open_in_chromium(run_dir / "report.html", tmp_path)
    _assert_page_ok(seen, len(RUN_FIGS) + 1)  # the figures and the animation
    assert any(i["alt"] == "animation of the robots" for i in seen["images"])


def test_svg_report_renders_in_chromium(svg_dir, tmp_path):
    _assert_page_ok(_open_in_chromium(svg_dir / "report.html", tmp_path), len(RUN_FIGS))


def test_reproduction_report_renders_in_chromium(repro_dir, tmp_path):
    seen = _open_in_chromium(repro_dir / "report.html", tmp_path)
    _assert_page_ok(seen, len(REPRO_FIGS) + 2)
    assert "reproduction" in seen["title"]


def test_probe_detects_a_broken_image(run_dir, tmp_path):
    """The browser check can fail: a truncated image is reported."""
    broken = tmp_path / "b"
    broken.mkdir()
    text = (run_dir / "report.html").read_text(encoding="utf-8")
    text = re.sub(r'src="data:image/png;base64,[^"]{200}', 'src="data:image/png;base64,AAAA', text, count=1)
    (broken / "report.html").write_text(text, encoding="utf-8")
    seen = _open_in_chromium(broken / "report.html", tmp_path)
    assert [i for i in seen["images"] if i["w"] == 0] or seen["errors"]


def test_plot_resolves_a_robot_preset_from_the_saved_scenario(tmp_path):
    scen = tmp_path / "s.toml"
    text = _without_robot_table(Path(__file__).parents[2] / "src/unimarch/scenarios/paper-4.3.toml")
    scen.write_text(text + '\n[robot]\npreset = "e-puck"\n', encoding="utf-8")
    out = tmp_path / "ep"
    assert main(["run", str(scen), "--out", str(out), *SHORT, "--no-plots"]) == 0
    assert main(["plot", str(out), "--formats", "svg"]) == 0
    assert "r = 0.0205 m, L = 0.053 m" in (out / "wheels_left.svg").read_text(encoding="utf-8")
