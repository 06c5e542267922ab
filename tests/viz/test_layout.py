"""The run figures are placed with fixed margins (no layout engine): nothing may be cut off or collide.

For each run figure of several runs (three robots, a six-robot tree, one robot, the Sec. 4.3 spikes, tiny
inputs with long tick labels, a 4 ms horizon, 8-, 16- and 50-robot formations: tests/data/layout), after
drawing: every visible text lies inside the figure, no axes' decorations (tick labels, axis labels, panel
labels, colour bars) run into another axes, and the figure legends and the title stay clear of every
axes. And the figures stay readable with many robots: a bounded size, a bounded legend, a colour bar
naming the first and the last robot instead of a legend entry per robot.
"""

from __future__ import annotations

import functools
from pathlib import Path

import pytest

from unimarch.config.presets import load_preset
from unimarch.config.scenario import Scenario, load_scenario
from unimarch.model.unicycle import DifferentialDrive
from unimarch.viz.figures import fig_compare_laws
from unimarch.viz.files import RUN_FIGURES, run_figures
from unimarch.viz.layout import place_grid
from unimarch.viz.style import MANY_ROBOTS, pyplot

TOL = 1.0  # pixels


def _tree6() -> Scenario:
    data = load_preset("paper-4.1").to_dict()
    data["formation"] = {
        "kind": "tree",
        "parents": [3, 3, 6, 5, 6, 0],  # paper numbers, 0: the leader
        "offsets": [[-0.3, 0.1], [-0.3, -0.1], [-0.3, 0.1], [-0.3, 0.0], [-0.3, -0.1], [0.0, 0.0]],
    }
    data["robots"] = [{"x": -0.3 * k, "y": 0.05 * (k % 3), "xi": 0.0, "theta": 0.2 * k} for k in range(6)]
    data["simulation"].update(t_final=3.0, method="rk4")
    return Scenario.from_dict(data)


def _line50() -> Scenario:
    data = load_scenario(DATA / "line16.toml").to_dict()
    data["robots"] = [
        {"x": -0.3 * (49 - k) + 0.02 * (k % 2), "y": 0.03 * (k % 3 - 1), "xi": 0.0, "theta": 0.4 * (k % 5 - 2)}
        for k in range(50)
    ]
    data["simulation"]["t_final"] = 3.0
    return Scenario.from_dict(data)


def _single() -> Scenario:
    data = load_preset("paper-4.1").to_dict()
    data["formation"] = {"kind": "chain", "offsets": []}
    data["robots"] = [{"x": 0.05, "y": -0.02, "xi": 0.0, "theta": 1.0}]
    data["simulation"]["t_final"] = 3.0
    return Scenario.from_dict(data)


def _braced_wedge30() -> Scenario:
    """A graph of 30 robots: a V whose followers also take the robot one rank ahead on the other arm."""
    data = load_preset("paper-4.1").to_dict()
    data["formation"] = {"kind": "wedge", "spacing": 0.3, "neighbours": "two-ahead"}
    data["robots"] = [
        {"x": -0.2 * (29 - k), "y": 0.15 * (k % 5 - 2), "xi": 0.0, "theta": 0.3 * (k % 4 - 1)} for k in range(30)
    ]
    data["controller"]["law"] = "eta2"
    data["simulation"].update(t_final=2.0, method="rk4")
    return Scenario.from_dict(data)


DATA = Path(__file__).parents[1] / "data" / "layout"

RUNS = {
    "paper-4.1": lambda: load_preset("paper-4.1").with_override("simulation.t_final", 4.0),
    # found in review: inputs of 1e-4 with long tick labels; a 4 ms horizon; 8 and 16 robots (legends)
    **{
        name: (lambda name=name: load_scenario(DATA / f"{name}.toml"))
        for name in ("steady", "tiny", "wedge8", "line16")
    },
    "paper-4.3": lambda: load_preset("paper-4.3").with_override("simulation.t_final", 4.0),
    "tree-6": _tree6,
    "single": _single,
    "line-50": _line50,
    "graph-5": lambda: load_preset("graph-5").with_override("simulation.t_final", 4.0),
    "graph-30": _braced_wedge30,
}


@functools.cache
def _run(name: str):
    """The run ``RUNS[name]``, simulated once for this module (the figure tests and the link test share it)."""
    return RUNS[name]().run()


@pytest.fixture(scope="module", autouse=True)
def _forget_the_runs():
    yield
    _run.cache_clear()


@pytest.fixture(scope="module", params=list(RUNS))
def result(request):
    return _run(request.param)


