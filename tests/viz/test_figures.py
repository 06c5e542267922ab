"""The figures draw the simulated data themselves: line vertices equal the result's arrays."""

from __future__ import annotations

import numpy as np
import pytest

from unimarch.config.presets import load_preset
from unimarch.errors import InputError
from unimarch.model.switching import Mode, wrap_angle
from unimarch.model.unicycle import DifferentialDrive, wheel_speeds
from unimarch.sim.metrics import error_norms, total_error
from unimarch.viz import figures
from unimarch.viz.files import RUN_FIGURES, FigureWorkers, write_run_figures
from unimarch.viz.glyphs import unicycle_outline
from unimarch.viz.style import DEFAULT_ROBOT, ETA4_COLOR, pyplot


@pytest.fixture(scope="module")
def r41():
    return load_preset("paper-4.1").with_override("simulation.t_final", 3.0).run()


@pytest.fixture(scope="module")
def r43():
    return load_preset("paper-4.3").with_override("simulation.t_final", 3.0).run()


def _lines(fig):
    return {line.get_gid(): line for ax in fig.axes for line in ax.get_lines() if line.get_gid()}


def _close(fig):
    pyplot().close(fig)


@pytest.mark.parametrize("which", ["r41", "r43"])
def test_trajectory_vertices_are_the_result_positions(which, request):
    r = request.getfixturevalue(which)
    fig = figures.fig_trajectories(r)
    lines = _lines(fig)
    np.testing.assert_array_equal(lines["path"].get_xydata(), r.path[:, 0])
    for k in range(r.n):
        np.testing.assert_array_equal(lines[f"trajectory-R{k + 1}"].get_xydata(), r.states[:, k, :2])
    labels = fig.legends[0].get_texts()
    names = [t.get_text() for t in labels]
    assert names[:4] == ["marching path m(t)", "R1", "R2", "R3 (leader)"]
    ax = fig.axes[0]
    assert ax.get_xlabel() == "x (m)" and ax.get_ylabel() == "y (m)"
    _close(fig)


def test_glyph_points_along_theta_with_axle_midpoint_at_z():
    body, wheels = unicycle_outline(1.0, 2.0, np.pi / 3, 0.1)
    nose = body[2] - [1.0, 2.0]
    assert np.allclose(nose / np.linalg.norm(nose), [np.cos(np.pi / 3), np.sin(np.pi / 3)])
    # the wheels sit symmetrically about (x, y): their midpoints average to the axle midpoint
    mids = np.array([w.mean(axis=0) for w in wheels])
    assert np.allclose(mids.mean(axis=0), [1.0, 2.0])


def test_instants_are_distinct_configurations(r41):
    idx = figures.instant_indices(r41.states, 5)
    assert idx[0] == 0 and idx[-1] == r41.t.size - 1 and len(idx) == 5 and np.all(np.diff(idx) > 0)


def test_orientation_lines_are_the_differences_drawn_without_jumps(r43):
    """Sec. 4.3: R1 spins two turns more than the others early on. Each line is theta_i - theta_j up to whole
    turns (the wrapped values agree), never steps by pi or more between samples (no jump from pi to -pi),
    and ends in (-pi, pi] like the wrapped difference."""
    fig = figures.fig_orientation(r43)
    lines = _lines(fig)
    th = r43.states[..., 3]
    jumped = 0
    for i, j in ((0, 1), (0, 2), (1, 2)):
        line = lines[f"dtheta-R{i + 1}-R{j + 1}"]
        x, y = np.asarray(line.get_xdata()), np.asarray(line.get_ydata())
        wrapped = wrap_angle(th[:, i] - th[:, j])
        np.testing.assert_array_equal(x, r43.t)
        np.testing.assert_allclose(wrap_angle(y - wrapped), 0.0, atol=1e-9)
        assert np.all(np.abs(np.diff(y)) < np.pi) and -np.pi < y[-1] <= np.pi
        jumped += int(np.any(np.abs(np.diff(wrapped)) > np.pi))
    assert jumped == 2, "the wrapped R1 differences jump: the case this figure is about"
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert labels[0] == "θ₁ − θ₂ (+2 turns)" and labels[2] == "θ₂ − θ₃"
    assert fig.axes[0].get_ylabel().endswith("(rad)") and fig.axes[0].get_xlabel() == "time t (s)"
    _close(fig)


def test_orientation_lines_without_wraps_are_the_wrapped_differences_exactly(r41):
    fig = figures.fig_orientation(r41)
    th = r41.states[..., 3]
    for (i, j), line in (((0, 1), _lines(fig)["dtheta-R1-R2"]), ((1, 2), _lines(fig)["dtheta-R2-R3"])):
        np.testing.assert_array_equal(line.get_ydata(), wrap_angle(th[:, i] - th[:, j]))
    assert "wrapped to (−π, π]" in fig._suptitle.get_text()
    _close(fig)


