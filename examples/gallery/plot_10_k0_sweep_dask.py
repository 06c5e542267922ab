"""
A k0 sweep on a local Dask cluster
==================================

:class:`~unimarch.study.sweep.SweepPlan` holds everything that determines a sweep: the base scenario,
the grid (here 5 values of the followers' gain k0) and the Monte-Carlo replicates (8 per value, the
initial positions and headings perturbed with a seeded generator). :func:`~unimarch.study.sweep.run_sweep`
streams the runs to ``runs.parquet``; given a scheduler address it sends the chunks to a Dask cluster
(``unimarch sweep ... --scheduler tcp://host:8786`` on the command line). Here the cluster is local, on the
loopback interface; the runs are compiled metrics-only RK4 batches.
"""

# %%
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import pyarrow.parquet as pq
from distributed import LocalCluster

from unimarch import load_preset
from unimarch.study.sweep import SweepPlan, Vary, run_sweep

base = load_preset("paper-4.1").with_override("simulation.t_final", 8.0)
plan = SweepPlan(base=base.to_dict(), varies=(Vary("controller.k0", (1.0, 2.0, 4.0, 8.0, 16.0)),), runs=8,
                 seed=1, perturb={"xy": 0.02, "xi": 0.0, "theta": 0.05}, method="rk4")
out = Path(tempfile.mkdtemp()) / "k0"
with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, protocol="tcp", host="127.0.0.1",
                  dashboard_address=None) as cluster:
    summary = run_sweep(plan, out, scheduler=cluster.scheduler_address, progress=False, figures=False)
print(f"{summary['runs']} runs, {100 * summary['converged_fraction']:.0f} % converged")
for row in summary["grid"]:
    print(f"k0 = {row['controller.k0']:>4g}: J_integral median {row['J_integral_median']:.4f} m s "
          f"(5-95 %: {row['J_integral_p05']:.4f}-{row['J_integral_p95']:.4f})")

# %%
# J of every run against k0, from ``runs.parquet``.
runs = pq.read_table(out / "runs.parquet", columns=["controller.k0", "J_integral"]).to_pydict()
fig, ax = plt.subplots(figsize=(6, 3.5))
ax.scatter(runs["controller.k0"], runs["J_integral"], s=12, alpha=0.6)
ax.plot([r["controller.k0"] for r in summary["grid"]], [r["J_integral_median"] for r in summary["grid"]],
        "k-", lw=1, label="median")
ax.set_xscale("log", base=2)
ax.set_xlabel("k0 (followers' gain)")
ax.set_ylabel("J_integral (m s)")
ax.legend()
fig.tight_layout()
