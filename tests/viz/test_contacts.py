"""Contacts in the figures, the animation and the reports, checked against distances computed here from the
states (pair by pair) and against the values in metrics.json.

paper-4.3 under eta2 drives R1 into R2 (closest 0.0188 m, measured before this code existed; the robots are
7.5 cm across with the assumed YSR-A footprint); paper-4.1 keeps them 0.3 m apart.
"""

from __future__ import annotations

import io
import itertools
import json
import re
from html.parser import HTMLParser

import numpy as np
import pytest

from unimarch.cli.main import main
from unimarch.config.presets import load_preset
from unimarch.model.unicycle import DifferentialDrive
from unimarch.viz import figures
from unimarch.viz.contacts import CONTACT_COLOR, radius_source, robots_in_contact
from unimarch.viz.style import pyplot

SHORT = ["--set", "simulation.t_final=2.0"]  # the contact is at t = 0.96 .. 1.16 s
YSR_RADIUS = 0.0375
CLEAR = DifferentialDrive(wheel_radius=0.025, axle_length=0.07, radius=YSR_RADIUS)


def _pair_distances(z: np.ndarray) -> dict[tuple[int, int], float]:
    """Every pair's distance at one sample, the slow way (the oracle)."""
    return {(i, j): float(np.hypot(*(z[i] - z[j]))) for i, j in itertools.combinations(range(len(z)), 2)}


def _oracle_contacts(states: np.ndarray, radius: float) -> tuple[int, tuple[int, int], int, tuple[int, int]]:
    """First sample with two robots closer than 2 radius (and which), and the sample of the closest approach."""
    first = first_pair = None
    best, best_k, best_pair = np.inf, -1, None
    for k, st in enumerate(states):
        d = _pair_distances(st[:, :2])
        pair = min(d, key=d.get)
        if first is None and d[pair] < 2 * radius:
            first, first_pair = k, pair
        if d[pair] < best:
            best, best_k, best_pair = d[pair], k, pair
    return first, first_pair, best_k, best_pair


@pytest.fixture(scope="module")
def s43():
    # output every 2 ms = control_period / METRIC_SUBSTEPS: the output grid holds every metric point, so the
    # oracle over the output states sees the samples the metrics (and hence the marks) come from
    sc = load_preset("paper-4.3").with_overrides([("simulation.t_final", 2.0), ("simulation.output_dt", 0.002)])
    return sc, sc.run()


@pytest.fixture(scope="module")
def r41():
    return load_preset("paper-4.1").with_override("simulation.t_final", 2.0).run()


# ------------------------------------------------------------------------------------------ where r is from
def test_the_radius_source_names_the_preset_and_the_assumption():
    ysr = radius_source(load_preset("paper-4.3").robot)  # explicit keys equal to the assumed preset
    assert (ysr.radius, ysr.preset, ysr.assumed) == (YSR_RADIUS, "ysr-a-assumed", True)
    assert "ASSUMED" in ysr.describe() and "37.5 mm" in ysr.note
    puck = radius_source({"preset": "e-puck"})  # a saved table naming a preset
    assert (puck.radius, puck.preset, puck.assumed) == (0.035, "e-puck", False)
    own = radius_source({"wheel_radius": 0.03, "axle_length": 0.1, "radius": 0.06})
    assert (own.radius, own.preset, own.assumed) == (0.06, None, False) and "[robot]" in own.describe()
    assert radius_source(None).radius is None and radius_source({"wheel_radius": 0.03}).radius is None
    assert radius_source({"preset": "e-puck", "radius": 0.05}).preset is None  # explicit keys win


@pytest.mark.parametrize("n", [2, 9, 120])
def test_robots_in_contact_match_the_pairwise_oracle(n, rng):
    for _ in range(5):
        z = rng.uniform(0.0, 0.3 * np.sqrt(n), (n, 2))
        radius = rng.uniform(0.02, 0.15)
        expected = np.zeros(n, dtype=bool)
        for (i, j), d in _pair_distances(z).items():
            if d < 2 * radius:
                expected[[i, j]] = True
        np.testing.assert_array_equal(robots_in_contact(z, radius), expected)
    assert not robots_in_contact(np.array([[0.0, 0.0], [0.1, 0.0]]), 0.05).any()  # exactly 2r: not closer


