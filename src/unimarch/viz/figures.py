"""Figures of a run (paper Figs. 3-5 and 8-11, plus the formation errors and the laws compared).

Every ``fig_*`` function takes a :class:`~unimarch.sim.result.SimulationResult`, returns the
:class:`matplotlib.figure.Figure` and plots the result's own arrays unchanged (no resampling), so what is
drawn is what was simulated. matplotlib (Agg backend) is imported inside the functions only.

Robots are named the way the rest of the package names them for people: ``R1 .. Rn`` (array index ``k``
is ``R_(k+1)``), the leader marked "(leader)". Units: metres, seconds, radians; ``u`` in m/s^2, ``w`` in
rad/s, wheel speeds in rad/s. Wheel speeds use :data:`~unimarch.viz.style.DEFAULT_ROBOT` (an assumption,
stated on the figure) unless a geometry is given.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np

from ..model.formation import paper_number
from ..model.switching import Mode, wrap_angle
from ..model.unicycle import DifferentialDrive, wheel_speeds
from ..sim.metrics import error_norms, total_error, wheel_speed_peaks
from ..sim.result import SimulationResult
from .contacts import CONTACT_COLOR, ContactMark, contact_marks, radius_source
from .glyphs import draw_glyph, formation_links, glyph_size
from .layout import (
    colorbar_right,
    eta4_legend,
    finish_layout,
    legend_right,
    panel_label,
    place_grid,
    suptitle,
    time_axis,
)
from .style import DEFAULT_ROBOT, ETA4_COLOR, many_robots, robot_colors, robot_label, set_log_scale, sub, subplots

__all__ = [
    "PAIRWISE_ORIENTATION_MAX",
    "PANELS_PER_ROBOT_MAX",
    "fig_compare_laws",
    "fig_errors",
    "fig_inputs",
    "fig_orientation",
    "fig_trajectories",
    "fig_wheels",
    "instant_indices",
    "run_figure_frames",
    "unwrapped_difference",
]

#: Above this many robots the orientation figure shows each follower against the leader (n - 1 curves)
#: rather than every pair (n (n - 1) / 2 curves: 28 for 8 robots).
PAIRWISE_ORIENTATION_MAX = 4
#: Up to this many robots the input and wheel figures have a panel per robot (the paper's Figs. 5, 10, 11);
#: with more, one panel per quantity holds every robot's curve (a panel each would be metres tall).
PANELS_PER_ROBOT_MAX = 6


def _title(result: SimulationResult, what: str) -> str:
    return f"{what} ({result.law}, {result.method}, 0–{result.t_final:g} s)"


def instant_indices(states: np.ndarray, count: int) -> np.ndarray:
    """``count`` sample indices whose formations look different: the first and the last sample, then
    farthest-point sampling in configuration space (on a periodic path, evenly spaced times would draw the
    robots on top of each other)."""
    conf = states[..., :2].reshape(states.shape[0], -1)
    chosen = [0]
    dist = np.linalg.norm(conf - conf[0], axis=1)
    for step in range(min(count, conf.shape[0]) - 1):
        nxt = conf.shape[0] - 1 if step == 0 else int(np.argmax(dist))
        if dist[nxt] <= 0:
            break
        chosen.append(nxt)
        dist = np.minimum(dist, np.linalg.norm(conf - conf[nxt], axis=1))
    return np.array(sorted(chosen))


# Candidate label offsets (points): nearest first, in rings around the leader (a label further out gets a
# leader line).
_LABEL_OFFSETS = tuple(
    (int(round(r * np.cos(a))), int(round(r * np.sin(a))))
    for r in (15, 26, 40, 56, 74)
    for a in np.deg2rad((90, 270, 30, 150, 330, 210, 0, 180, 60, 120, 300, 240))
)
_LABEL_HALF = np.array([34.0, 9.0])  # half width and height of a "t = 11.1 s" label at 7.5 pt, in points
_LEADER_LINE = 22.0  # offsets farther than this (points) get a thin line to the leader


def _free_offset(
    anchor_pts: np.ndarray, placed: list[np.ndarray], obstacles: np.ndarray | None = None, radius: float = 0.0
) -> tuple[int, int]:
    """The nearest label offset (points) whose label box overlaps neither a label already placed nor a
    disc of ``radius`` points about any of ``obstacles`` (the robots drawn, in points); records it."""
    for off in _LABEL_OFFSETS:
        centre = anchor_pts + off
        clear_of_labels = all(np.any(np.abs(centre - c) > 2 * _LABEL_HALF) for c in placed)
        if clear_of_labels and (
            obstacles is None or np.all(np.hypot(*np.maximum(np.abs(obstacles - centre) - _LABEL_HALF, 0.0).T) > radius)
        ):
            placed.append(centre)
            return off
    placed.append(anchor_pts + _LABEL_OFFSETS[0])
    return _LABEL_OFFSETS[0]


def fig_trajectories(
    result: SimulationResult,
    *,
    instants: int = 5,
    links: Sequence[tuple[int, int]] | None = None,
    robot: DifferentialDrive | None = None,
    title: str | None = None,
):
    """Figs. 3/8: path m(t), robot trajectories, oriented glyphs and formation links at ``instants`` times.

    ``links``: the ``(child, parent)`` pairs of array indices drawn between robots at those instants;
    default the formation's own (:func:`~unimarch.viz.glyphs.formation_links`). With more than
    :data:`~unimarch.viz.style.MANY_ROBOTS` robots the colours follow a colormap with a colour bar, only
    the leader is drawn as a glyph (the others as dots) and the legend has no entry per robot.

    ``robot``: the robots' geometry; when it has a ``radius`` and two robots come closer than
    ``2 radius`` (they touch), the first contact and the closest approach are marked
    (:func:`~unimarch.viz.contacts.contact_marks`): the two robots' footprints (circles of the radius)
    at the output sample nearest to that time and a labelled marker between them. Without a contact
    nothing is added (the figure is the same as without ``robot``).

    Artists carry ids: the path line has gid ``"path"``, robot k's trajectory gid ``"trajectory-R<k+1>"``,
    a link ``"link-R<child>-R<parent>"`` (with many robots one collection per instant, gid ``"links"``);
    contact marks ``"contact-<kind>"`` (the marker), ``"contact-<kind>-label"`` and
    ``"footprint-<kind>-R<k+1>"``, kind ``first`` or ``closest``.
    """
    pts = np.concatenate([result.states[..., :2].reshape(-1, 2), result.path[:, 0]])
    dx, dy = np.maximum(np.ptp(pts, axis=0), 1e-9)
    fig, ax = subplots(figsize=(10.0, float(np.clip(6.4 * dy / dx + 1.2, 3.6, 7.5))))
    colors = robot_colors(result.n)
    many = many_robots(result.n)
    _draw_paths(ax, result, colors, many)
    pts_per_m = 72.0 * 0.7 * fig.get_figwidth() / max(dx, dy / 0.6)  # rough scale of the equal-aspect axes
    links = formation_links(result) if links is None else [(int(c), int(p)) for c, p in links]
    _draw_instants(ax, result, colors, instant_indices(result.states, instants), pts_per_m, links, many)
    radius = None if robot is None else robot.radius
    marks = contact_marks(result, radius)
    if marks:
        _draw_contacts(ax, result, colors, marks, radius, 0.5 * (pts.min(axis=0) + pts.max(axis=0)))
    place_grid(fig, 1, 1)
    handles, labels = _trajectory_legend(ax, many)
    if marks:
        handles, labels = _contact_legend(handles, labels, robot)
    legend_right(fig, handles, labels)
    if many:
        colorbar_right(fig, colors, "robot (colour of its path and dots)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    suptitle(fig, title or _title(result, "Trajectories in the plane"))
    finish_layout(fig)
    return fig


def _draw_paths(ax, result: SimulationResult, colors: list, many: bool) -> None:
    """The marching path m(t) (dashed) and each robot's path with its start marked (with many robots:
    thinner lines, one marker collection for the starts, a legend entry for the leader only)."""
    m = result.path[:, 0]
    lead = result.formation.leader
    ax.plot(
        m[:, 0],
        m[:, 1],
        color="black",
        linestyle="--",
        linewidth=1.2,
        label="marching path m(t)",
        gid="path",
        zorder=3.5,
    )
    for k in range(result.n):
        xy = result.states[:, k, :2]
        lw = 2.0 if k == lead else (0.9 if many else 1.4)
        ax.plot(
            xy[:, 0],
            xy[:, 1],
            color=colors[k],
            linewidth=lw,
            label=robot_label(result, k) if k == lead or not many else None,
            gid=f"trajectory-R{paper_number(k)}",
            zorder=3,
        )
        if not many:
            ax.plot(xy[0, 0], xy[0, 1], marker="s", markersize=4, color=colors[k], markerfacecolor="white", zorder=4)
    if many:
        start = result.states[0, :, :2]
        ax.scatter(
            start[:, 0], start[:, 1], s=9, marker="s", facecolors="white", edgecolors=colors, linewidths=0.8, zorder=4
        )


def _draw_instants(
    ax,
    result: SimulationResult,
    colors: list,
    idx: np.ndarray,
    pts_per_m: float,
    links: list[tuple[int, int]],
    many: bool,
) -> None:
    """At each sample of ``idx``: the links, every robot's glyph (with many robots the leader's, the others
    as dots), the time beside the leader (placed clear of the labels already drawn) and m(t)."""
    m = result.path[:, 0]
    lead = result.formation.leader
    size = glyph_size(result.states, result.path, crowded=many)
    placed: list[np.ndarray] = []  # centres of the time labels already drawn, in points
    robots_pts = result.states[idx][..., :2].reshape(-1, 2) * pts_per_m  # every glyph drawn, in points
    # a graph's links (several neighbours per robot) at every instant make a web across the plot: they are
    # drawn at the last instant only, the other instants show the robots alone
    linked = set(idx.tolist()) if result.formation.is_tree else {int(idx[-1])}
    for i in idx:
        st = result.states[i]
        eta4 = result.modes[i] == Mode.ETA4
        shown = links if int(i) in linked else []
        if many:
            _draw_links_collection(ax, st, shown)
            others = np.array([k for k in range(result.n) if k != lead])
            ax.scatter(
                st[others, 0],
                st[others, 1],
                s=10,
                c=[colors[k] for k in others],
                zorder=5,
                edgecolors=[ETA4_COLOR if eta4[k] else "none" for k in others],
                linewidths=1.2,
            )
            draw_glyph(ax, st[lead, 0], st[lead, 1], st[lead, 3], size, colors[lead], eta4=eta4[lead])
        else:
            for k, p in shown:
                ax.plot(
                    st[[k, p], 0],
                    st[[k, p], 1],
                    color="0.35",
                    linewidth=0.9,
                    linestyle=":",
                    zorder=4,
                    gid=f"link-R{paper_number(k)}-R{paper_number(p)}",
                )
            for k in range(result.n):
                draw_glyph(ax, st[k, 0], st[k, 1], st[k, 3], size, colors[k], eta4=eta4[k])
        offset = _free_offset(st[lead, :2] * pts_per_m, placed, robots_pts, 0.6 * size * pts_per_m)
        ax.annotate(
            f"t = {result.t[i]:.3g} s",
            (st[lead, 0], st[lead, 1]),
            xytext=offset,
            textcoords="offset points",
            fontsize=7.5,
            color="0.15",
            ha="center",
            va="center",
            zorder=7,
            gid="time-label",
            arrowprops=(
                {"arrowstyle": "-", "color": "0.45", "linewidth": 0.6, "shrinkA": 0, "shrinkB": 2}
                if np.hypot(*offset) > _LEADER_LINE
                else None
            ),
            bbox={"boxstyle": "round,pad=0.15", "facecolor": "white", "edgecolor": "none", "alpha": 0.75},
            clip_on=True,  # a label near the edge is cut at the axes rather than run under the legend
        )
        ax.plot(m[i, 0], m[i, 1], marker="*", markersize=7, color="black", zorder=6)


def _contact_label_offset(mid: np.ndarray, centre: np.ndarray, kind: str) -> tuple[int, int]:
    """Where a contact's label sits from its marker (points): towards the middle of the scene (so it stays
    inside the axes), the first contact's and the closest approach's on opposite sides vertically."""
    dx = -46 if mid[0] > centre[0] else 46
    dy = 34 if mid[1] < centre[1] else -34
    return dx, (-dy if kind == "closest" else dy)


def _draw_contacts(
    ax, result: SimulationResult, colors: list, marks: list[ContactMark], radius: float, centre: np.ndarray
) -> None:
    """Each mark: the two robots' footprints (circles of ``radius`` around z, at the sample drawn), their
    centres, and a marker between them with a label (fixed size in points, so it stays visible however
    small the footprints are in a large scene). A first contact that is also the closest approach gets
    one label. ``centre``: the middle of the scene (labels lean towards it)."""
    from matplotlib.patches import Circle

    both = len(marks) == 2 and marks[0].index == marks[1].index and marks[0].pair == marks[1].pair
    for m in marks:
        z = result.states[m.index, list(m.pair), :2]
        for k, c in zip(m.pair, z, strict=True):
            ax.add_patch(
                Circle(
                    tuple(c),
                    radius,
                    facecolor=CONTACT_COLOR,
                    alpha=0.9,
                    fill=False,
                    linewidth=1.3,
                    edgecolor=CONTACT_COLOR,
                    linestyle="--" if m.kind == "first" else "-",
                    zorder=8,
                    gid=f"footprint-{m.kind}-R{paper_number(k)}",
                )
            )
            ax.plot(
                c[0],
                c[1],
                marker="o",
                markersize=3.5,
                color=colors[k],
                markeredgecolor="black",
                markeredgewidth=0.5,
                zorder=8.1,
            )
        mid = z.mean(axis=0)
        ax.plot(
            mid[0],
            mid[1],
            marker="X" if m.kind == "closest" else "P",
            markersize=9,
            color=CONTACT_COLOR,
            markeredgecolor="white",
            markeredgewidth=0.8,
            linestyle="none",
            zorder=8.2,
            gid=f"contact-{m.kind}",
        )
        if both and m.kind == "closest":
            continue  # labelled with the first contact
        names = "–".join(f"R{paper_number(k)}" for k in m.pair)
        if both:
            text = f"first contact = closest approach\n{names}, {marks[1].distance:.3g} m, t = {marks[1].t:.4g} s"
        elif m.kind == "first":
            text = f"first contact {names}\nt = {m.t:.4g} s"
        else:
            text = f"closest approach {names}\n{m.distance:.3g} m, t = {m.t:.4g} s"
        ax.annotate(
            text,
            tuple(mid),
            xytext=_contact_label_offset(mid, centre, m.kind),
            textcoords="offset points",
            fontsize=7.5,
            color=CONTACT_COLOR,
            ha="center",
            va="center",
            zorder=9,
            gid=f"contact-{m.kind}-label",
            clip_on=True,
            arrowprops={"arrowstyle": "-", "color": CONTACT_COLOR, "linewidth": 0.8, "shrinkB": 5},
            bbox={
                "boxstyle": "round,pad=0.2",
                "facecolor": "white",
                "edgecolor": CONTACT_COLOR,
                "linewidth": 0.6,
                "alpha": 0.9,
            },
        )


def _contact_legend(handles: list, labels: list, robot: DifferentialDrive) -> tuple[list, list]:
    """The contact keys appended to the trajectory legend: the footprint (radius, assumed or not) and the
    two markers."""
    from matplotlib.lines import Line2D

    src = radius_source(robot)
    where = ", ASSUMED" if src.assumed else ""
    handles = [
        *handles,
        Line2D(
            [], [], marker="o", markersize=11, markerfacecolor="none", markeredgecolor=CONTACT_COLOR, linestyle="none"
        ),
        Line2D([], [], marker="P", markersize=8, color=CONTACT_COLOR, markeredgecolor="white", linestyle="none"),
        Line2D([], [], marker="X", markersize=8, color=CONTACT_COLOR, markeredgecolor="white", linestyle="none"),
    ]
    labels = [
        *labels,
        f"footprint, radius {robot.radius:g} m{where}\n(robots touch: closer than {2 * robot.radius:g} m)",
        "first contact (footprints dashed)",
        "closest approach (footprints solid)",
    ]
    return handles, labels


def _draw_links_collection(ax, st: np.ndarray, links: list[tuple[int, int]]) -> None:
    """All links at one instant as one artist (many robots: one line object per link would be slow)."""
    from matplotlib.collections import LineCollection

    if links:
        segments = [st[[k, p], :2] for k, p in links]
        ax.add_collection(
            LineCollection(segments, colors="0.35", linewidths=0.8, linestyles=":", zorder=4, gid="links"),
            autolim=False,
        )


def _trajectory_legend(ax, many: bool) -> tuple[list, list]:
    """Handles and labels: the labelled lines (path, robots or the leader) and the keys of the symbols."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles, labels = ax.get_legend_handles_labels()
    if many:
        handles.append(Line2D([], [], marker="o", color="0.4", linestyle="none", markersize=3.5))
        labels.append("the other robots at the drawn instants")
    handles += [
        Line2D([], [], color="0.35", linestyle=":", linewidth=0.9),
        Line2D([], [], marker="*", color="black", linestyle="none"),
        Line2D([], [], marker="s", color="0.3", markerfacecolor="white", linestyle="none"),
        Patch(facecolor="0.85", edgecolor=ETA4_COLOR, linewidth=2.4),
    ]
    labels += [
        "formation link (robot to the one it follows)",
        "m(t) at the drawn instants",
        "start",
        "robot in η₄ at that instant",
    ]
    return handles, labels


