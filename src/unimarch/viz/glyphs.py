"""Robots drawn as oriented unicycles, at a size that suits the scene, and the formation's links.

Shared by the trajectory figure (:mod:`unimarch.viz.figures`) and the animation (:mod:`unimarch.viz.scene`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .style import ETA4_COLOR

if TYPE_CHECKING:
    from ..sim.result import SimulationResult

__all__ = ["draw_glyph", "formation_links", "glyph_size", "unicycle_outline"]


def unicycle_outline(x: float, y: float, theta: float, size: float) -> tuple[np.ndarray, list[np.ndarray]]:
    """A unicycle glyph: a body pointing along ``theta`` (a pentagon, nose forward) and its two wheels.

    The axle midpoint -- the controlled output z -- is at ``(x, y)``.
    Returns ``(body (5, 2), [wheel (2, 2)] * 2)``.
    """
    s = size
    body = np.array([[-0.5, -0.5], [0.35, -0.5], [0.75, 0.0], [0.35, 0.5], [-0.5, 0.5]]) * s
    wheels = [np.array([[-0.28, 0.62], [0.28, 0.62]]) * s, np.array([[-0.28, -0.62], [0.28, -0.62]]) * s]
    c, sn = np.cos(theta), np.sin(theta)
    rot = np.array([[c, -sn], [sn, c]])
    shift = np.array([x, y])
    return body @ rot.T + shift, [w @ rot.T + shift for w in wheels]


def draw_glyph(ax, x, y, theta, size, color, *, eta4=False, zorder=5):
    """Draw one robot; in eta4 the body gets a thick orange outline (its fill keeps the robot's colour)."""
    from matplotlib.patches import Polygon

    body, wheels = unicycle_outline(x, y, theta, size)
    patch = Polygon(
        body,
        closed=True,
        facecolor=color,
        edgecolor=ETA4_COLOR if eta4 else "black",
        linewidth=2.4 if eta4 else 0.7,
        alpha=0.95,
        zorder=zorder,
    )
    ax.add_patch(patch)
    for w in wheels:
        ax.plot(w[:, 0], w[:, 1], color="black", linewidth=2.2, solid_capstyle="butt", zorder=zorder + 0.1)
    ax.plot([x], [y], marker="o", markersize=2, color="black", zorder=zorder + 0.2)
    return patch


def glyph_size(states: np.ndarray, path: np.ndarray, *, crowded: bool = False) -> float:
    """Glyph size (m): 4 % of the larger side of the box holding every robot position and the path;
    ``crowded`` (many robots): at most 60 % of the median distance between neighbours at the end, so that a
    glyph does not cover the robots beside it."""
    pts = np.concatenate([states[..., :2].reshape(-1, 2), path[:, 0]])
    span = float(np.max(np.ptp(pts, axis=0)))
    size = 0.04 * span if span > 0 else 0.05
    if crowded and states.shape[1] > 1:
        end = states[-1, :, :2]
        dist = np.linalg.norm(end[:, None] - end[None], axis=-1)
        np.fill_diagonal(dist, np.inf)
        spacing = float(np.median(dist.min(axis=1)))
        if np.isfinite(spacing) and spacing > 0:
            size = min(size, 0.6 * spacing)
    return size


def formation_links(result: SimulationResult) -> list[tuple[int, int]]:
    """The formation's links as ``(child, parent)`` array indices (each robot to every robot it follows)."""
    return result.formation.links()
