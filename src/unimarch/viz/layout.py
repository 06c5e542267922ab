"""Placing the run figures: a subplot grid with margins in inches, legends beside or under it, labels.

The run figures are placed with margins in inches rather than by a layout engine: constrained layout
draws the whole figure once more just to measure it (about 40 % of a run's drawing time). Instead the
few things that vary are measured as text only (cheap): figure legends, and the y tick labels of each
axes (:func:`finish_layout`), which set the left margin, the gap between columns and where the y labels
go. tests/viz/test_layout.py checks that no text leaves the figure or runs into another.

Call order for a figure: :func:`place_grid` (or :func:`eta4_legend`, which places the grid around its
legend), draw the data, :func:`legend_right` if any, then :func:`finish_layout` last.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .style import ETA4_COLOR, ETA4_LABEL

__all__ = [
    "colorbar_right",
    "eta4_legend",
    "finish_layout",
    "legend_right",
    "panel_label",
    "place_grid",
    "size_inches",
    "suptitle",
    "time_axis",
]

_LEFT, _RIGHT, _TOP, _BOTTOM = 0.85, 0.2, 0.5, 0.55  # inches: y labels | edge | suptitle | x labels
_XLABEL_GAP = 0.25  # inches from the spine to the x label (tick labels are one line)
_TICK_TO_TEXT = 7.0 / 72  # tick length + pad (3.5 pt each, matplotlib's defaults)
_LABEL_ROOM = 0.26  # inches for a y label (one line) and the space around it


def size_inches(fig, artist) -> tuple[float, float]:
    """Width and height (inches) of a figure-level artist (a legend), from the figure's Agg renderer."""
    bb = artist.get_window_extent(fig.canvas.get_renderer())
    return bb.width / fig.dpi, bb.height / fig.dpi


def place_grid(
    fig,
    nrows: int,
    ncols: int,
    *,
    left: float = _LEFT,
    right: float = _RIGHT,
    top: float = _TOP,
    bottom: float = _BOTTOM,
    hspace: float = 0.3,
    wspace: float = 0.95,
) -> None:
    """Place the figure's subplot grid with margins and gaps given in inches (kept on the figure for
    :func:`finish_layout`, which may widen ``left`` and ``wspace``, and :func:`legend_right`)."""
    fig._unimarch_grid = {
        "nrows": nrows,
        "ncols": ncols,
        "left": left,
        "right": right,
        "top": top,
        "bottom": bottom,
        "hspace": hspace,
        "wspace": wspace,
    }
    _apply_grid(fig, fig._unimarch_grid)


def _apply_grid(fig, g: dict) -> None:
    W, H = fig.get_size_inches()
    aw = (W - g["left"] - g["right"] - (g["ncols"] - 1) * g["wspace"]) / g["ncols"]
    ah = (H - g["top"] - g["bottom"] - (g["nrows"] - 1) * g["hspace"]) / g["nrows"]
    fig.subplots_adjust(
        left=g["left"] / W,
        right=1 - g["right"] / W,
        bottom=g["bottom"] / H,
        top=1 - g["top"] / H,
        wspace=g["wspace"] / aw,
        hspace=g["hspace"] / ah,
    )


def legend_right(fig, handles, labels, **kw):
    """A figure legend at the top right, in as many columns as its height needs (up to 4), with the
    grid's right margin widened to hold it."""
    g = fig._unimarch_grid
    W, H = fig.get_size_inches()
    room = H - g["top"] - g["bottom"]
    for ncols in range(1, 5):
        legend = fig.legend(
            handles, labels, loc="upper right", bbox_to_anchor=(1 - 0.1 / W, 1 - g["top"] / H), ncols=ncols, **kw
        )
        width, height = size_inches(fig, legend)
        if height <= room or ncols == 4:
            break
        legend.remove()
    g["right"] = max(g["right"], width + 0.3)
    g["legend"] = legend  # for colorbar_right
    _apply_grid(fig, g)
    return legend


_CBAR_GAP, _CBAR_THICK = 0.3, 0.13  # inches: grid to a vertical colour bar | a bar's thickness


def colorbar_right(fig, colors: Sequence, label: str = "robot"):
    """A colour bar of the robots' colours (one band per robot, ticked ``R1`` to ``Rn``) in the right margin:
    horizontal under the figure legend at the top right when there is one (:func:`legend_right`), else
    vertical at the top of the margin, which is widened to hold it. Call it after :func:`legend_right`
    and before :func:`finish_layout`. Returns the colour bar."""
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.ticker import FuncFormatter, MaxNLocator

    g = fig._unimarch_grid
    W, H = fig.get_size_inches()
    n = len(colors)
    sm = ScalarMappable(norm=BoundaryNorm(np.arange(0.5, n + 1.5), n), cmap=ListedColormap(list(colors)))
    if g.get("legend") is not None:
        lw, lh = size_inches(fig, g["legend"])
        width = max(lw - 0.2, 1.6)
        g["right"] = max(g["right"], width + 0.4)
        y0 = H - g["top"] - lh - 0.25 - _CBAR_THICK
        box, orientation = ((W - 0.2 - width) / W, y0 / H, width / W, _CBAR_THICK / H), "horizontal"
    else:
        height = min(H - g["top"] - g["bottom"], 3.0)
        g["right"] = max(g["right"], _CBAR_GAP + _CBAR_THICK + 0.95)  # bar, tick labels ("R100"), label
        x0 = W - g["right"] + _CBAR_GAP
        box, orientation = (x0 / W, 1 - (g["top"] + height) / H, _CBAR_THICK / W, height / H), "vertical"
    _apply_grid(fig, g)
    bar = fig.colorbar(sm, cax=fig.add_axes(box), orientation=orientation)
    bins, gap = (4, n / 6) if orientation == "horizontal" else (6, n / 10)
    inner = [v for v in MaxNLocator(nbins=bins, integer=True).tick_values(1, n) if v - 1 >= gap and n - v >= gap]
    bar.set_ticks([1, *inner, n])  # the first and the last robot always named
    bar.formatter = FuncFormatter(lambda v, _pos: f"R{int(round(v))}")
    bar.update_ticks()
    bar.minorticks_off()
    bar.set_label(label, fontsize=8.5)
    return bar