def test_unwrapped_difference_counts_whole_turns():
    t = np.linspace(0.0, 1.0, 201)
    a, b = 0.3 + 4 * np.pi * t, np.zeros_like(t)  # a turns twice and ends 0.3 rad ahead
    d = figures.unwrapped_difference(a, b)
    np.testing.assert_allclose(d, 0.3 - 4 * np.pi + 4 * np.pi * t, atol=1e-12)
    assert figures.unwrapped_difference(np.array([3.0, -3.0]), np.zeros(2))[0] < -np.pi  # ends in (-pi, pi]


def _spans(ax):
    """x-extents of the shaded eta4 spans on an axes (axvspan rectangles)."""
    out = []
    for p in ax.patches:
        x0 = p.get_x()
        out.append((x0, x0 + p.get_width()))
    return sorted(out)


def test_inputs_are_the_result_inputs_and_eta4_is_shaded_exactly(r43):
    fig = figures.fig_inputs(r43)
    lines = _lines(fig)
    for k in range(r43.n):
        np.testing.assert_array_equal(lines[f"u-R{k + 1}"].get_ydata(), r43.inputs[:, k, 0])
        np.testing.assert_array_equal(lines[f"w-R{k + 1}"].get_ydata(), r43.inputs[:, k, 1])
        np.testing.assert_array_equal(lines[f"u-R{k + 1}"].get_xdata(), r43.t)
        expected = sorted((a, b) for a, b, m in r43.mode_intervals(k) if m == Mode.ETA4 and b > a)
        ax = lines[f"u-R{k + 1}"].axes
        assert expected, "the Sec. 4.3 start is in eta4"
        np.testing.assert_allclose(_spans(ax), expected, rtol=0, atol=1e-12)
        assert "(m/s²)" in ax.get_ylabel()
        assert "(rad/s)" in lines[f"w-R{k + 1}"].axes.get_ylabel()
    titles = [ax.get_title(loc="right") for ax in fig.axes]
    assert titles[0] == "R3 (leader)"
    _close(fig)


@pytest.mark.parametrize("robot", [None, DifferentialDrive(wheel_radius=0.03, axle_length=0.1)])
@pytest.mark.parametrize("side", ["right", "left"])
def test_wheel_speeds_plotted_for_the_stated_geometry(r41, robot, side):
    fig = figures.fig_wheels(r41, side, robot)
    geo = robot or DEFAULT_ROBOT
    right, left = wheel_speeds(r41.states[..., 2], r41.inputs[..., 1], geo)
    want = right if side == "right" else left
    lines = _lines(fig)
    for k in range(r41.n):
        np.testing.assert_array_equal(lines[f"wheel-{side}-R{k + 1}"].get_ydata(), want[:, k])
    legend_text = " ".join(t.get_text() for t in fig.legends[0].get_texts())
    assert f"r = {geo.wheel_radius:g} m" in legend_text
    assert ("ASSUMED" in legend_text) == (robot is None)
    if robot is None:
        assert "does not give the YSR-A" in legend_text
    _close(fig)


def test_wheel_side_is_checked(r41):
    with pytest.raises(InputError, match="right' or 'left"):
        figures.fig_wheels(r41, "front")


def test_error_lines_linear_and_log(r41):
    fig = figures.fig_errors(r41)
    lines = _lines(fig)
    norms = error_norms(r41)
    for k in range(r41.n):
        np.testing.assert_array_equal(lines[f"error-R{k + 1}"].get_ydata(), norms[:, k])
        logy = np.asarray(lines[f"log-error-R{k + 1}"].get_ydata())
        np.testing.assert_array_equal(logy[norms[:, k] > 0], norms[norms[:, k] > 0, k])
    np.testing.assert_array_equal(lines["error-total"].get_ydata(), total_error(r41))
    assert [ax.get_yscale() for ax in fig.axes] == ["linear", "log"]
    assert "R3 (leader)" in " ".join(t.get_text() for t in fig.axes[0].get_legend().get_texts())
    _close(fig)


def test_compare_laws_draws_each_law(r41):
    r2 = load_preset("paper-4.1").with_override("simulation.t_final", 1.0)
    r2 = r2.with_override("controller.law", "eta2")
    res = {"eta1": r41, "eta2": r2.run()}
    fig = figures.fig_compare_laws(res, {"eta1": 0.1627, "eta2": 0.1616})
    lines = _lines(fig)
    for law, r in res.items():
        np.testing.assert_array_equal(lines[f"total-{law}"].get_ydata(), total_error(r))
    text = " ".join(t.get_text() for t in fig.axes[0].get_legend().get_texts())
    assert "paper 0.1627" in text and "paper 0.1616" in text
    _close(fig)