# ------------------------------------------------------------------------------------------ the figure
def _svg(fig) -> str:
    buf = io.StringIO()
    fig.savefig(buf, format="svg")
    pyplot().close(fig)
    return buf.getvalue()


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    pyplot().close(fig)
    return buf.getvalue()


def test_trajectory_figure_marks_the_first_contact_and_the_closest_approach(s43):
    sc, r = s43
    first, first_pair, closest, closest_pair = _oracle_contacts(r.states, YSR_RADIUS)
    assert first_pair == closest_pair == (0, 1)  # R1 and R2
    fig = figures.fig_trajectories(r, robot=sc.robot)
    ax = fig.axes[0]
    rings = {p.get_gid(): p for p in ax.patches if (p.get_gid() or "").startswith("footprint-")}
    assert set(rings) == {"footprint-first-R1", "footprint-first-R2", "footprint-closest-R1", "footprint-closest-R2"}
    for kind, k_at in (("first", first), ("closest", closest)):
        for k in (0, 1):
            ring = rings[f"footprint-{kind}-R{k + 1}"]
            assert ring.get_radius() == YSR_RADIUS
            np.testing.assert_array_equal(ring.center, r.states[k_at, k, :2])
    labels = {t.get_gid(): t.get_text() for t in ax.texts if (t.get_gid() or "").startswith("contact-")}
    assert labels["contact-first-label"] == f"first contact R1–R2\nt = {r.t[first]:.4g} s"
    d = np.hypot(*(r.states[closest, 0, :2] - r.states[closest, 1, :2]))
    assert d == pytest.approx(0.0188, abs=0.0015)
    assert labels["contact-closest-label"] == f"closest approach R1–R2\n{d:.3g} m, t = {r.t[closest]:.4g} s"
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "footprint, radius 0.0375 m, ASSUMED\n(robots touch: closer than 0.075 m)" in legend
    svg = _svg(fig)
    for gid in (
        "contact-first",
        "contact-closest",
        "contact-first-label",
        "footprint-first-R1",
        "footprint-closest-R2",
    ):
        assert f'id="{gid}"' in svg, gid


@pytest.mark.parametrize("case", ["paper-4.1 with the YSR-A radius", "paper-4.3 without a radius"])
def test_a_figure_without_contact_marks_is_unchanged(case, s43, r41):
    r, robot = (r41, CLEAR) if case.startswith("paper-4.1") else (s43[1], None)
    svg = _svg(figures.fig_trajectories(r, robot=robot))
    assert not re.search(r'id="(contact|footprint)-', svg)
    assert _png(figures.fig_trajectories(r, robot=robot)) == _png(figures.fig_trajectories(r))


def test_contact_marks_stay_readable_and_inside_with_many_robots():
    from tests.viz.test_layout import check_layout
    from unimarch.config.scenario import Scenario

    data = load_preset("paper-4.1").to_dict()
    n = 40
    data["formation"] = {"kind": "line", "spacing": 0.3}
    data["robots"] = [
        {"x": -0.3 * (n - 1 - k) + (0.22 if k == 17 else 0.0), "y": 0.0, "xi": 0.0, "theta": 0.0} for k in range(n)
    ]  # R18 starts 8 cm from R19
    data["simulation"].update(t_final=2.0, method="rk4")
    data["robot"] = {"wheel_radius": 0.025, "axle_length": 0.07, "radius": 0.05}
    sc = Scenario.from_dict(data)
    r = sc.run()
    first, pair, _closest, _ = _oracle_contacts(r.states, 0.05)
    assert first == 0 and pair == (17, 18)
    fig = figures.fig_trajectories(r, robot=sc.robot)
    try:
        markers = {ln.get_gid(): ln for ln in fig.axes[0].get_lines() if (ln.get_gid() or "").startswith("contact-")}
        assert set(markers) == {"contact-first", "contact-closest"}
        assert all(m.get_markersize() >= 8 for m in markers.values()), "a marker in points, whatever the scale"
        assert check_layout(fig) == []
        assert fig.get_size_inches()[0] <= 10.0
    finally:
        pyplot().close(fig)