def unwrapped_difference(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a - b`` (angles over time) drawn continuously: each step changes it by the step's wrapped
    increment, so a whole turn of one robot against the other adds 2 pi instead of a jump from pi to -pi;
    shifted by whole turns so that it ends in (-pi, pi], where it converges when the orientations do.
    Where the wrapped difference never jumps this is exactly the wrapped difference."""
    d = np.unwrap(wrap_angle(a - b))
    turns = np.round((d[-1] - wrap_angle(d[-1])) / (2 * np.pi)) if d.size else 0.0
    return d - 2 * np.pi * turns if turns else d


def _pi_ticks(ax) -> None:
    """y ticks at whole multiples of pi, labelled ``−π, 0, π, 2π ..`` (for curves over several turns)."""
    from matplotlib.ticker import FuncFormatter, MultipleLocator

    def label(v, _pos):
        k = int(round(v / np.pi))
        return "0" if k == 0 else {1: "π", -1: "−π"}.get(k, f"{k}π".replace("-", "−"))

    ax.yaxis.set_major_locator(MultipleLocator(np.pi))
    ax.yaxis.set_major_formatter(FuncFormatter(label))


def _turns(d: np.ndarray) -> str:
    """`` (+2 turns)`` when a continuous difference gains whole turns over the run, else empty."""
    k = int(np.round((d[-1] - d[0]) / (2 * np.pi))) if d.size else 0
    return "" if k == 0 else f" ({k:+d} turn{'s' if abs(k) > 1 else ''})".replace("-", "−")


def fig_orientation(result: SimulationResult, *, title: str | None = None):
    """Figs. 4/9: orientation differences ``theta_i - theta_j`` for every pair, drawn continuously
    (:func:`unwrapped_difference`: a robot turning once more than another adds 2 pi, no jump between pi
    and -pi; where no difference wraps, this is the difference wrapped to (-pi, pi]). Line gid
    ``"dtheta-Ri-Rj"``.

    With more than :data:`PAIRWISE_ORIENTATION_MAX` robots, each follower against the leader instead (with
    more than :data:`~unimarch.viz.style.MANY_ROBOTS`, coloured by robot with a colour bar)."""
    args, kwargs = _ORIENTATION_FRAME
    fig, ax = subplots(*args, **kwargs)
    place_grid(fig, 1, 1)
    styles = ["-", "--", "-.", ":"]
    th = result.states[..., 3]
    if result.n > PAIRWISE_ORIENTATION_MAX:
        ld = result.formation.leader
        pairs = [(k, ld) for k in range(result.n) if k != ld]
    else:
        pairs = list(itertools.combinations(range(result.n), 2))  # every i < j, as orientation_differences
    many = many_robots(result.n)
    colors = robot_colors(result.n)
    diffs = {(i, j): unwrapped_difference(th[:, i], th[:, j]) for i, j in pairs}
    for c, ((i, j), d) in enumerate(diffs.items()):
        ax.plot(
            result.t,
            d,
            linestyle="-" if many else styles[c % 4],
            linewidth=0.9 if many else 1.4,
            color=colors[i] if many else None,
            label=f"θ{sub(paper_number(i))} − θ{sub(paper_number(j))}{_turns(d)}",
            gid=f"dtheta-R{paper_number(i)}-R{paper_number(j)}",
        )
    ax.axhline(0.0, color="black", linewidth=0.6)
    wrapped = [d for d in diffs.values() if np.any(np.abs(d) > np.pi)]
    if wrapped and np.ptp(np.concatenate(wrapped)) > 2 * np.pi:
        _pi_ticks(ax)
    if result.n < 2:
        ax.text(0.5, 0.5, "one robot: no orientation differences", transform=ax.transAxes, ha="center")
    time_axis(ax)
    ax.set_ylabel("orientation difference (rad)")
    ax.set_xlim(result.t[0], result.t[-1])
    _orientation_legend(fig, ax, result, many, colors)
    what = (
        "Orientation differences, continuous (a whole turn is 2π)"
        if wrapped
        else "Orientation differences, wrapped to (−π, π]"
    )
    suptitle(fig, title or _title(result, what))
    finish_layout(fig)
    return fig


def _orientation_legend(fig, ax, result: SimulationResult, many: bool, colors: list) -> None:
    lead = robot_label(result, result.formation.leader).split()[0]
    if many:
        colorbar_right(fig, colors, f"robot i (curve θᵢ − θ{sub(paper_number(result.formation.leader))})")
    elif result.n > PAIRWISE_ORIENTATION_MAX:
        handles, labels = ax.get_legend_handles_labels()
        legend_right(fig, handles, labels, title=f"each robot against the leader {lead}")
    elif result.n >= 2:
        ax.legend(loc="best", title=f"robots R1..R{result.n}, leader {lead}")


def _shade_eta4(ax, result: SimulationResult, k: int) -> bool:
    """Shade robot ``k``'s eta4 intervals over the full height: the rectangles ``axvspan`` would draw,
    added without its data-limit update (a sixth of the figures' build time; the time axis gets explicit
    limits and the y limits must not change anyway)."""
    from matplotlib.patches import Rectangle

    shaded = False
    for a, b, mode in result.mode_intervals(k):
        if mode == Mode.ETA4 and b > a:
            span = Rectangle((a, 0.0), b - a, 1.0, color=ETA4_COLOR, alpha=0.35, linewidth=0, zorder=0)
            span.set_transform(ax.get_xaxis_transform(which="grid"))
            ax.add_artist(span)
            shaded = True
    return shaded


def _robust_ylim(ax, y: np.ndarray, unit: str, peak: float | None = None) -> None:
    """Keep a few huge spikes (w ~ 1/xi near the commutation) from flattening the curve: clip the view
    to the bulk of the data and say so on the axes. The line still holds every sample. ``peak``: the
    metric's peak (the method's own points, finer than the output grid), shown instead of the line's."""
    y = np.abs(y[np.isfinite(y)])
    if y.size == 0:
        return
    peak, bulk = max(float(np.max(y)), peak or 0.0), float(np.percentile(y, 99.0))
    if bulk > 0 and peak > 4.0 * bulk:
        lim = 1.6 * bulk
        ax.set_ylim(-lim, lim)
        ax.text(
            0.99,
            0.97,
            f"view clipped: peak |value| = {peak:.3g} {unit}",
            transform=ax.transAxes,
            ha="right",
            va="top",
            fontsize=7.5,
            color="0.25",
            bbox={"boxstyle": "round,pad=0.2", "facecolor": "white", "edgecolor": "0.7", "alpha": 0.9},
        )


