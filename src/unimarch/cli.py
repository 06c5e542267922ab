"""The ``unimarch`` command line: parse, call the library, print, return an exit code.

Exit codes: 0 success, 2 bad input (one line on stderr, no traceback unless ``--debug``), 1 any other
failure. Output directories are written atomically; an existing one is replaced only with ``--force``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import click

from .errors import InputError, UnimarchError

EXIT_OK, EXIT_FAILURE, EXIT_BAD_INPUT = 0, 1, 2


class _Group(click.Group):
    def invoke(self, ctx):
        debug = "--debug" in sys.argv[1:] or bool(ctx.params.get("debug"))
        try:
            return super().invoke(ctx)
        except (click.exceptions.Exit, click.exceptions.Abort, click.ClickException):
            raise
        except InputError as exc:
            if debug:
                raise
            click.echo(f"error: {exc}", err=True)
            ctx.exit(EXIT_BAD_INPUT)
        except UnimarchError as exc:
            if debug:
                raise
            click.echo(f"error: {exc}", err=True)
            ctx.exit(EXIT_FAILURE)
        except Exception as exc:  # noqa: BLE001 - the CLI's last line of defence
            if debug:
                raise
            click.echo(f"error: internal error: {type(exc).__name__}: {exc} (run with --debug for a traceback)",
                       err=True)
            ctx.exit(EXIT_FAILURE)


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--debug", is_flag=True, help="Show full tracebacks on errors.")
@click.version_option(package_name="unimarch")
def cli(debug: bool) -> None:
    """Formation tracking of unicycle robots (Hernandez-Martinez et al., IJARS 2013)."""


def _status(message: str) -> None:
    click.echo(f"  {message} ...", err=True)


def _parse_set(items: tuple[str, ...]) -> list[tuple[str, object]]:
    import tomllib

    out = []
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise InputError(f"--set expects KEY=VALUE such as controller.k0=4; got {item!r}")
        try:
            value = tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            value = text  # a bare word is a string
        out.append((key.strip(), value))
    return out


def _load(scenario_file: str | None, preset: str | None):
    from .scenario import load_preset, load_scenario

    if scenario_file and preset:
        raise InputError("give either a SCENARIO file or --preset, not both")
    if scenario_file:
        return load_scenario(scenario_file)
    return load_preset(preset or "paper-4.1")


@cli.command()
@click.argument("scenario_file", required=False, metavar="[SCENARIO.toml]")
@click.option("--preset", help="Run a shipped preset (see `unimarch presets`); default paper-4.1.")
@click.option("--law", type=click.Choice(["eta1", "eta2", "eta3"]), help="Override controller.law.")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE",
              help="Override a scenario field, e.g. --set controller.k0=4 (repeatable).")
@click.option("--out", type=click.Path(file_okay=False),
              help="Output directory (default: results/<name>-<law>-<time>).")
@click.option("--force", is_flag=True, help="Replace the output directory if it exists.")
@click.option("--json", "as_json", is_flag=True, help="Print metrics.json to stdout.")
# --- figures / animation / report (issue 3) ---
@click.option("--no-plots", is_flag=True, help="Skip the figures (report.html is still written).")
@click.option("--animate", "animate_", is_flag=True, help="Also write animation.gif (and .mp4).")
@click.option("--fps", type=float, default=None, help="Animation frames per second (default 15).")
@click.option("--duration", type=float, default=None, help="Animation playback length in s (default 10).")
def run(scenario_file, preset, law, overrides, out, force, as_json, no_plots, animate_, fps, duration):
    """Simulate one scenario; write scenario.toml, timeseries.csv, metrics.json, figures and report.html."""
    from .metrics import compute_metrics
    from .output import atomic_directory, check_target, dumps, save_run

    scenario = _load(scenario_file, preset)
    scenario = scenario.with_overrides(_parse_set(overrides) + ([("controller.law", law)] if law else []))
    law_name = str(scenario.controller.law)
    target = Path(out) if out else Path("results") / f"{scenario.name}-{law_name}-{time.strftime('%Y%m%d-%H%M%S')}"
    check_target(target, force)
    from .cli_plots import check_animation_options, figure_workers, render_run  # issue 3

    check_animation_options(fps, duration)
    if not as_json:
        _status(f"simulating {scenario.name} with {law_name} ({scenario.simulation.method}, "
                f"t_f = {scenario.simulation.t_final:g} s)")
    with figure_workers(not no_plots) as workers:  # draw the figures in parallel (warm during the run)
        result = scenario.run()
        metrics = compute_metrics(result, scenario.robot)
        if scenario.testbed is not None:   # testbed realism (issue 5): compare with the ideal run
            from .realistic import testbed_metrics

            metrics["testbed"] = testbed_metrics(result, scenario.ideal().run())
            for side in ("right", "left"):   # realised wheels (compute_metrics pairs realised v, commanded w)
                if f"peak_wheel_speed_{side}" in metrics["testbed"]:
                    metrics[f"peak_wheel_speed_{side}"] = metrics["testbed"][f"peak_wheel_speed_{side}"]
        with atomic_directory(target, force=force) as tmp:
            if workers is not None:  # the figures are drawn while the data files are written
                workers.start_run_figures(tmp, result, scenario.robot)
            save_run(tmp, scenario.to_dict(), result, metrics)
            render_run(tmp, result, scenario.robot, plots=not no_plots, animate=animate_, fps=fps,  # issue 3
                       duration=duration, progress=not as_json, workers=workers,
                       say=_status if not as_json else lambda _m: None)
    if as_json:
        click.echo(dumps(metrics), nl=False)
    else:
        click.echo(f"J_integral = {metrics['J_integral']:.4f}   J_normalized = {metrics['J_normalized']:.5f}   "
                   f"final error = {metrics['final_formation_error']:.3g} m")
        click.echo(f"time in eta4 (R1..R{result.n}): " + ", ".join(f"{x:.2f} s" for x in metrics["time_in_eta4"]))
        if "testbed" in metrics:
            tb = metrics["testbed"]
            click.echo(f"testbed: J_integral = {tb['J_integral']:.4f} (ideal {tb['J_integral_ideal']:.4f})   "
                       f"switches (R1..R{result.n}) = {tb['mode_switches']} "
                       f"(ideal {tb['mode_switches_ideal']})   "
                       f"saturated {100 * tb['saturated_share_all']:.1f} % of samples")
        click.echo(f"wrote {target}/")


@cli.command()
@click.option("--out", type=click.Path(file_okay=False), default="results/reproduction", show_default=True)
@click.option("--force", is_flag=True, help="Replace the output directory if it exists.")
@click.option("--json", "as_json", is_flag=True, help="Print reproduction.json to stdout.")
@click.option("--no-plots", is_flag=True, help="Skip figures and animations (report.html is still written).")
@click.option("--no-animate", is_flag=True, help="Skip the animations.")
def reproduce(out, force, as_json, no_plots, no_animate):
    """Reproduce the paper's Section 4 (4.1-4.3): reproduction.json, REPORT.md, the paper's figures, report.html."""
    from .output import atomic_directory, check_target, dumps
    from .reproduce import reproduce as run_reproduction
    from .reproduce import write_reproduction

    target = Path(out)
    check_target(target, force)
    rep, runs = run_reproduction(progress=None if as_json else _status)
    with atomic_directory(target, force=force) as tmp:
        write_reproduction(tmp, rep, runs)
        from .cli_plots import render_reproduction  # issue 3

        render_reproduction(tmp, {k: v[1] for k, v in runs.items()}, runs["sec_4_3"][0].robot,
                            plots=not no_plots, animate=not no_animate, progress=not as_json,
                            say=_status if not as_json else lambda _m: None)
    if as_json:
        click.echo(dumps(rep), nl=False)
        return
    click.echo("Sec. 4.2, J for t_f = 20 s        ours (no 1/t_f)   paper    deviation")
    for law, e in rep["sec_4_2"].items():
        click.echo(f"  {law}                             {e['J_integral']:.4f}          {e['J_paper']:.4f}   "
                   f"{100 * e['relative_deviation']:+.1f} %")
    e = rep["sec_4_3"]
    click.echo(f"Sec. 4.3 (eta2, 20 ms): J_integral = {e['J_integral']:.4f}, final error = "
               f"{e['final_formation_error']:.3g} m")
    click.echo(f"wrote {target}/reproduction.json, {target}/REPORT.md and {target}/report.html")


@cli.command()
@click.option("--json", "as_json", is_flag=True, help="Print as JSON.")
@click.option("--show", metavar="NAME", help="Print one preset's TOML, to copy and edit.")
def presets(as_json, show):
    """List the shipped scenario presets."""
    from .output import dumps
    from .scenario import _preset_files, list_presets

    if show:
        files = _preset_files()
        if show not in files:
            from .scenario import load_preset

            load_preset(show)  # raises the "did you mean" error
        click.echo(files[show].read_text(encoding="utf-8"), nl=False)
        return
    items = list_presets()
    if as_json:
        click.echo(dumps(items), nl=False)
        return
    width = max(map(len, items))
    for name, desc in items.items():
        click.echo(f"{name:<{width}}  {desc}")


from .cli_analyze import analyze  # noqa: E402

cli.add_command(analyze)

# --- figures / animation commands (issue 3) ---
from .cli_plots import animate, plot  # noqa: E402

cli.add_command(plot)
cli.add_command(animate)


def main(argv: list[str] | None = None) -> int:
    try:
        rc = cli.main(args=argv, prog_name="unimarch", standalone_mode=False)
        if isinstance(rc, int):  # click returns ctx.exit()'s code when not in standalone mode
            return rc
    except click.exceptions.Exit as exc:
        return int(exc.exit_code or 0)
    except click.exceptions.Abort:
        click.echo("aborted", err=True)
        return EXIT_FAILURE
    except click.ClickException as exc:
        exc.show()
        return EXIT_BAD_INPUT
    return EXIT_OK


def entry() -> None:
    """The ``unimarch`` console script: :func:`main`, then exit without the collector's final sweep.

    Everything is written and closed when :func:`main` returns; freezing the heap first lets the
    interpreter's shutdown skip scanning numba's, scipy's and matplotlib's objects (~0.15 s of a run).
    Not in :func:`main`, which tests call in-process."""
    import gc

    code = main()
    gc.freeze()
    sys.exit(code)


if __name__ == "__main__":
    entry()


# --- unimarch sweep (issue 6) ---
from .cli_sweep import sweep  # noqa: E402

cli.add_command(sweep)