def test_robot_colours_differ_from_1_to_100_robots_and_keep_the_paper_palette():
    from unimarch.viz.style import MANY_ROBOTS, robot_colors

    for n in (1, 3, MANY_ROBOTS, MANY_ROBOTS + 1, 50, 100):
        colors = robot_colors(n)
        assert len(colors) == n and len(set(colors)) == n, n
        assert ETA4_COLOR not in colors
    assert robot_colors(3) == ["#1f77b4", "#2ca02c", "#d62728"]  # Figs. 3-11 as they were


def _many(n: int, t_final: float = 2.0):
    """``n`` robots in a line (the formation of Sec. 4.1 extended), rk4."""
    data = load_preset("paper-4.1").to_dict()
    data["formation"] = {"kind": "line", "spacing": 0.3}
    data["robots"] = [{"x": -0.3 * (n - 1 - k), "y": 0.02 * (k % 2), "xi": 0.0, "theta": 0.1 * k} for k in range(n)]
    data["simulation"].update(t_final=t_final, method="rk4")
    from unimarch.config.scenario import Scenario

    return Scenario.from_dict(data).run()


def test_trajectories_of_many_robots_draw_the_leader_glyph_and_a_colour_bar():
    from matplotlib.patches import Polygon

    r = _many(12)
    fig = figures.fig_trajectories(r, instants=4)
    ax = fig.axes[0]
    glyphs = [p for p in ax.patches if isinstance(p, Polygon)]
    assert len(glyphs) == 4, "one glyph (the leader's) per instant, the others are dots"
    for k in range(r.n):  # every robot's path is still drawn from its own samples
        np.testing.assert_array_equal(_lines(fig)[f"trajectory-R{k + 1}"].get_xydata(), r.states[:, k, :2])
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "R12 (leader)" in labels and "R3" not in labels and len(labels) <= 9
    assert len(fig.axes) == 2, "the trajectories and a colour bar"
    _close(fig)
    few = figures.fig_trajectories(load_preset("paper-4.1").with_override("simulation.t_final", 1.0).run(), instants=4)
    assert len([p for p in few.axes[0].patches if isinstance(p, Polygon)]) == 3 * 4
    _close(few)


def test_trajectories_draw_the_links_they_are_given(r41):
    """The hook for formation graphs: links are drawn from (child, parent) pairs, the formation's by default."""
    idx = figures.instant_indices(r41.states, 5)
    fig = figures.fig_trajectories(r41)
    gids = [ln.get_gid() for ln in fig.axes[0].get_lines() if (ln.get_gid() or "").startswith("link-")]
    assert sorted(set(gids)) == ["link-R1-R2", "link-R2-R3"] and len(gids) == 2 * len(idx)
    _close(fig)
    fig = figures.fig_trajectories(r41, links=[(0, 2)])
    links = [ln for ln in fig.axes[0].get_lines() if (ln.get_gid() or "").startswith("link-")]
    assert {ln.get_gid() for ln in links} == {"link-R1-R3"} and len(links) == len(idx)
    for ln, i in zip(links, idx, strict=True):
        np.testing.assert_array_equal(ln.get_xydata(), r41.states[i][[0, 2], :2])
    _close(fig)


def test_inputs_and_wheels_of_many_robots_share_panels_and_show_eta4_per_robot():
    r = _many(12, 1.0)
    fig = figures.fig_inputs(r)
    lines = _lines(fig)
    for k in range(r.n):
        np.testing.assert_array_equal(lines[f"w-R{k + 1}"].get_ydata(), r.inputs[:, k, 1])
    strip = fig.axes[2]
    bars = {round(float(np.mean(b.get_paths()[0].vertices[:, 1]))): b for b in strip.collections}
    for k in range(r.n):
        want = [(a, b) for a, b, m in r.mode_intervals(k) if m == Mode.ETA4 and b > a]
        assert (k + 1 in bars) == bool(want), k
    assert fig.get_size_inches()[1] < 10
    _close(fig)
    fig = figures.fig_wheels(r, "left")
    assert len([ax for ax in fig.axes if ax.get_lines()]) == 1 and fig.get_size_inches()[1] < 10
    _close(fig)


