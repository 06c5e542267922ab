"""The matplotlib scene of an animation frame: drawn once, then updated per frame by blitting.

:mod:`unimarch.viz.animation` asks :class:`AnimationScene` for one RGB frame per output sample and
encodes them; matplotlib is imported when a scene is built, not when this module is.
"""

from __future__ import annotations

import numpy as np

from ..model.switching import Mode
from ..sim.result import SimulationResult
from .contacts import CONTACT_COLOR, robots_in_contact
from .glyphs import formation_links, glyph_size, unicycle_outline
from .style import ETA4_COLOR, many_robots, pyplot, robot_colors, robot_label

__all__ = ["TRAIL_SECONDS", "AnimationScene", "scene_layout"]

_ANIM_DPI = 100
#: Length of the trail drawn behind each robot (s of simulated time).
TRAIL_SECONDS = 4.0


def scene_layout(aspect: float) -> dict:
    """Figure size, axes box, time-stamp and legend placement for a scene of height/width ``aspect``.

    Wide scenes (the Sec. 4.1 line) get the legend below the plot, others beside it. Pixel sizes are even
    (H.264 needs that)."""
    if aspect < 0.6:
        w_in, ax_w = 8.0, 7.1
        ax_h = max(1.8, ax_w * aspect)
        top, bottom = 0.4, 1.55
        h_in = round((top + ax_h + bottom) * _ANIM_DPI / 2) * 2 / _ANIM_DPI
        return {
            "size": (w_in, h_in),
            "pixels": (int(w_in * _ANIM_DPI), int(round(h_in * _ANIM_DPI))),
            "axes": (0.7 / w_in, bottom / h_in, ax_w / w_in, ax_h / h_in),
            "stamp": (0.02, (bottom - 0.55) / h_in),
            "legend": {"loc": "lower right", "bbox_to_anchor": (0.99, 0.0), "ncols": 3},
        }
    return {
        "size": (6.4, 4.8),
        "pixels": (640, 480),
        "axes": (0.1, 0.1, 0.6, 0.8),
        "stamp": (0.72, 0.9),
        "legend": {"loc": "upper left", "bbox_to_anchor": (0.71, 0.76)},
    }