# ------------------------------------------------------------------------------------------ the animation
def test_animation_marks_the_robots_closer_than_two_radii_at_each_frame(s43):
    from matplotlib.colors import to_rgba

    from unimarch.viz.scene import AnimationScene

    sc, r = s43
    scene = AnimationScene(r, None, radius=YSR_RADIUS)
    try:
        checked = {True: 0, False: 0}
        for i in np.linspace(0, r.t.size - 1, 41).astype(int):
            rgb = scene.draw(int(i))
            expected = set()
            for (a, b), d in _pair_distances(r.states[i, :, :2]).items():
                if d < 2 * YSR_RADIUS:
                    expected |= {a, b}
            shown = {k for k, ring in enumerate(scene.footprints) if ring.get_visible()}
            assert shown == expected, r.t[i]
            for k in range(r.n):
                edge = scene.bodies[k].get_edgecolor()
                assert (edge == to_rgba(CONTACT_COLOR)) == (k in expected)
                if k in expected:
                    np.testing.assert_array_equal(scene.footprints[k].center, r.states[i, k, :2])
            names = ", ".join(f"R{k + 1}" for k in sorted(expected)) or "-"
            assert scene.stamp.get_text().endswith(f"touch: {names}")
            red = np.all(np.abs(rgb.astype(int) - [0xC8, 0x10, 0x2E]) < 30, axis=-1)
            if expected:
                assert np.count_nonzero(red) > 30, "the red rings are drawn"
            checked[bool(expected)] += 1
        assert checked[True] >= 3 and checked[False] >= 3, checked
    finally:
        scene.close()


def test_animation_without_a_radius_has_no_contact_marks(s43):
    from unimarch.viz.scene import AnimationScene

    scene = AnimationScene(s43[1], None)
    try:
        scene.draw(int(np.argmin(np.abs(s43[1].t - 1.045))))  # the closest approach
        assert scene.footprints == [] and "touch" not in scene.stamp.get_text()
    finally:
        scene.close()


# ------------------------------------------------------------------------------------------ the reports
class _Proximity(HTMLParser):
    """The cells of the report's proximity tables: ``{(run, key): (exact JSON, shown text, class)}``."""

    def __init__(self):
        super().__init__()
        self.cells, self._in, self._cell = {}, False, None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "table" and "proximity" in (a.get("class") or ""):
            self._in = True
        elif tag == "td" and self._in and "data-key" in a:
            self._cell = [(a.get("data-run", ""), a["data-key"]), a["data-value"], "", a.get("class") or ""]

    def handle_data(self, data):
        if self._cell is not None:
            self._cell[2] += data

    def handle_endtag(self, tag):
        if tag == "td" and self._cell is not None:
            key, exact, text, cls = self._cell
            self.cells[key] = (json.loads(exact), text, cls)
            self._cell = None
        elif tag == "table":
            self._in = False


def _report_cells(directory):
    text = (directory / "report.html").read_text(encoding="utf-8")
    p = _Proximity()
    p.feed(text)
    return text, p.cells


def test_run_report_flags_the_contact_and_gives_the_proximity(tmp_path):
    out = tmp_path / "r43"
    assert main(["run", "--preset", "paper-4.3", "--out", str(out), *SHORT, "--no-plots"]) == 0
    text, cells = _report_cells(out)
    near = json.loads((out / "metrics.json").read_text(encoding="utf-8"))["proximity"]
    assert near["min_distance"] == pytest.approx(0.0188, abs=0.0015)
    assert text.count('class="contact" role="alert" data-contact="yes"') == 1
    assert text.index('class="contact"') < text.index("<h2>Scenario</h2>"), "the flag is at the top"
    assert 'id="proximity"' in text and 'data-contact="yes"' in text
    for key in (
        "min_distance",
        "min_distance_pair",
        "min_distance_t",
        "radius",
        "contact_distance",
        "time_in_contact",
        "first_contact_t",
        "contact",
    ):
        assert cells[("", key)][0] == near[key], key
    assert cells[("", "contact")][1:] == ("TOUCH", "touch")
    assert float(cells[("", "min_distance")][1].split()[0]) == pytest.approx(near["min_distance"], rel=1e-3)
    assert cells[("", "first_contact_t")][1] == f"R1–R2 at t = {near['first_contact_t']:.4g} s"
    assert cells[("", "radius")][1] == "0.0375 m, ASSUMED (robot preset 'ysr-a-assumed')"
    assert f"for {near['time_in_contact']:.4g} s in all" in text