@pytest.fixture(scope="module")
def figure(result):
    """``figure(stem, robot)``: that run figure of ``result``, drawn once for this run's tests (the layout and
    the readability tests check the same figure where they ask for the same robot); closed after them."""
    made = {}

    def get(stem, robot=None):
        if (stem, robot) not in made:
            made[stem, robot] = run_figures(result, robot)[stem]()
        return made[stem, robot]

    yield get
    for fig in made.values():
        pyplot().close(fig)


def _inside(bb, box) -> bool:
    return bb.x0 >= box.x0 - TOL and bb.y0 >= box.y0 - TOL and bb.x1 <= box.x1 + TOL and bb.y1 <= box.y1 + TOL


def _overlap(a, b) -> bool:
    return (min(a.x1, b.x1) - max(a.x0, b.x0)) > TOL and (min(a.y1, b.y1) - max(a.y0, b.y0)) > TOL


def check_layout(fig) -> list[str]:
    """Problems of a drawn figure's layout, as readable strings (empty: fine)."""
    r = fig.canvas.get_renderer()
    fig.canvas.draw()
    box = fig.bbox
    problems = []
    axes = [ax for ax in fig.axes if ax.get_visible()]
    others = list(fig.legends) + ([fig._suptitle] if fig._suptitle is not None else [])
    for name, art in [(f"axes {i}", ax) for i, ax in enumerate(axes)] + [(type(o).__name__, o) for o in others]:
        # an Axes' tight bbox holds what is drawn of it: tick labels in view, axis labels, panel labels, texts
        bb = art.get_tightbbox(r) if hasattr(art, "get_tightbbox") else art.get_window_extent(r)
        if not _inside(bb, box):
            problems.append(f"{name} leaves the figure: {bb.bounds} vs {box.bounds}")
    for i, a in enumerate(axes):
        tight = a.get_tightbbox(r)
        for j, b in enumerate(axes):
            if i != j and _overlap(tight, b.get_window_extent(r)):
                problems.append(f"axes {i}'s decorations run into axes {j}")
    for i, a in enumerate(axes):  # axis labels sit at fixed distances: they must clear their tick labels
        for axis, ticks, labels in (
            (a.yaxis, a.get_yticks(), a.get_yticklabels()),
            (a.xaxis, a.get_xticks(), a.get_xticklabels()),
        ):
            label = axis.get_label()
            if not (label.get_visible() and label.get_text()):
                continue
            lo, hi = sorted(axis.get_view_interval())
            lb = label.get_window_extent(r)
            for tick, text in zip(ticks, labels, strict=True):
                if (
                    lo <= tick <= hi
                    and text.get_visible()
                    and text.get_text()
                    and _overlap(lb, text.get_window_extent(r))
                ):
                    problems.append(f"axes {i}: label {label.get_text()!r} overlaps tick label {text.get_text()!r}")
    for art in others:
        bb = art.get_window_extent(r)
        for j, b in enumerate(axes):
            if _overlap(bb, b.get_tightbbox(r)):
                problems.append(f"{type(art).__name__} overlaps axes {j}")
    return problems


@pytest.mark.parametrize("stem", list(RUN_FIGURES))
def test_run_figures_keep_every_text_inside_and_apart(result, figure, stem):
    robot = DifferentialDrive(wheel_radius=0.03, axle_length=0.1) if result.n == 6 else None
    assert check_layout(figure(stem, robot)) == []


def _legend_entries(fig) -> int:
    legends = list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
    return sum(len(lg.get_texts()) for lg in legends)


def _tick_texts(fig) -> set[str]:
    fig.canvas.draw()
    return {t.get_text() for ax in fig.axes for t in ax.get_xticklabels() + ax.get_yticklabels()}


@pytest.mark.parametrize("stem", list(RUN_FIGURES))
def test_run_figures_stay_readable_with_many_robots(result, figure, stem):
    """Size and legend do not grow with the number of robots; above MANY_ROBOTS a colour bar names them."""
    fig = figure(stem, None)
    width, height = fig.get_size_inches()
    assert width <= 10.0 and height <= 12.5, (width, height)
    assert _legend_entries(fig) <= max(MANY_ROBOTS, 4) + 6
    if result.n > MANY_ROBOTS:
        assert {"R1", f"R{result.n}"} <= _tick_texts(fig), "a colour bar names the first and last robot"


