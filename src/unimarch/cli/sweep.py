"""``unimarch sweep``: Monte-Carlo runs and parameter grids (see :mod:`unimarch.study.sweep`)."""

from __future__ import annotations

from pathlib import Path

import click

from .common import load_scenario_option

__all__ = ["sweep"]


@click.command()
@click.argument("scenario", metavar="SCENARIO")
@click.option(
    "--vary",
    "varies",
    multiple=True,
    metavar="KEY=SPEC",
    help="Grid axis: KEY=START:STOP:NUM, KEY=START:STOP:NUM:log or KEY=V1,V2,... (repeatable; "
    "the grid is their product), e.g. --vary controller.k0=1:10:10.",
)
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE", help="Fixed override (repeatable).")
@click.option("--runs", type=int, default=1, show_default=True, help="Monte-Carlo runs per grid point.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the per-run random streams.")
@click.option(
    "--perturb-xy",
    type=float,
    default=None,
    help="Std. dev. of the Gaussian perturbation of each robot's x and y (m); default 0.02 with --runs > 1, "
    "else 0 (a plain grid runs the scenario's own initial state).",
)
@click.option(
    "--perturb-theta",
    type=float,
    default=None,
    help="Std. dev. of the perturbation of each robot's heading (rad); default 0.05 with --runs > 1, else 0.",
)
@click.option(
    "--perturb-xi",
    type=float,
    default=None,
    help="Std. dev. of the perturbation of each robot's speed xi (m/s); default 0.",
)
@click.option(
    "--method",
    type=click.Choice(["rk4", "sampled", "continuous", "physics", "scenario"]),
    default="rk4",
    show_default=True,
    help="Simulation method for every run; 'scenario' keeps the file's.",
)
@click.option("--engine", type=click.Choice(["auto", "numpy", "numba"]), default="auto", show_default=True)
@click.option("--chunk-size", type=int, default=512, show_default=True, help="Runs per batch / Dask task.")
@click.option(
    "--converged-tol",
    type=float,
    default=0.01,
    show_default=True,
    help="A run has converged when its final formation error is below this (m).",
)
@click.option("--trajectories", is_flag=True, help="Also save every run's trajectory (DIR/trajectories/).")
@click.option(
    "--scheduler", metavar="ADDRESS", help="Run chunks on a Dask distributed scheduler, e.g. tcp://host:8786."
)
@click.option(
    "--out",
    required=True,
    type=click.Path(file_okay=False),
    help="Output directory (resumed if it holds the same sweep).",
)
@click.option("--force", is_flag=True, help="Discard an existing output directory and start afresh.")
@click.option("--no-figures", is_flag=True, help="Skip the figures.")
@click.option("--quiet", is_flag=True, help="No progress bar or table.")
def sweep(
    scenario,
    varies,
    overrides,
    runs,
    seed,
    perturb_xy,
    perturb_theta,
    perturb_xi,
    method,
    engine,
    chunk_size,
    converged_tol,
    trajectories,
    scheduler,
    out,
    force,
    no_figures,
    quiet,
):
    """Run SCENARIO (a file or a preset name) over a grid and/or Monte-Carlo perturbations.

    Per-run metrics stream to DIR/runs.parquet; DIR/summary.json, summary.csv and figures/ follow.
    An interrupted sweep started again with the same arguments skips the finished chunks.
    """
    from ..study.sweep import SweepPlan, check_scheduler_address, parse_vary, run_sweep, scenario_for

    if scheduler is not None:
        scheduler = check_scheduler_address(scheduler)

    is_file = Path(scenario).exists() or scenario.endswith(".toml")
    base = load_scenario_option(scenario if is_file else None, None if is_file else scenario, overrides)
    monte_carlo = runs > 1  # perturb by default only when there are replicates to perturb
    perturb_xy = (0.02 if monte_carlo else 0.0) if perturb_xy is None else perturb_xy
    perturb_theta = (0.05 if monte_carlo else 0.0) if perturb_theta is None else perturb_theta
    perturb_xi = 0.0 if perturb_xi is None else perturb_xi
    plan = SweepPlan(
        base=base.to_dict(),
        varies=tuple(parse_vary(v) for v in varies),
        runs=runs,
        seed=seed,
        perturb={"xy": perturb_xy, "xi": perturb_xi, "theta": perturb_theta},
        method=method,
        engine=engine,
        chunk_size=chunk_size,
        converged_tol=converged_tol,
        trajectories=trajectories,
    )
    for v in plan.varies:  # validate every value of every axis before any work
        for value in v.values:
            base.with_override(v.key, value)
    scenario_for(plan, 0)
    if not quiet:
        grid = " x ".join(f"{v.key}[{len(v.values)}]" for v in plan.varies) or "no grid"
        click.echo(f"  sweep {base.name}: {grid}, {runs} run(s) each = {plan.total} runs, method {method}", err=True)
    summary = run_sweep(plan, out, force=force, scheduler=scheduler, progress=not quiet, figures=not no_figures)
    if quiet:
        return
    _print_summary(summary)
    click.echo(f"wrote {out}/runs.parquet, summary.json, summary.csv" + (", figures/" if not no_figures else ""))


def _print_summary(summary: dict) -> None:
    from rich.console import Console
    from rich.table import Table

    keys = summary["varied"]
    table = Table(
        title=f"{summary['runs']} runs, converged {100 * summary['converged_fraction']:.1f} %, "
        f"diverged {summary['diverged']}"
        + (f", robots touch in {summary['touching_runs']}" if "touching_runs" in summary else "")
    )
    heads = [*keys, "runs", "J median", "J p05-p95", "final err median", "t eta4 median", "|w| peak median", "conv."]
    rows = summary["grid"]
    near = "min_distance_min" in rows[0]
    touch = "touching_fraction" in rows[0]
    heads += (["closest (min)"] if near else []) + (["touch"] if touch else [])
    shown = rows if len(rows) <= 40 else rows[:20] + rows[-20:]
    cells = [
        [
            *[f"{r[k]:.4g}" if isinstance(r[k], float) else str(r[k]) for k in keys],
            str(r["runs"]),
            f"{r['J_integral_median']:.4f}",
            f"{r['J_integral_p05']:.4f}-{r['J_integral_p95']:.4f}",
            f"{r['final_formation_error_median']:.3g}",
            f"{r['time_in_eta4_median']:.3f}",
            f"{r['peak_abs_w_median']:.3g}",
            f"{100 * r['converged_fraction']:.0f} %",
            *([f"{r['min_distance_min']:.3g} m"] if near else []),
            *([f"{100 * r['touching_fraction']:.0f} %"] if touch else []),
        ]
        for r in shown
    ]
    widths = [max(len(h), *(len(row[i]) for row in cells)) for i, h in enumerate(heads)]
    for head, width in zip(heads, widths, strict=True):  # never wrapped or cut: the console widens instead
        table.add_column(head, justify="right", no_wrap=True, min_width=width)
    for row in cells:
        table.add_row(*row)
    import shutil

    needed = sum(w + 3 for w in widths) + 1
    Console(stderr=False, width=max(120, needed, shutil.get_terminal_size().columns)).print(table)
