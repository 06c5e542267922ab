"""Figures of ``unimarch compare``: the laws' formation errors and orientation disagreements overlaid.

Each law is one colour: its nominal run (one run) or the median over the runs with the 5-95 % band (several).
The series come as plain arrays (``t`` and one row per run), so the figures need no simulation results.
"""

from __future__ import annotations

import numpy as np

from .layout import finish_layout, place_grid, suptitle, time_axis
from .style import pyplot, set_log_scale

__all__ = ["fig_compare_errors", "fig_compare_orientation", "LAW_COLORS"]

#: One colour per law, the paper's laws first.
LAW_COLORS = {"eta1": "#1f77b4", "eta2": "#d62728", "eta3": "#2ca02c", "frontpoint": "#9467bd", "tracking": "#8c564b"}
_STYLES = {"eta1": "-", "eta2": "--", "eta3": "-.", "frontpoint": "-", "tracking": ":"}


def _draw(ax, t: np.ndarray, runs: np.ndarray, law: str, *, log: bool, gid: str) -> None:
    color = LAW_COLORS.get(law, "#444444")
    runs = np.atleast_2d(runs)
    floor = 1e-9
    if runs.shape[0] == 1:
        y = runs[0]
        ax.plot(
            t,
            np.maximum(y, floor) if log else y,
            color=color,
            linestyle=_STYLES.get(law, "-"),
            linewidth=1.3,
            label=law,
            gid=gid,
        )
        return
    with np.errstate(invalid="ignore"):
        mid = np.nanmedian(runs, axis=0)
        lo, hi = np.nanpercentile(runs, 5, axis=0), np.nanpercentile(runs, 95, axis=0)
    if log:
        mid, lo, hi = (np.maximum(a, floor) for a in (mid, lo, hi))
    ax.fill_between(t, lo, hi, color=color, alpha=0.18, linewidth=0)
    ax.plot(t, mid, color=color, linestyle=_STYLES.get(law, "-"), linewidth=1.3, label=f"{law} (median)", gid=gid)


def _figure(
    series: dict[str, tuple[np.ndarray, np.ndarray]], ylabel: str, title: str, prefix: str, *, log_floor_label: str
):
    plt = pyplot()
    fig, (ax, axl) = plt.subplots(2, 1, figsize=(7.6, 6.2), sharex=True)
    place_grid(fig, 2, 1, hspace=0.25)
    for law, (t, runs) in series.items():
        _draw(ax, t, runs, law, log=False, gid=f"{prefix}-{law}")
        _draw(axl, t, runs, law, log=True, gid=f"log-{prefix}-{law}")
        ax.set_xlim(t[0], t[-1])
    ax.set_ylabel(ylabel)
    axl.set_ylabel(f"{ylabel}, log scale")
    set_log_scale(axl)
    time_axis(axl)
    ax.legend(loc="upper right", title=log_floor_label)
    suptitle(fig, title)
    finish_layout(fig)
    return fig


def fig_compare_errors(series: dict[str, tuple[np.ndarray, np.ndarray]], *, runs: int, title: str = ""):
    """``sqrt(sum_i ||e_i||^2)`` (eq. 6, midpoints) over time per law, linear and log.

    Parameters
    ----------
    series : dict
        ``law -> (t (T,), values (runs, T))``.
    runs : int
        Runs per law (the legend says whether the lines are medians).
    title : str
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        Lines with gids ``"error-<law>"`` / ``"log-error-<law>"``.
    """
    what = "one run per law" if runs == 1 else f"median and 5-95 % band of {runs} runs"
    return _figure(series, "√(Σᵢ ‖eᵢ‖²) (m)", title or "Formation error by law", "error", log_floor_label=what)


def fig_compare_orientation(series: dict[str, tuple[np.ndarray, np.ndarray]], *, runs: int, title: str = ""):
    """The orientation disagreement ``max_ij |theta_i - theta_j|`` (wrapped) over time per law.

    Parameters
    ----------
    series : dict
        ``law -> (t (T,), values (runs, T))``, radians.
    runs : int
        Runs per law.
    title : str
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        Lines with gids ``"orientation-<law>"`` / ``"log-orientation-<law>"``.
    """
    what = "one run per law" if runs == 1 else f"median and 5-95 % band of {runs} runs"
    return _figure(
        series, "maxᵢⱼ |θᵢ − θⱼ| (rad)", title or "Orientation disagreement by law", "orientation", log_floor_label=what
    )
