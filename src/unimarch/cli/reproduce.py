"""``unimarch reproduce``: the paper's Section 4 from one command."""

from __future__ import annotations

from pathlib import Path

import click

from .common import quiet, status

__all__ = ["reproduce"]


@click.command()
@click.option("--out", type=click.Path(file_okay=False), default="results/reproduction", show_default=True)
@click.option("--force", is_flag=True, help="Replace the output directory if it exists.")
@click.option("--json", "as_json", is_flag=True, help="Print reproduction.json to stdout.")
@click.option("--no-plots", is_flag=True, help="Skip figures and animations (report.html is still written).")
@click.option("--no-animate", is_flag=True, help="Skip the animations.")
@click.option("--formats", metavar="png,svg,pdf", help="Figure file formats, comma-separated (default png).")
@click.option(
    "--physics",
    is_flag=True,
    help="Also run Sec. 4.3 on MuJoCo robots with assumed YSR-A parameters: Fig. 8 'simulation vs "
    "physics simulation' (needs unimarch[physics]).",
)
def reproduce(out, force, as_json, no_plots, no_animate, formats, physics):
    """Reproduce the paper's Section 4 (4.1-4.3): reproduction.json, REPORT.md, the paper's figures, report.html."""
    from ..study.output import atomic_directory, check_target, dumps
    from ..study.render import parse_formats, render_reproduction
    from ..study.reproduce import reproduce as run_reproduction
    from ..study.reproduce import write_reproduction

    formats = parse_formats(formats) or ("png",)
    target = Path(out)
    check_target(target, force)
    if physics:  # before any work: the extra is there
        from ..extras import require

        require("mujoco", "unimarch reproduce --physics")
    rep, runs = run_reproduction(progress=quiet if as_json else status, physics=physics)
    with atomic_directory(target, force=force) as tmp:
        write_reproduction(tmp, rep, runs)
        render_reproduction(
            tmp,
            {k: v[1] for k, v in runs.items()},
            runs["sec_4_3"][0].robot,
            plots=not no_plots,
            formats=formats,
            animate=not no_animate,
            progress=not as_json,
            say=quiet if as_json else status,
        )
    if as_json:
        click.echo(dumps(rep), nl=False)
        return
    click.echo("Sec. 4.2, J for t_f = 20 s        ours (no 1/t_f)   paper    deviation")
    for law, e in rep["sec_4_2"].items():
        click.echo(
            f"  {law}                             {e['J_integral']:.4f}          {e['J_paper']:.4f}   "
            f"{100 * e['relative_deviation']:+.1f} %"
        )
    e = rep["sec_4_3"]
    above = 100 * (e["J_integral"] / e["J_rk4"] - 1)
    click.echo(
        f"Sec. 4.3 (eta2, 20 ms): J_integral = {e['J_integral']:.4f} ({above:+.0f} % "
        f"against rk4's {e['J_rk4']:.4f}), final error = {e['final_formation_error']:.3g} m"
    )
    click.echo(
        "  J against the control period: "
        + ", ".join(f"{r['control_period'] * 1e3:g} ms {r['J_integral']:.4f}" for r in e["control_period"]["rows"])
        + f"; rk4 {e['J_rk4']:.4f} (REPORT.md)"
    )
    for line in e.get("warnings", []):
        click.echo(f"warning: Sec. 4.3: {line}", err=True)
    if "sec_4_3_physics" in rep:
        p = rep["sec_4_3_physics"]
        click.echo(
            f"Sec. 4.3 on MuJoCo robots (assumed YSR-A parameters, not the paper's experiment): J_integral = "
            f"{p['J_integral']:.4f} (kinematic {p['kinematic_J_integral']:.4f}), final error = "
            f"{p['final_formation_error']:.3g} m"
        )
    click.echo(f"wrote {target}/reproduction.json, {target}/REPORT.md and {target}/report.html")