def test_the_layout_check_catches_a_cut_label(r=None):
    # the check is not vacuous: a figure whose margins are too small is reported
    plt = pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(4, 3))
    for ax in axes.flat:
        ax.plot([0, 1], [-1000.5, 1000.5])
        ax.set_ylabel("a long y label (unit)")
    place_grid(fig, 2, 2, left=0.05, wspace=0.05)
    problems = check_layout(fig)
    plt.close(fig)
    assert any("leaves the figure" in p for p in problems)
    assert any("run into" in p for p in problems)


def test_the_layout_check_catches_a_label_on_long_tick_labels():
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(4, 3))
    ax.plot([0, 1], [-0.000012345, 0.000012345])
    ax.ticklabel_format(axis="y", style="plain", useOffset=False)  # tick labels like -0.0000100
    ax.set_ylabel("u (m/s²)")
    place_grid(fig, 1, 1, left=1.6)
    ax.yaxis.set_label_coords(-0.04, 0.5)  # a fixed label position too close for these tick labels
    problems = check_layout(fig)
    plt.close(fig)
    assert any("overlaps tick label" in p for p in problems), problems


def test_the_law_comparison_keeps_every_text_inside_and_apart():
    runs = {
        law: load_preset("paper-4.1")
        .with_override("simulation.t_final", 3.0)
        .with_override("controller.law", law)
        .run()
        for law in ("eta1", "eta2", "eta3")
    }
    fig = fig_compare_laws(runs, {"eta1": 0.1627, "eta2": 0.1616, "eta3": 0.1456})
    try:
        assert check_layout(fig) == []
    finally:
        pyplot().close(fig)


@pytest.mark.parametrize("name", ["graph-5", "graph-30"])
def test_the_trajectory_figure_draws_every_link_of_a_graph(name):
    """Each (follower, neighbour) edge at each instant: one link artist per edge with few robots, one
    collection of len(edges) segments per instant with many."""
    res = _run(name)
    edges = res.formation.links()
    assert any(sum(1 for c, _ in edges if c == k) > 1 for k in range(res.n)), "not a graph with several neighbours"
    fig = run_figures(res, None)["trajectories"]()
    try:
        ax = fig.axes[0]
        if res.n > MANY_ROBOTS:
            sizes = [len(c.get_segments()) for c in ax.collections if c.get_gid() == "links"]
            assert sizes and set(sizes) == {len(edges)}
        else:
            gids = [ln.get_gid() for ln in ax.lines if (ln.get_gid() or "").startswith("link-")]
            expected = {f"link-R{c + 1}-R{p + 1}" for c, p in edges}
            assert set(gids) == expected and len(gids) % len(edges) == 0
    finally:
        pyplot().close(fig)


def time_label_problems(fig) -> list[str]:
    """Time labels of a trajectory figure that overlap each other or cover a robot drawn at an instant."""
    from matplotlib.patches import Polygon

    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    ax = fig.axes[0]
    labels = [a for a in ax.texts if a.get_gid() == "time-label"]
    boxes = [a.get_bbox_patch().get_window_extent(r) if a.get_bbox_patch() else a.get_window_extent(r) for a in labels]
    glyphs = [p for p in ax.patches if isinstance(p, Polygon)]
    centres = [p.get_window_extent(r) for p in glyphs]
    problems = []
    for i, (a, bb) in enumerate(zip(labels, boxes, strict=True)):
        for b, other in zip(labels[i + 1 :], boxes[i + 1 :], strict=True):
            if _overlap(bb, other):
                problems.append(f"{a.get_text()!r} overlaps {b.get_text()!r}")
        for g in centres:
            cx, cy = 0.5 * (g.x0 + g.x1), 0.5 * (g.y0 + g.y1)
            if bb.x0 < cx < bb.x1 and bb.y0 < cy < bb.y1:
                problems.append(f"{a.get_text()!r} covers a robot at ({cx:.0f}, {cy:.0f}) px")
    return problems


@pytest.mark.parametrize("name", ["paper-4.1", "paper-4.3", "graph-5", "tree-6"])
def test_time_labels_sit_clear_of_each_other_and_of_the_robots(name):
    """Fig. 3's instants: on paper-4.1's parabola the leader is near the origin at 0, 11.1 and 20 s, where
    the labels once piled up on the robots (issue 19)."""
    from unimarch.viz.figures import fig_trajectories

    fig = fig_trajectories(load_preset(name).run() if name != "tree-6" else _run("tree-6"))
    labels = [a for a in fig.axes[0].texts if a.get_gid() == "time-label"]
    assert len(labels) >= 3
    assert time_label_problems(fig) == []
