"""``unimarch plot RUN_DIR``: redraw a run's figures and report from its result.npz."""

from __future__ import annotations

import click

from .common import status

__all__ = ["plot"]


@click.command()
@click.argument("run_dir", metavar="RUN_DIR")
@click.option(
    "--formats",
    metavar="png,svg,pdf",
    help="Figure file formats, comma-separated (default: the run's [output] formats, and any format "
    "its figures already have).",
)
def plot(run_dir, formats):
    """Redraw the figures and report.html of RUN_DIR from its result.npz (no simulation).

    RUN_DIR is a directory written by `unimarch run` or `unimarch reproduce`."""
    from ..study.render import (
        open_run_directory,
        parse_formats,
        read_result,
        read_saved_scenario,
        redraw_formats,
        render_reproduction,
        render_run,
        reproduction_results,
        robot_from_scenario,
    )

    asked = parse_formats(formats)
    path, is_repro = open_run_directory(run_dir)
    formats = redraw_formats(path, asked, reproduction=is_repro)
    if is_repro:
        results, robot43 = reproduction_results(path)
        render_reproduction(path, results, robot43, formats=formats, animate=False, say=status)
    else:
        result = read_result(path / "result.npz")
        render_run(path, result, robot_from_scenario(read_saved_scenario(path)), formats=formats, say=status)
    click.echo(f"wrote figures and {path}/report.html")
