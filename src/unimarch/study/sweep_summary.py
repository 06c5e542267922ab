"""A finished sweep's summary: per-grid-point statistics (``summary.json``, ``summary.csv``) and the figures."""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

import numpy as np

from ..atomic import write_text_atomic
from .sweep_plan import SweepPlan

__all__ = ["summarize", "write_figures"]


def summarize(plan: SweepPlan, out: Path, *, figures: bool = True) -> dict:
    """Per-grid-point statistics (``summary.json``, ``summary.csv``) and the figures."""
    import pyarrow.parquet as pq

    out = Path(out)
    cols = ["grid_index", "J_integral", "final_formation_error", "time_in_eta4", "peak_abs_w", "converged"]
    names = set(pq.read_schema(out / "runs.parquet").names)
    proximity = ("min_distance", "time_in_contact", "first_contact_t")
    cols += [c for c in proximity if c in names]  # format 2 on
    table = pq.read_table(out / "runs.parquet", columns=cols)
    # nulls (no closest pair: one robot; no radius; no contact) as nan
    data = {
        c: np.asarray(table.column(c).to_numpy(zero_copy_only=False), dtype=float if c in proximity else None)
        for c in cols
    }
    assessed = "time_in_contact" in data and bool(np.any(np.isfinite(data["time_in_contact"])))  # a radius
    grid = data["grid_index"].astype(int)
    rows = []
    for g in range(plan.grid_size):
        sel = grid == g
        J = data["J_integral"][sel]
        row = {
            "grid_index": g,
            **plan.grid_point(g),
            "runs": int(sel.sum()),
            "converged_fraction": float(np.mean(data["converged"][sel])) if sel.any() else math.nan,
        }
        for name in ("J_integral", "final_formation_error", "time_in_eta4", "peak_abs_w"):
            x = data[name][sel]
            x = x[np.isfinite(x)]
            row[f"{name}_median"] = float(np.median(x)) if x.size else math.nan
            row[f"{name}_mean"] = float(np.mean(x)) if x.size else math.nan
        if "min_distance" in data:  # the closest two robots came over the runs, and how many runs touched
            d = data["min_distance"][sel]
            d = d[np.isfinite(d)]
            row["min_distance_min"] = float(np.min(d)) if d.size else math.nan
            row["min_distance_median"] = float(np.median(d)) if d.size else math.nan
        if assessed:
            row["touching_fraction"] = (
                float(np.mean(np.isfinite(data["first_contact_t"][sel]))) if sel.any() else math.nan
            )
        finite = J[np.isfinite(J)]
        row["J_integral_std"] = float(np.std(finite)) if finite.size else math.nan
        row["J_integral_p05"] = float(np.percentile(finite, 5)) if finite.size else math.nan
        row["J_integral_p95"] = float(np.percentile(finite, 95)) if finite.size else math.nan
        rows.append(row)
    summary = {
        "runs": int(grid.size),
        "grid_size": plan.grid_size,
        "replicates": plan.runs,
        "converged_fraction": float(np.mean(data["converged"])),
        "diverged": int(np.sum(~np.isfinite(data["J_integral"]))),
        **({"touching_runs": int(np.sum(np.isfinite(data["first_contact_t"])))} if assessed else {}),
        "varied": [v.key for v in plan.varies],
        "grid": rows,
    }
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=2, allow_nan=True) + "\n")
    keys = list(rows[0].keys())
    buffer = io.StringIO()  # csv quotes a swept string value holding a comma, a quote or a newline
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(keys)
    writer.writerows([r[k] for k in keys] for r in rows)
    write_text_atomic(out / "summary.csv", buffer.getvalue())
    if figures:
        summary["figures"] = write_figures(plan, out, data, rows)
    return summary


def write_figures(plan: SweepPlan, out: Path, data: dict, rows: list[dict]) -> list[str]:
    """Histograms, J against a swept parameter, a heat map for two; returns the file names.

    Drawn by :func:`unimarch.viz.sweep_figures.write_sweep_figures` (only viz/ imports matplotlib).
    """
    from ..viz.sweep_figures import write_sweep_figures

    return write_sweep_figures(plan, out, data, rows)