#: the :func:`~unimarch.viz.style.subplots` call of :func:`fig_orientation`
_ORIENTATION_FRAME = ((), {"figsize": (7.6, 4.2)})


def _errors_frame(n: int) -> tuple[tuple, dict]:
    """The :func:`~unimarch.viz.style.subplots` call of :func:`fig_errors` for ``n`` robots."""
    return (2, 1), {"figsize": (9.6 if many_robots(n) else 7.6, 6.2), "sharex": True}


def _per_robot_frame(n: int, ncols: int, height: float = 1.85) -> tuple[tuple, dict]:
    """The :func:`~unimarch.viz.style.subplots` call of a figure with a panel per robot (a row each)."""
    return (n, ncols), {"figsize": (7.6 if ncols == 1 else 9.6, 0.9 + height * n), "sharex": True, "squeeze": False}


def _overlaid_frame(n: int, rows: int) -> tuple[tuple, dict]:
    """The :func:`~unimarch.viz.style.subplots` call of :func:`_fig_overlaid` (``rows`` quantities)."""
    strip = float(np.clip(0.03 * n, 1.0, 2.4))
    return (rows + 1, 1), {
        "figsize": (9.6, 1.4 + 2.0 * rows + strip),
        "sharex": True,
        "squeeze": False,
        "gridspec_kw": {"height_ratios": [2.0] * rows + [strip]},
    }