@pytest.mark.parametrize(
    "extra, state, verdict",
    [
        ([], "unknown", "not assessed: no robot radius"),
        (
            [
                "--set",
                "robot.preset=e-puck",
                "--set",
                "simulation.method=sampled",
                "--set",
                "simulation.control_period=0.02",
            ],
            "no",
            "no contact",
        ),
    ],
)
def test_run_report_without_contact_has_no_flag(tmp_path, extra, state, verdict):
    out = tmp_path / "r41"
    assert main(["run", "--preset", "paper-4.1", "--out", str(out), *SHORT, *extra, "--no-plots"]) == 0
    text, cells = _report_cells(out)
    assert 'role="alert"' not in text and f'data-contact="{state}"' in text
    assert cells[("", "contact")][1:] == (verdict, "clear" if state == "no" else "")
    if state == "no":
        assert cells[("", "radius")][1] == "0.035 m (robot preset 'e-puck')"
        assert cells[("", "first_contact_t")][1] == "never"


def test_reproduction_report_puts_the_runs_proximity_side_by_side(tmp_path):
    import unimarch.study.reproduce as rp

    out = tmp_path / "rep"
    real = rp.load_preset
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(rp, "load_preset", lambda name: real(name).with_override("simulation.t_final", 2.0))
        assert main(["reproduce", "--out", str(out), "--no-plots"]) == 0
    text, cells = _report_cells(out)
    heads = re.findall(r"<th>(Sec\. [^<]*)</th>", text[text.index('id="proximity"') :])
    assert heads[:2] == ["Sec. 4.1 (paper-4.1, η₁)", "Sec. 4.3 (paper-4.3, η₂, 20 ms)"]
    for run in ("sec_4_2_eta1", "sec_4_2_eta2", "sec_4_2_eta3", "sec_4_3"):
        near = json.loads((out / run / "metrics.json").read_text(encoding="utf-8"))["proximity"]
        assert cells[(run, "min_distance")][0] == near["min_distance"], run
    assert cells[("sec_4_3", "contact")][1:] == ("TOUCH", "touch")
    assert cells[("sec_4_2_eta1", "contact")][1] == "not assessed: no robot radius"
    assert cells[("sec_4_2_eta1", "min_distance")][0] >= 0.296
    flags = re.findall(r"<strong>&#9888; Robots touch([^<]*)\.</strong>", text)
    assert flags == [" in Sec. 4.3 (paper-4.3, η₂, 20 ms)"]


# ------------------------------------------------------------------------------------------ sweeps
def test_sweep_histogram_of_the_closest_approach_marks_two_radii(tmp_path):
    from unimarch.study.sweep import SweepPlan
    from unimarch.viz.sweep_figures import fig_histogram, write_sweep_figures

    values = np.array([0.01, 0.05, 0.074, 0.0751, 0.2, 0.3, np.nan])
    fig = fig_histogram(values, "closest approach of two robots (m)", contact_distance=0.075)
    ax = fig.axes[0]
    assert [ln.get_gid() for ln in ax.get_lines()] == ["contact-distance"]
    assert ax.get_lines()[0].get_xdata()[0] == 0.075
    assert ax.get_title() == "6 runs; robots touch in 3"
    pyplot().close(fig)
    plan = SweepPlan(base=load_preset("paper-4.3").to_dict())
    data = {"J_integral": np.ones(4), "final_formation_error": np.ones(4)}
    assert "figures/hist_min_distance.png" not in write_sweep_figures(plan, tmp_path, data, [])
    data["min_distance"] = np.array([0.02, 0.1, 0.2, 0.3])
    assert "figures/hist_min_distance.png" in write_sweep_figures(plan, tmp_path, data, [])
    assert (tmp_path / "figures" / "hist_min_distance.png").exists()
