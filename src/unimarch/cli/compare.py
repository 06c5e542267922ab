"""``unimarch compare``: the paper's laws and the baselines on one scenario (see :mod:`unimarch.study.compare`)."""

from __future__ import annotations

from pathlib import Path

import click

from .common import load_scenario_option, quiet, status

__all__ = ["compare"]


@click.command()
@click.argument("scenario", metavar="SCENARIO")
@click.option(
    "--laws",
    default="eta1,eta2,eta3,frontpoint,tracking",
    show_default=True,
    help="Comma-separated laws to compare (eta1, eta2, eta3, frontpoint, tracking).",
)
@click.option(
    "--set",
    "overrides",
    multiple=True,
    metavar="KEY=VALUE",
    help="Override a scenario field for every law, e.g. --set controller.lookahead=0.03.",
)
@click.option(
    "--runs",
    type=int,
    default=1,
    show_default=True,
    help="Runs per law: 1 = the scenario's initial state; N > 1 = N perturbed initial states (paired).",
)
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the perturbations.")
@click.option(
    "--perturb-xy", type=float, default=0.02, show_default=True, help="Std. dev. of x, y (m), with --runs > 1."
)
@click.option(
    "--perturb-theta",
    type=float,
    default=0.05,
    show_default=True,
    help="Std. dev. of the headings (rad), with --runs > 1.",
)
@click.option(
    "--perturb-xi", type=float, default=0.0, show_default=True, help="Std. dev. of xi (m/s), with --runs > 1."
)
@click.option(
    "--orientation-tol",
    type=float,
    default=0.05,
    show_default=True,
    help="Orientation settling: the disagreement stays below this (rad).",
)
@click.option("--scheduler", metavar="ADDRESS", help="Run on a Dask distributed scheduler, e.g. tcp://host:8786.")
@click.option("--out", type=click.Path(file_okay=False), help="Output directory (default results/compare-<name>).")
@click.option("--force", is_flag=True, help="Replace the output directory if it exists.")
@click.option("--no-figures", is_flag=True, help="Skip the overlay figures (report.html is still written).")
@click.option("--quiet", "silent", is_flag=True, help="No progress lines.")
def compare(
    scenario,
    laws,
    overrides,
    runs,
    seed,
    perturb_xy,
    perturb_theta,
    perturb_xi,
    orientation_tol,
    scheduler,
    out,
    force,
    no_figures,
    silent,
):
    """Run SCENARIO (a file or a preset name) under several laws; write a table, overlays and report.html."""
    from ..study.compare import ComparePlan, parse_laws, run_compare
    from ..study.output import check_target
    from ..study.sweep import check_scheduler_address

    if scheduler is not None:
        scheduler = check_scheduler_address(scheduler)
    is_file = Path(scenario).exists() or scenario.endswith(".toml")
    base = load_scenario_option(scenario if is_file else None, None if is_file else scenario, overrides)
    perturb = (
        {"xy": perturb_xy, "xi": perturb_xi, "theta": perturb_theta}
        if runs > 1
        else {"xy": 0.0, "xi": 0.0, "theta": 0.0}
    )
    plan = ComparePlan(
        base=base.to_dict(),
        laws=parse_laws(laws),
        runs=runs,
        seed=seed,
        perturb=perturb,
        orientation_tol=orientation_tol,
    )
    target = Path(out) if out else Path("results") / f"compare-{base.name}"
    check_target(target, force)
    say = quiet if silent else status
    say(
        f"compare {base.name}: {', '.join(plan.laws)}, {runs} run(s) each = {plan.total} runs "
        f"({base.simulation.method})"
    )
    result = run_compare(plan, target, force=force, scheduler=scheduler, say=say, figures=not no_figures)
    if not silent:
        for v in result["verdicts"].values():
            click.echo(v["sentence"])
    click.echo(
        f"wrote {target}/ (compare.json, table.csv, runs.csv, report.html"
        + ("" if no_figures else ", errors.png, orientation.png")
        + ")"
    )