def run_figure_frames(n: int) -> list[tuple[tuple, dict]]:
    """The :func:`~unimarch.viz.style.subplots` calls (``(args, kwargs)``) of the run figures that depend
    on the number of robots ``n`` only, not on the result: every run figure's but the trajectories' (whose
    size follows the extent of the paths). :class:`~unimarch.viz.files.FigureWorkers` makes these figures
    while the simulation runs (:func:`~unimarch.viz.style.prepare_subplots`)."""
    if n > PANELS_PER_ROBOT_MAX:
        inputs, wheels = _overlaid_frame(n, 2), _overlaid_frame(n, 1)
    else:
        inputs, wheels = _per_robot_frame(n, 2), _per_robot_frame(n, 1, height=1.6)
    return [_errors_frame(n), _ORIENTATION_FRAME, inputs, wheels, wheels]


def _per_robot_axes(result: SimulationResult, ncols: int, height: float = 1.85):
    args, kwargs = _per_robot_frame(result.n, ncols, height)
    return subplots(*args, **kwargs)


def _fig_overlaid(
    result: SimulationResult,
    series: list[tuple[str, str, np.ndarray, str]],
    title: str,
    extra_legend: Sequence = (),
    peaks: Sequence | None = None,
):
    """The per-robot figures for more than :data:`PANELS_PER_ROBOT_MAX` robots: one panel per quantity
    with every robot's curve (``series``: ``(y label, unit, values (T, n), gid prefix)``), and a panel
    of the robots' eta4 intervals (exact switching times) instead of one shaded panel per robot."""
    n, rows = result.n, len(series)
    args, kwargs = _overlaid_frame(n, rows)
    fig, axes = subplots(*args, **kwargs)
    axes = axes[:, 0]
    colors = robot_colors(n)
    for i, (ax, (label, unit, values, gid)) in enumerate(zip(axes, series, strict=False)):
        for k in range(n):
            ax.plot(
                result.t,
                values[:, k],
                color=colors[k],
                linewidth=0.8 if many_robots(n) else 1.1,
                gid=f"{gid}-R{paper_number(k)}",
                label=robot_label(result, k),
            )
        _robust_ylim(ax, values, unit, peak=None if peaks is None else peaks[i])
        ax.set_ylabel(f"{label} ({unit})")
    _eta4_strip(axes[-1], result)
    time_axis(axes[-1])
    axes[0].set_xlim(result.t[0], result.t[-1])
    eta4_legend(fig, extra_legend)
    if many_robots(n):
        colorbar_right(fig, colors, "robot (colour of its curves)")
    else:
        legend_right(fig, *axes[0].get_legend_handles_labels())
    suptitle(fig, title)
    finish_layout(fig)
    return fig