def test_histogram_is_logarithmic_when_values_span_decades():
    from unimarch.viz.sweep_figures import fig_histogram

    rng = np.random.default_rng(0)
    wide = np.concatenate([10 ** rng.uniform(-9, -1, 300), [0.0, np.nan]])
    fig = fig_histogram(wide, "final formation error (m)")
    ax = fig.axes[0]
    assert ax.get_xscale() == "log" and "1 at or below 0" in ax.get_title() and "301 runs" in ax.get_title()
    counts = [p.get_height() for p in ax.patches]
    assert sum(counts) == 300 and max(counts) < 100, "runs spread over the bins, not in the first one"
    pyplot().close(fig)
    fig = fig_histogram(rng.uniform(0.1, 0.3, 100), "J")
    assert fig.axes[0].get_xscale() == "linear"
    pyplot().close(fig)


def test_write_run_figures_in_every_asked_format(tmp_path, r41):
    files = write_run_figures(tmp_path, r41, formats=("png", "svg", "pdf"))
    assert list(files) == list(RUN_FIGURES)
    for stem in RUN_FIGURES:
        assert files[stem] == [tmp_path / f"{stem}.{fmt}" for fmt in ("png", "svg", "pdf")]
        png, svg, pdf = files[stem]
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert b"<svg" in svg.read_bytes()[:2000]
        assert pdf.read_bytes()[:5] == b"%PDF-"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")], "temporary files left behind"


def test_write_run_figures_writes_png_only_by_default(tmp_path, r41):
    write_run_figures(tmp_path, r41)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(f"{stem}.png" for stem in RUN_FIGURES)


@pytest.mark.parametrize("how", ["workers", "forked here"])
def test_parallel_drawing_writes_the_same_figures_as_the_serial_path(tmp_path, r41, how):
    """Drawn by forked workers or by processes forked from this one (two processes) or serially in this
    process: the same files, pixel for pixel."""
    from PIL import Image

    serial, parallel = tmp_path / "serial", tmp_path / "parallel"
    serial.mkdir(), parallel.mkdir()
    write_run_figures(serial, r41, formats=("png", "svg"), processes=0)
    if how == "workers":
        with FigureWorkers(processes=2, formats=("png", "svg")) as workers:
            if not workers.parallel:
                pytest.skip("no fork start method here")
            files = write_run_figures(parallel, r41, formats=("png", "svg"), workers=workers)
    else:
        files = write_run_figures(parallel, r41, formats=("png", "svg"), processes=2)
    assert list(files) == list(RUN_FIGURES)
    assert sorted(p.name for p in parallel.iterdir()) == sorted(p.name for p in serial.iterdir())
    for stem in RUN_FIGURES:
        a, b = (np.asarray(Image.open(d / f"{stem}.png").convert("RGB")) for d in (serial, parallel))
        np.testing.assert_array_equal(a, b)
        assert b"<svg" in (parallel / f"{stem}.svg").read_bytes()[:2000]


def test_figures_are_shared_out_in_groups_of_about_equal_cost():
    """Every stem in exactly one group; against the best split (brute force over all assignments) the
    dearest group costs at most 4/3 as much (the bound of longest-first scheduling), and for the run
    figures the two groups differ by less than the cheapest figure."""
    import itertools

    from unimarch.viz.files import RUN_FIGURE_COSTS, balanced_groups

    rng = np.random.default_rng(1)
    for ways in (1, 2, 3):
        for _ in range(20):
            costs = {f"f{i}": float(c) for i, c in enumerate(rng.uniform(0.05, 1.0, rng.integers(1, 8)))}
            groups = balanced_groups(list(costs), costs, ways)
            assert len(groups) == ways and sorted(s for g in groups for s in g) == sorted(costs)
            best = min(
                max(sum(costs[s] for s, w in zip(costs, assign, strict=True) if w == g) for g in range(ways))
                for assign in itertools.product(range(ways), repeat=len(costs))
            )
            assert max(sum(costs[s] for s in g) for g in groups) <= 4 / 3 * best + 1e-12
    loads = [sum(RUN_FIGURE_COSTS[s] for s in g) for g in balanced_groups(list(RUN_FIGURES), RUN_FIGURE_COSTS, 2)]
    assert abs(loads[0] - loads[1]) < min(RUN_FIGURE_COSTS.values())


def test_a_failing_figure_in_a_forked_process_raises_here(tmp_path):
    """A child's failure is not lost: its figures are drawn again in this process, which raises."""
    from unimarch.viz.files import write_figures

    def bad():
        raise RuntimeError("cannot draw this one")

    with pytest.raises(RuntimeError, match="cannot draw this one"):
        write_figures(tmp_path, {"good": lambda: pyplot().figure(), "bad": bad}, processes=2)
    assert (tmp_path / "good.png").exists()


def test_figure_workers_can_be_switched_off(monkeypatch):
    monkeypatch.setenv("UNIMARCH_FIGURE_WORKERS", "0")
    with FigureWorkers() as workers:
        assert not workers.parallel
