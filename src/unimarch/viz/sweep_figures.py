"""The figures of a sweep (:mod:`unimarch.study.sweep`): distributions of J and of the final error (and of
the closest approach of two robots when the runs record it), J against a swept parameter, a heat map of J
over two. matplotlib's default style (not the run figures')."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np

from .files import atomic_savefig

__all__ = ["fig_histogram", "write_sweep_figures"]

#: Values spanning at least this ratio (largest / smallest positive) get a log axis and log-spaced bins.
LOG_SPAN = 100.0


def write_sweep_figures(plan, out: Path, data: dict, rows: list[dict]) -> list[str]:
    """The figures of a sweep: histograms of J and of the final error, J against the first numeric swept
    parameter, a heat map of J for two; PNG files in ``out/figures``, written atomically.

    ``plan`` is a :class:`~unimarch.study.sweep.SweepPlan`; ``data`` the per-run columns, ``rows`` the
    summary grid. Returns the file names relative to ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..validate import slug  # a swept key names a file: never a path, whatever the plan says

    fig_dir = out / "figures"
    fig_dir.mkdir(exist_ok=True)
    written = []

    def save(fig, name):
        atomic_savefig(fig, fig_dir / name, dpi=120, bbox_inches="tight")
        plt.close(fig)
        written.append(f"figures/{name}")

    for name, label in (("J_integral", "J (integral, m s)"), ("final_formation_error", "final formation error (m)")):
        save(fig_histogram(data[name], label), f"hist_{name}.png")
    if "min_distance" in data:  # runs.parquet written before proximity was recorded has no such column
        save(
            fig_histogram(
                data["min_distance"], "closest approach of two robots (m)", contact_distance=_contact_distance(plan)
            ),
            "hist_min_distance.png",
        )
    numeric = [v for v in plan.varies if all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v.values)]
    if plan.varies and numeric:
        save(_j_against(plt, plan, numeric[0], rows), f"J_vs_{slug(numeric[0].key)}.png")
    if len(numeric) >= 2 and len(plan.varies) == 2:
        a, b = plan.varies
        save(_heatmap(plt, a, b, rows), f"heatmap_J_{slug(a.key)}_{slug(b.key)}.png")
    return written


def _contact_distance(plan) -> float | None:
    """``2 radius`` of the sweep's robots when every run has the same radius (the base scenario's, not
    swept), else None."""
    if any(v.key in ("robot", "robot.radius", "robot.preset") for v in plan.varies):
        return None
    from .contacts import radius_source

    robot = plan.base.get("robot")
    source = radius_source(robot if isinstance(robot, dict) else None)
    return None if source.radius is None else 2.0 * source.radius


def fig_histogram(values: np.ndarray, label: str, *, contact_distance: float | None = None):
    """Histogram of the finite values (diverged runs are counted in the summary, not drawn). When the
    positive values span two decades or more (:data:`LOG_SPAN`; final errors of converged and slow runs
    do), the x axis is logarithmic with log-spaced bins, so the runs do not all fall into the first bin;
    values <= 0 cannot be placed on it and the title says how many there are.

    ``contact_distance`` (closest approaches): a red line at ``2 radius``, and the title counts the runs
    below it (robots touch)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    bins = min(50, max(5, int(np.sqrt(max(x.size, 1)))))
    pos = x[x > 0]
    log = pos.size >= 2 and pos.max() >= LOG_SPAN * pos.min()
    fig, ax = plt.subplots(figsize=(5, 3.5))
    if log:
        ax.hist(pos, bins=np.geomspace(pos.min(), pos.max(), bins + 1), color="C0")
        ax.set_xscale("log")
        rest = x.size - pos.size
        ax.set_title(f"{x.size} runs" + (f" ({rest} at or below 0, not on the log axis)" if rest else ""))
    else:
        ax.hist(x, bins=bins, color="C0")
        ax.set_title(f"{x.size} runs")
    if contact_distance is not None:
        from .contacts import CONTACT_COLOR

        touching = int(np.sum(x < contact_distance))
        ax.axvline(
            contact_distance,
            color=CONTACT_COLOR,
            linewidth=1.5,
            gid="contact-distance",
            label=f"2 × robot radius = {contact_distance:g} m",
        )
        ax.legend(fontsize=8)
        ax.set_title(f"{ax.get_title()}; robots touch in {touching}", fontsize=10)
    ax.set_xlabel(label + (", log scale" if log else ""))
    ax.set_ylabel("runs")
    return fig


def _j_against(plt, plan, v, rows: list[dict]):
    """Median J against the swept parameter ``v``: with its 5-95 % band for one swept parameter, one curve
    per value of the other (up to 8) for two."""
    fig, ax = plt.subplots(figsize=(5, 3.5))
    if len(plan.varies) == 1:
        xs = [r[v.key] for r in rows]
        med = [r["J_integral_median"] for r in rows]
        lo = [r["J_integral_p05"] for r in rows]
        hi = [r["J_integral_p95"] for r in rows]
        ax.plot(xs, med, "o-", label="median")
        if plan.runs > 1:
            ax.fill_between(xs, lo, hi, alpha=0.3, label="5-95 %")
            ax.legend()
    else:
        for other in itertools.islice((w for w in plan.varies if w is not v), 1):
            for val in other.values[:8]:
                sel = [r for r in rows if r[other.key] == val]
                ax.plot(
                    [r[v.key] for r in sel],
                    [r["J_integral_median"] for r in sel],
                    "o-",
                    label=f"{other.key} = {val:g}" if isinstance(val, float) else f"{other.key} = {val}",
                )
            ax.legend(fontsize=7)
    ax.set_xlabel(v.key)
    ax.set_ylabel("J (integral, m s)")
    pert = plan.perturb
    ax.set_title(
        f"J vs {v.key}: {plan.runs} run{'s' if plan.runs > 1 else ''} per point\n"
        f"method {plan.method}; initial state perturbed, sd xy {pert.get('xy', 0):g} m, "
        f"theta {pert.get('theta', 0):g} rad, xi {pert.get('xi', 0):g} m/s",
        fontsize=9,
    )
    return fig


def _heatmap(plt, a, b, rows: list[dict]):
    """Median J over the grid of two swept parameters (``a`` rows, ``b`` columns)."""
    Z = np.array([r["J_integral_median"] for r in rows]).reshape(len(a.values), len(b.values))
    fig, ax = plt.subplots(figsize=(5.5, 4.5))
    im = ax.imshow(
        Z,
        origin="lower",
        aspect="auto",
        extent=(min(b.values), max(b.values), min(a.values), max(a.values)),
    )
    fig.colorbar(im, ax=ax, label="median J (m s)")
    ax.set_xlabel(b.key)
    ax.set_ylabel(a.key)
    return fig