def _eta4_strip(ax, result: SimulationResult) -> None:
    """One row per robot, orange where it is in eta4 (from the exact mode intervals)."""
    from matplotlib.ticker import FuncFormatter, MaxNLocator

    for k in range(result.n):
        spans = [(a, b - a) for a, b, mode in result.mode_intervals(k) if mode == Mode.ETA4 and b > a]
        if spans:
            ax.broken_barh(spans, (paper_number(k) - 0.4, 0.8), facecolors=ETA4_COLOR, linewidth=0)
    ax.set_ylim(0.5, result.n + 0.5)
    ax.yaxis.set_major_locator(MaxNLocator(nbins=min(result.n, 6), integer=True))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"R{int(v)}" if 1 <= v <= result.n else ""))
    ax.grid(False, axis="y")
    ax.set_ylabel("in η₄")


def fig_inputs(result: SimulationResult, *, title: str | None = None):
    """Fig. 5: ``u_i`` (left column) and ``w_i`` (right column) per robot, eta4 intervals shaded.

    With more than :data:`PANELS_PER_ROBOT_MAX` robots: one panel for u and one for w with every robot's
    curve, and the robots' eta4 intervals in a third. Line gids ``"u-R<k+1>"`` and ``"w-R<k+1>"``.
    """
    what = "Control inputs: u = dξ/dt (left), w = dθ/dt (right)"
    if result.n > PANELS_PER_ROBOT_MAX:
        return _fig_overlaid(
            result,
            [("uᵢ", "m/s²", result.inputs[..., 0], "u"), ("wᵢ", "rad/s", result.inputs[..., 1], "w")],
            title or _title(result, "Control inputs u = dξ/dt and w = dθ/dt"),
        )
    fig, axes = _per_robot_axes(result, 2)
    colors = robot_colors(result.n)
    for row, k in enumerate(_display_order(result)):
        for col, (sym, unit) in enumerate((("u", "m/s²"), ("w", "rad/s"))):
            ax = axes[row, col]
            _shade_eta4(ax, result, k)
            y = result.inputs[:, k, col]
            ax.plot(result.t, y, color=colors[k], linewidth=1.1, gid=f"{sym}-R{paper_number(k)}")
            _robust_ylim(ax, y, unit)
            ax.set_ylabel(f"{sym}{sub(paper_number(k))} ({unit})")
            panel_label(ax, robot_label(result, k))
    for ax in axes[-1]:
        time_axis(ax)
    axes[0, 0].set_xlim(result.t[0], result.t[-1])
    eta4_legend(fig)
    suptitle(fig, title or _title(result, what))
    finish_layout(fig)
    return fig


