"""The look shared by every figure: matplotlib's settings, robot colours and names, Unicode symbols.

matplotlib is imported only inside :func:`subplots`, :func:`pyplot` and the tick helpers (importing this module is
cheap); the static figures are ``Figure`` objects on the Agg canvas, without pyplot.
The figures write symbols in plain Unicode (u₁, ‖e₂‖, η₄, m/s², 10⁻³), not mathtext: matplotlib parses
every mathtext string once per resolution, which was about a fifth of the drawing time of a run's figures.

Wheel speeds need the robot geometry (wheel radius r, axle length L). A scenario's ``[robot]`` table gives
it; otherwise :data:`DEFAULT_ROBOT` is used. **The paper does not give the YSR-A's geometry**: the default
(the robot preset ``ysr-a-assumed``, r = 0.025 m, L = 0.07 m, within the 7.5 cm MiroSot cube) is an
assumption, and the figures say so.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..model.formation import paper_number
from ..model.unicycle import DifferentialDrive

if TYPE_CHECKING:
    from ..sim.result import SimulationResult

__all__ = [
    "DEFAULT_ROBOT",
    "DPI",
    "ETA4_COLOR",
    "ETA4_LABEL",
    "MANY_ROBOTS",
    "many_robots",
    "RC_SETTINGS",
    "forget",
    "forget_prepared",
    "prepare_subplots",
    "pyplot",
    "robot_colors",
    "robot_label",
    "set_log_scale",
    "sub",
    "subplots",
]


def _default_robot() -> DifferentialDrive:
    """The package's one assumed YSR-A geometry (the robot preset), without its radius."""
    from ..sim.testbed import robot_preset

    p = robot_preset("ysr-a-assumed")
    return DifferentialDrive(wheel_radius=p.wheel_radius, axle_length=p.axle_length)


#: Assumed geometry for wheel speeds when a scenario has no ``[robot]`` table (not given in the paper):
#: the robot preset ``ysr-a-assumed`` (r = 0.025 m, L = 0.07 m).
DEFAULT_ROBOT = _default_robot()

#: Marks a robot in eta4 (eq. 15) everywhere: shading, glyph outlines, animation bodies.
ETA4_COLOR = "#f4a259"
ETA4_LABEL = "in η₄ (orientation law)"
#: Resolution of the run and reproduction figures (PNG pixels per inch).
DPI = 110


#: matplotlib's settings of every figure (dpi, grid, fonts, SVG text)
RC_SETTINGS = {
    "figure.dpi": DPI,
    "savefig.dpi": DPI,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "font.size": 9.5,
    "axes.titlesize": 10.5,
    "legend.fontsize": 8.5,
    "legend.framealpha": 0.9,
    "svg.fonttype": "none",
    "axes.spines.top": False,
    "axes.spines.right": False,
}

#: keyword arguments of :func:`subplots` that go to the Figure (the rest go to ``Figure.subplots``)
_FIGURE_KEYWORDS = ("figsize", "dpi", "layout", "facecolor")


def _apply_settings() -> None:
    import matplotlib

    matplotlib.rcParams.update(RC_SETTINGS)


#: figures made ahead by :func:`prepare_subplots`, by the arguments of their :func:`subplots` call
_PREPARED: dict[str, list] = {}


def _subplots_key(args: tuple, kwargs: dict) -> str:
    return repr((args, sorted(kwargs.items())))


def prepare_subplots(calls, ticks: int = 0) -> None:
    """Make the figures of ``calls`` (``(args, kwargs)`` of :func:`subplots` calls) now; a later
    :func:`subplots` call with the same arguments returns one of them instead of making it. What the
    warm figure worker does while the simulation runs (:class:`~unimarch.viz.files.FigureWorkers`): a
    figure and its axes are the same made early as made when drawn (the figure settings are applied at
    both times; nothing else changes the rcParams in that process).

    ``ticks``: also make that many major ticks on each axis (matplotlib makes a tick per tick location
    when it first draws the axes, copying the first tick's properties; a draw uses as many as it has
    locations, so ticks made ahead that are not needed are not drawn)."""
    for args, kwargs in calls:
        made = _new_subplots(*args, **kwargs)
        for ax in made[0].axes if ticks > 0 else ():
            ax.xaxis.get_major_ticks(ticks)
            ax.yaxis.get_major_ticks(ticks)
        _PREPARED.setdefault(_subplots_key(tuple(args), dict(kwargs)), []).append(made)


def forget_prepared() -> int:
    """Drop the figures made by :func:`prepare_subplots` and not used; returns how many there were."""
    count = sum(len(v) for v in _PREPARED.values())
    _PREPARED.clear()
    return count


