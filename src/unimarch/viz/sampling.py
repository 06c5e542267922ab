"""J of a sampled-data loop against its control period, beside rk4 (the reproduction's Sec. 4.3 study)."""

from __future__ import annotations

import numpy as np

from .layout import finish_layout, suptitle
from .style import pyplot

__all__ = ["fig_control_period"]


def fig_control_period(sensitivity: dict, *, title: str | None = None):
    """J_integral against the control period (log scale), rk4's J as a line, each point labelled ``|w| T``.

    Parameters
    ----------
    sensitivity : dict
        :func:`unimarch.study.reproduce.control_period_sensitivity`'s ``{"rk4": ..., "rows": [...]}``.
    title : str, optional
        Default: the Sec. 4.3 set-up's.

    Returns
    -------
    matplotlib.figure.Figure
        Line gids ``"sampled-J"`` and ``"rk4-J"``.
    """
    plt = pyplot()
    rows = sorted(sensitivity["rows"], key=lambda r: r["control_period"])
    T = np.array([r["control_period"] for r in rows]) * 1e3
    J = np.array([r["J_integral"] for r in rows])
    j_rk4 = sensitivity["rk4"]["J_integral"]
    fig, ax = plt.subplots(figsize=(7.2, 4.2))
    ax.plot(T, J, marker="o", color="#d62728", linewidth=1.4, gid="sampled-J", label="sampled data, zero-order hold")
    ax.axhline(
        j_rk4,
        color="#1f77b4",
        linestyle="--",
        linewidth=1.2,
        gid="rk4-J",
        label=f"rk4, dt = {sensitivity['rk4']['dt'] * 1e3:g} ms: J = {j_rk4:.4f}",
    )
    for r, t, j in zip(rows, T, J, strict=True):
        ax.annotate(
            f"{100 * r['relative_to_rk4']:+.0f} %\n|w|T = {r['peak_rotation_per_period']:.2g} rad",
            (t, j),
            textcoords="offset points",
            xytext=(0, 8),
            ha="center",
            va="bottom",
            fontsize=7.5,
        )
    ax.set_xscale("log")
    ax.set_xticks(T, [f"{t:g}" for t in T])
    ax.minorticks_off()
    ax.set_xlabel("control period T (ms)")
    ax.set_ylabel("J_integral = ∫ √(Σᵢ ‖eᵢ‖²) dt (m·s)")
    top = max(float(J.max()), j_rk4)
    ax.set_ylim(0.0, 1.3 * top)
    ax.legend(loc="lower right")
    suptitle(
        fig,
        title or "Sec. 4.3 set-up (η₂): J against the control period; beyond |w| T ≈ 1 rad the hold changes the loop",
    )
    finish_layout(fig)
    return fig