def _display_order(result: SimulationResult) -> list[int]:
    """Rows top to bottom: the leader first, then followers R_(n-1) .. R_1 as in the paper's figures."""
    lead = result.formation.leader
    return [lead] + [k for k in reversed(range(result.n)) if k != lead]


def _geometry_note(robot: DifferentialDrive, assumed: bool) -> str:
    geo = f"r = {robot.wheel_radius:g} m, L = {robot.axle_length:g} m"
    if assumed:
        return (
            f"ASSUMED geometry {geo} (preset 'ysr-a-assumed'): the paper does not give the YSR-A's;\n"
            "set a [robot] table in the scenario (wheel_radius, axle_length or preset) to change it"
        )
    return f"geometry from the scenario's [robot] table: {geo}"


def fig_wheels(
    result: SimulationResult, side: str, robot: DifferentialDrive | None = None, *, title: str | None = None
):
    """Figs. 10/11: right (``side="right"``) or left wheel angular speed per robot, eta4 shaded.

    ``robot`` None uses :data:`DEFAULT_ROBOT` (an assumption, stated on the figure). With more than
    :data:`PANELS_PER_ROBOT_MAX` robots: every robot's curve in one panel, their eta4 intervals in a
    second. Line gids ``"wheel-<side>-R<k+1>"``.
    """
    if side not in ("right", "left"):
        from ..errors import InputError

        raise InputError(f"wheel side must be 'right' or 'left'; got {side!r}")
    assumed = robot is None or robot == DEFAULT_ROBOT  # the assumed YSR-A geometry, however it was given
    geo = DEFAULT_ROBOT if robot is None else robot
    real = result.realised  # a wheel limit: the robots' realised (v, w), as the metrics report them
    v, w = (result.states[..., 2], result.inputs[..., 1]) if real is None else (real[..., 0], real[..., 1])
    right, left = wheel_speeds(v, w, geo)
    speeds = right if side == "right" else left
    peaks = wheel_speed_peaks(result, geo)[0 if side == "right" else 1]  # metrics.json's peak_wheel_speed_*
    side_sub = "ᵣ" if side == "right" else "ₗ"
    from matplotlib.lines import Line2D

    note = Line2D([], [], linestyle="none", label=_geometry_note(geo, assumed))
    what = f"{side.capitalize()} wheel angular speed ω{side_sub} = (ξ {'+' if side == 'right' else '−'} wL/2)/r"
    if result.n > PANELS_PER_ROBOT_MAX:
        return _fig_overlaid(
            result,
            [(f"ω{side_sub}", "rad/s", speeds, f"wheel-{side}")],
            title or _title(result, what),
            [note],
            peaks=[float(np.max(peaks))],
        )
    fig, axes = _per_robot_axes(result, 1, height=1.6)
    colors = robot_colors(result.n)
    for row, k in enumerate(_display_order(result)):
        ax = axes[row, 0]
        _shade_eta4(ax, result, k)
        ax.plot(result.t, speeds[:, k], color=colors[k], linewidth=1.1, gid=f"wheel-{side}-R{paper_number(k)}")
        _robust_ylim(ax, speeds[:, k], "rad/s", peak=float(peaks[k]))
        ax.set_ylabel(f"ω{side_sub} (rad/s)")  # the panel label names the robot
        panel_label(ax, robot_label(result, k))
    time_axis(axes[-1, 0])
    axes[0, 0].set_xlim(result.t[0], result.t[-1])
    eta4_legend(fig, [note])
    suptitle(fig, title or _title(result, what))
    finish_layout(fig)
    return fig