class AnimationScene:
    """The matplotlib artists of one animation frame (used by :mod:`unimarch.viz.animation`).

    The static parts (path, axes, legend) are drawn once; :meth:`draw` updates the robots, trails, links
    and time stamp to output sample ``i`` (blitting) and returns the frame as an RGB array, ``pixels``
    (width, height) in size. A robot's body is its colour under the marching law, orange in eta4.
    ``links``: the ``(child, parent)`` pairs drawn (default the formation's). With more than
    :data:`~unimarch.viz.style.MANY_ROBOTS` robots the colours follow a colormap, only the leader is named
    and the legend has no entry per robot.

    ``radius``: the robots' body radius (m). With it, each frame marks the robots closer than ``2 radius``
    to another (:func:`~unimarch.viz.contacts.robots_in_contact` on that frame's positions): their
    footprints (circles of the radius around z) appear in red and their bodies get a red outline, and the
    time stamp names them. ``contact`` holds the last drawn frame's marks (boolean per robot)."""

    def __init__(self, result: SimulationResult, title: str | None, *, links=None, radius: float | None = None):
        self.r = result
        self.radius = None if radius is None else float(radius)
        self.contact = np.zeros(result.n, dtype=bool)
        self.many = many_robots(result.n)
        self.colors = robot_colors(result.n)
        self.eta4_color = ETA4_COLOR
        aspect, lay = self._make_axes(title)
        self.size = (1.3 if aspect >= 0.6 else 1.0) * glyph_size(result.states, result.path, crowded=self.many)
        self._make_robots(formation_links(result) if links is None else [(int(c), int(p)) for c, p in links])
        self.star = self.ax.plot([], [], marker="*", markersize=11, color="black", linestyle="none", zorder=8)[0]
        self.stamp = self.fig.text(
            *lay["stamp"],
            "",
            ha="left",
            va="top",
            fontsize=9.5,
            family="monospace",
            zorder=9,
            bbox={"boxstyle": "round,pad=0.3", "facecolor": "white", "edgecolor": "0.7"},
        )
        self._make_legend(lay)
        self.trail_samples = max(1, int(round(TRAIL_SECONDS / max(float(np.median(np.diff(result.t))), 1e-9))))
        self._start_blitting()

    def _make_axes(self, title: str | None) -> tuple[float, dict]:
        """The figure, its equal-aspect axes around every position and the path (dashed); returns the
        scene's aspect (height / width) and its :func:`scene_layout`."""
        plt = pyplot()
        result = self.r
        m = result.path[:, 0]
        pts = np.concatenate([result.states[..., :2].reshape(-1, 2), m])
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        pad = 0.08 * float(np.max(hi - lo)) + 1e-3
        aspect = float((hi[1] - lo[1] + 2 * pad) / (hi[0] - lo[0] + 2 * pad))
        lay = scene_layout(aspect)
        self.pixels = lay["pixels"]
        self.fig = plt.figure(figsize=lay["size"], dpi=_ANIM_DPI)
        ax = self.fig.add_axes(lay["axes"])
        self.ax = ax
        ax.set_xlim(lo[0] - pad, hi[0] + pad)
        ax.set_ylim(lo[1] - pad, hi[1] + pad)
        ax.set_aspect("equal", adjustable="box", anchor="W")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_title(
            title or f"{result.law}, {result.method}: robots R1..R{result.n}, leader R{result.formation.leader + 1}",
            fontsize=9.5,
            loc="left",
        )
        ax.plot(m[:, 0], m[:, 1], color="0.45", linestyle="--", linewidth=1.0, zorder=1)
        return aspect, lay

    def _make_robots(self, links: list[tuple[int, int]]) -> None:
        """The artists each frame moves: formation links, and per robot a trail, body, wheels and name
        (with many robots the leader's name only)."""
        from matplotlib.patches import Polygon

        ax = self.ax
        self.links = [(k, p, ax.plot([], [], color="0.3", linestyle=":", linewidth=1.0, zorder=3)[0]) for k, p in links]
        self.trails, self.bodies, self.wheels, self.names, self.footprints = [], [], [], [], []
        for k in range(self.r.n):
            if self.radius is not None:
                from matplotlib.patches import Circle

                ring = Circle(
                    (0.0, 0.0),
                    self.radius,
                    fill=False,
                    edgecolor=CONTACT_COLOR,
                    linewidth=1.8,
                    zorder=7.5,
                    visible=False,
                )
                ax.add_patch(ring)
                self.footprints.append(ring)
            self.trails.append(ax.plot([], [], color=self.colors[k], linewidth=1.6, alpha=0.8, zorder=2)[0])
            body = Polygon(np.zeros((5, 2)), closed=True, edgecolor=self.colors[k], linewidth=1.6, zorder=5)
            ax.add_patch(body)
            self.bodies.append(body)
            self.wheels.append(
                [ax.plot([], [], color="black", linewidth=2.4, solid_capstyle="butt", zorder=6)[0] for _ in range(2)]
            )
            self.names.append(
                ax.text(
                    0,
                    0,
                    f"R{k + 1}",
                    fontsize=8,
                    ha="center",
                    va="bottom",
                    zorder=7,
                    color=self.colors[k],
                    fontweight="bold",
                    clip_on=True,
                    visible=not self.many or k == self.r.formation.leader,
                )
            )

    def _make_legend(self, lay: dict) -> None:
        from matplotlib.lines import Line2D
        from matplotlib.patches import Patch

        shown = [self.r.formation.leader] if self.many else range(self.r.n)
        colour_key = (
            f"robot colour: marching law (R1 dark .. R{self.r.n} light)" if self.many else "robot colour: marching law"
        )
        handles = [
            *(Line2D([], [], color=self.colors[k], linewidth=2) for k in shown),
            Line2D([], [], color="0.45", linestyle="--"),
            Line2D([], [], marker="*", color="black", linestyle="none"),
            Line2D([], [], color="0.3", linestyle=":"),
            Patch(facecolor="0.8", edgecolor="0.4"),
            Patch(facecolor=ETA4_COLOR, edgecolor="0.4"),
        ]
        labels = [
            *(robot_label(self.r, k) for k in shown),
            "path m(t)",
            "m(t) now",
            "formation link",
            colour_key,
            "orange: in η₄",
        ]
        if self.radius is not None:
            handles.append(
                Line2D(
                    [],
                    [],
                    marker="o",
                    markersize=10,
                    markerfacecolor="none",
                    markeredgecolor=CONTACT_COLOR,
                    markeredgewidth=1.8,
                    linestyle="none",
                )
            )
            labels.append(f"red ring: touching another\n(closer than {2 * self.radius:g} m)")
        self.fig.legend(handles, labels, fontsize=7.5, frameon=False, **lay["legend"])

    def _start_blitting(self) -> None:
        """Mark the moving artists animated and keep the static background, drawn once."""
        self.dynamic = [
            *self.trails,
            *self.bodies,
            *(w for pair in self.wheels for w in pair),
            *self.names,
            *self.footprints,
            *(line for _, _, line in self.links),
            self.star,
            self.stamp,
        ]
        for artist in self.dynamic:
            artist.set_animated(True)
        self.fig.canvas.draw()
        self.background = self.fig.canvas.copy_from_bbox(self.fig.bbox)

    def draw(self, i: int) -> np.ndarray:
        """Frame ``i`` (an output sample) as an RGB array of shape ``(height, width, 3)``."""
        r, st = self.r, self.r.states[i]
        lo = max(0, i - self.trail_samples)
        if self.radius is not None:
            self.contact = robots_in_contact(st[:, :2], self.radius)
        for k in range(r.n):
            self.trails[k].set_data(r.states[lo : i + 1, k, 0], r.states[lo : i + 1, k, 1])
            body, wheels = unicycle_outline(st[k, 0], st[k, 1], st[k, 3], self.size)
            self.bodies[k].set_xy(body)
            self.bodies[k].set_facecolor(self.eta4_color if r.modes[i, k] == Mode.ETA4 else self.colors[k])
            if self.footprints:
                touching = bool(self.contact[k])
                self.bodies[k].set_edgecolor(CONTACT_COLOR if touching else self.colors[k])
                self.footprints[k].set_center((st[k, 0], st[k, 1]))
                self.footprints[k].set_visible(touching)
            for line, w in zip(self.wheels[k], wheels, strict=True):
                line.set_data(w[:, 0], w[:, 1])
            self.names[k].set_position((st[k, 0], st[k, 1] + 0.85 * self.size))
        for k, p, line in self.links:
            line.set_data(st[[k, p], 0], st[[k, p], 1])
        self.star.set_data([r.path[i, 0, 0]], [r.path[i, 0, 1]])
        in_eta4 = [f"R{k + 1}" for k in range(r.n) if r.modes[i, k] == Mode.ETA4]
        which = ", ".join(in_eta4) if len(in_eta4) <= 4 else f"{len(in_eta4)} of {r.n} robots"
        text = f"t = {r.t[i]:6.2f} s\neta4: {which if in_eta4 else '-'}"
        if self.radius is not None:
            touching = [f"R{k + 1}" for k in np.flatnonzero(self.contact)]
            named = ", ".join(touching) if len(touching) <= 4 else f"{len(touching)} of {r.n} robots"
            text += f"\ntouch: {named if touching else '-'}"
        self.stamp.set_text(text)
        canvas = self.fig.canvas
        canvas.restore_region(self.background)
        for artist in self.dynamic:
            self.fig.draw_artist(artist)
        return np.asarray(self.fig.canvas.buffer_rgba())[..., :3].copy()

    def close(self) -> None:
        pyplot().close(self.fig)