def subplots(*args, **kwargs):
    """``(fig, axes)`` as ``pyplot.subplots`` returns them, with the figures' settings, but a
    ``matplotlib.figure.Figure`` on the Agg canvas: pyplot (its backend machinery, the figure manager)
    is not imported and the figure needs no closing. A figure made ahead with the same arguments
    (:func:`prepare_subplots`) is returned if there is one."""
    if _PREPARED:
        ready = _PREPARED.get(_subplots_key(args, kwargs))
        if ready:
            return ready.pop()
    return _new_subplots(*args, **kwargs)


def _new_subplots(*args, **kwargs):
    _apply_settings()
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(**{k: kwargs.pop(k) for k in _FIGURE_KEYWORDS if k in kwargs})
    FigureCanvasAgg(fig)
    return fig, fig.subplots(*args, **kwargs)


def forget(fig) -> None:
    """Release ``fig``: pyplot's figures are closed (only where pyplot is loaded: the others need nothing)."""
    import sys

    plt = sys.modules.get("matplotlib.pyplot")
    if plt is not None:
        plt.close(fig)


def pyplot():
    """``matplotlib.pyplot`` on the Agg backend with the figures' settings (the animation's window-less
    figures; the static figures use :func:`subplots`)."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    _apply_settings()
    return plt


_SUBSCRIPTS = str.maketrans("0123456789", "₀₁₂₃₄₅₆₇₈₉")
_SUPERSCRIPTS = str.maketrans("0123456789-\u2212", "⁰¹²³⁴⁵⁶⁷⁸⁹⁻⁻")


def sub(text) -> str:
    """Digits as Unicode subscripts: ``sub(12) == "₁₂"`` (see the module docstring for why not mathtext)."""
    return str(text).translate(_SUBSCRIPTS)


def _log_tick_formatter():
    """matplotlib's log-axis labels with the mathtext ``$\\mathdefault{10^{-3}}$`` written as ``10⁻³``."""
    import re

    from matplotlib.ticker import LogFormatterSciNotation

    power = re.compile(r"^\$\\mathdefault\{(?:(.+?)\\times)?10\^\{(.+?)\}\}\$$")
    plain = re.compile(r"^\$\\mathdefault\{(.*)\}\$$")

    class UnicodeLogFormatter(LogFormatterSciNotation):
        def __call__(self, x, pos=None):
            text = super().__call__(x, pos)
            m = power.match(text)
            if m:
                coeff, exp = m.groups()
                return (f"{coeff}×" if coeff else "") + "10" + exp.replace("\\!", "").translate(_SUPERSCRIPTS)
            m = plain.match(text)
            return m.group(1) if m else text

    return UnicodeLogFormatter(labelOnlyBase=False)  # matplotlib's defaults for both major and minor


def set_log_scale(ax) -> None:
    """Log y axis with plain-Unicode tick labels (see :func:`sub`); call it after plotting: over more than
    four decades of data there are no minor ticks (marks there are clutter, and every tick is a few
    artists to lay out and draw)."""
    from matplotlib.ticker import NullLocator

    ax.set_yscale("log")
    ax.yaxis.set_major_formatter(_log_tick_formatter())
    ax.yaxis.set_minor_formatter(_log_tick_formatter())
    lo, hi = ax.dataLim.intervaly
    if lo > 0 and hi > 1e4 * lo:
        ax.yaxis.set_minor_locator(NullLocator())


def robot_label(result: SimulationResult, k: int) -> str:
    """``"R2"``, or ``"R3 (leader)"`` for the leader."""
    lead = " (leader)" if k == result.formation.leader else ""
    return f"R{paper_number(k)}{lead}"


_PALETTE = ("#1f77b4", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf")

#: Up to this many robots each has its own colour (tab10 without orange, which marks eta4) and its own
#: legend entry; with more, the colours run along a colormap in robot order and a colour bar replaces the
#: per-robot legend entries (ten default colours would repeat, and the legend would outgrow the figure).
MANY_ROBOTS = len(_PALETTE)


def many_robots(n: int) -> bool:
    """More robots than :data:`MANY_ROBOTS`: colours from a colormap, a colour bar instead of a legend."""
    return n > MANY_ROBOTS


def robot_colors(n: int) -> list:
    """One colour per robot, all different: tab10 without orange (eta4's colour) for up to
    :data:`MANY_ROBOTS` robots, else viridis in robot order (R1 dark blue .. Rn green-yellow; its lightest
    yellows are left out, they vanish on white)."""
    if not many_robots(n):
        return list(_PALETTE[:n])
    from matplotlib import colormaps
    from matplotlib.colors import to_hex

    cmap = colormaps["viridis"]
    return [to_hex(cmap(0.88 * k / (n - 1))) for k in range(n)]