def _positive(y: np.ndarray) -> np.ndarray:
    """For a log axis: exact zeros (e.g. the leader's error in a perfect start) are not drawable."""
    return np.where(y > 0, y, np.nan)


def fig_errors(result: SimulationResult, *, title: str | None = None):
    """Formation errors ``||e_i||`` per robot and ``sqrt(sum e_i^2)``: linear (top) and log (bottom) scale.

    With more than :data:`~unimarch.viz.style.MANY_ROBOTS` robots the robots' curves are coloured along a
    colormap with a colour bar and only the total has a legend entry. Line gids ``"error-R<k+1>"``,
    ``"error-total"`` (log panel: ``"log-error-..."``).
    """
    many = many_robots(result.n)
    args, kwargs = _errors_frame(result.n)
    fig, (ax, axl) = subplots(*args, **kwargs)
    place_grid(fig, 2, 1, hspace=0.25)
    colors = robot_colors(result.n)
    norms, total = error_norms(result), total_error(result)
    for a, prefix in ((ax, ""), (axl, "log-")):
        for k in range(result.n):
            y = norms[:, k] if not prefix else _positive(norms[:, k])
            what = "tracking error" if k == result.formation.leader else "formation error"
            a.plot(
                result.t,
                y,
                color=colors[k],
                linewidth=0.8 if many else 1.2,
                gid=f"{prefix}error-R{paper_number(k)}",
                label=None if many else f"{robot_label(result, k)}: {what} ‖e{sub(paper_number(k))}‖",
            )
        a.plot(
            result.t,
            total if not prefix else _positive(total),
            color="black",
            linewidth=1.0,
            linestyle="--",
            gid=f"{prefix}error-total",
            label="√(Σᵢ ‖eᵢ‖²) (integrand of J)",
        )
    ax.set_ylabel("error (m)")
    axl.set_ylabel("error (m), log scale")
    set_log_scale(axl)
    suptitle(fig, title or _title(result, "Formation errors eᵢ = zᵢ − zᵢ*"))
    if many:
        from matplotlib.lines import Line2D

        handles, labels = ax.get_legend_handles_labels()
        legend_right(fig, [Line2D([], [], color="0.5", linewidth=0.8), *handles], ["‖eᵢ‖ of each robot", *labels])
        colorbar_right(fig, colors, "robot i (curve ‖eᵢ‖)")
    elif result.n > 4:  # n + 1 entries would cover the curves (and run into the lower axes)
        handles, labels = ax.get_legend_handles_labels()
        legend_right(fig, handles, labels)
    else:
        ax.legend(loc="upper right")
    time_axis(axl)
    ax.set_xlim(result.t[0], result.t[-1])
    finish_layout(fig)
    return fig