def eta4_legend(fig, extra: Sequence = ()) -> None:
    """The eta4 shading key (and ``extra`` entries) under the axes; places the grid around it."""
    from matplotlib.patches import Patch

    handles = [Patch(facecolor=ETA4_COLOR, alpha=0.35, label=ETA4_LABEL), *extra]
    anchor = (0.5, 0.04 / fig.get_figheight())
    legend = fig.legend(handles=handles, loc="lower center", bbox_to_anchor=anchor, ncols=len(handles), frameon=False)
    if size_inches(fig, legend)[0] > fig.get_figwidth() - 0.2:  # too wide for one row: one entry per row
        legend.remove()
        legend = fig.legend(handles=handles, loc="lower center", bbox_to_anchor=anchor, frameon=False)
    nrows, ncols = fig.axes[0].get_gridspec().get_geometry()
    place_grid(fig, nrows, ncols, bottom=_BOTTOM + size_inches(fig, legend)[1] + 0.05, top=_TOP + 0.1)


def _ytick_label_width(ax, renderer) -> float:
    """Width (inches) of the widest y tick label the axes will draw at its current limits (text only)."""
    import matplotlib
    from matplotlib.font_manager import FontProperties

    prop = FontProperties(size=matplotlib.rcParams["ytick.labelsize"])
    lo, hi = sorted(ax.get_ylim())
    widest = 0.0
    for locator, formatter in (
        (ax.yaxis.get_major_locator(), ax.yaxis.get_major_formatter()),
        (ax.yaxis.get_minor_locator(), ax.yaxis.get_minor_formatter()),
    ):
        locs = [v for v in locator() if lo <= v <= hi]
        for text in formatter.format_ticks(locs) if locs else ():
            if text:
                widest = max(widest, renderer.get_text_width_height_descent(text, prop, ismath=False)[0])
    return widest / ax.get_figure().dpi


def finish_layout(fig) -> None:
    """After the data are in: widen the left margin and the column gaps to the widest y tick labels and
    put every y label just beside its tick labels; x labels at a fixed distance. Placing the labels here
    also spares matplotlib doing it at every draw (~10 % of the drawing time)."""
    from matplotlib.transforms import offset_copy

    g = getattr(fig, "_unimarch_grid", None)
    if g is None:
        return
    renderer = fig.canvas.get_renderer()
    for ax in fig.axes:  # equal-aspect axes widen their limits to the box; measure at those limits
        if ax.get_aspect() != "auto":
            ax.apply_aspect()
    need = [0.0] * g["ncols"]
    gaps = {}
    for ax in fig.axes:
        if ax.get_subplotspec() is None:  # not in the grid
            continue
        gaps[ax] = _ytick_label_width(ax, renderer) + _TICK_TO_TEXT + 0.04
        col = ax.get_subplotspec().colspan.start
        need[col] = max(need[col], gaps[ax] + _LABEL_ROOM)
    g["left"] = max(g["left"], need[0] + 0.05)
    if g["ncols"] > 1:
        g["wspace"] = max(g["wspace"], max(need[1:]) + 0.1)
    _apply_grid(fig, g)
    for ax, gap in gaps.items():
        ax.yaxis.set_label_coords(0.0, 0.5, transform=offset_copy(ax.transAxes, fig, x=-gap, y=0.0, units="inches"))
        ax.xaxis.set_label_coords(
            0.5, 0.0, transform=offset_copy(ax.transAxes, fig, x=0.0, y=-_XLABEL_GAP, units="inches")
        )


def time_axis(ax) -> None:
    """Label the (shared) time axis; ticks on 1-2-5 steps (0, 5, ..., 20 s for the paper's runs): every
    tick is a few artists that each draw lays out, and per-robot figures have many axes."""
    from matplotlib.ticker import MaxNLocator

    ax.xaxis.set_major_locator(MaxNLocator(nbins=6, steps=[1, 2, 5, 10]))
    ax.set_xlabel("time t (s)")


def suptitle(fig, text: str) -> None:
    """Figure title in the top margin (a figure text: no per-axes title positioning at draw time)."""
    fig.suptitle(text, y=1 - 0.12 / fig.get_figheight(), va="top", fontsize=10.5)


def panel_label(ax, text: str) -> None:
    """A panel's name above its top-right corner (an explicit position skips matplotlib's automatic title
    placement, which lays out the y axis once per title and draw; the right side keeps clear of a y offset
    text, which matplotlib puts at the top left)."""
    ax.set_title(text, loc="right", y=1.0, pad=3, fontsize=9)