def fig_compare_laws(
    results: dict[str, SimulationResult], paper_j: dict[str, float] | None = None, *, title: str | None = None
):
    """The three laws side by side: ``sqrt(sum e_i^2)`` over time, linear and log; legend with J.

    Line gids ``"total-<law>"`` / ``"log-total-<law>"``.
    """
    from ..sim.metrics import J_integral

    fig, (ax, axl) = subplots(2, 1, figsize=(7.6, 6.2), sharex=True)
    place_grid(fig, 2, 1, hspace=0.25)
    styles = ["-", "--", "-."]
    colors = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd"]
    for c, (law, res) in enumerate(results.items()):
        total = total_error(res)
        lab = f"η{sub(law[-1])}: J = {J_integral(res):.4f} m·s" if law[-1].isdigit() else law
        if paper_j and law in paper_j:
            lab += f" (paper {paper_j[law]:.4f})"
        for a, prefix, y in ((ax, "", total), (axl, "log-", _positive(total))):
            a.plot(
                res.t,
                y,
                color=colors[c % 4],
                linestyle=styles[c % 3],
                linewidth=1.3,
                gid=f"{prefix}total-{law}",
                label=lab,
            )
        ax.set_xlim(res.t[0], res.t[-1])
    ax.set_ylabel("√(Σᵢ ‖eᵢ‖²) (m)")
    axl.set_ylabel("√(Σᵢ ‖eᵢ‖²) (m), log scale")
    set_log_scale(axl)
    time_axis(axl)
    ax.legend(loc="upper right", title="J = ∫ √(Σᵢ ‖eᵢ‖²) dt over [0, t_f]")
    suptitle(fig, title or "Sec. 4.2: the three marching laws compared (same set-up, continuous time)")
    finish_layout(fig)
    return fig
