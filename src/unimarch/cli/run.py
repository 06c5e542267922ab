"""``unimarch run``: simulate one scenario into an output directory."""

from __future__ import annotations

from pathlib import Path

import click

from .common import load_scenario_option, proximity_warning, quiet, status

__all__ = ["run", "physics_line", "run_or_suggest", "recorded_scenario", "error_growth_warning"]


def error_growth_warning(result) -> str | None:
    """The warning line when the formation error ends well above where it started and is still growing
    over the last third of the run (an unstable or string-unstable design runs without diverging), else
    None."""
    from ..model.formation import paper_number
    from ..sim.metrics import error_norms, total_error

    total = total_error(result)
    if total.size < 3:
        return None
    start, end = float(total[0]), float(total[-1])
    j = (2 * (total.size - 1)) // 3
    late = float(total[j])
    if not (end > 1e-3 and end >= 2.0 * max(start, 1e-9) and end >= 1.1 * late):
        return None
    worst = int(error_norms(result)[-1].argmax())
    return (
        f"the formation error grows: {start:.3g} m at t = 0, {late:.3g} m at t = {result.t[j]:.3g} s, "
        f"{end:.3g} m at t_f = {result.t_final:g} s (largest R{paper_number(worst)}), still growing: the "
        "design may be unstable or string unstable; `unimarch analyze` with the same scenario checks the "
        "error dynamics (eqs. 10-12)"
    )


def recorded_scenario(scenario, result) -> dict:
    """The scenario table saved beside a run: as resolved, with the output spacing the method used (rk4 and
    sampled outputs fall on their steps), so the saved file re-runs to the same grid and says what it is."""
    from ..sim.simulate import output_spacing

    data = scenario.to_dict()
    if result.method != "continuous" and result.t.size > 1:
        data["simulation"]["output_dt"] = float(f"{output_spacing(result):.12g}")
    return data


def run_or_suggest(scenario, scenario_file, preset, law, overrides):
    """:func:`unimarch.study.run.run_scenario`; where rule (16) with one threshold has no continuous-time solution
    (:class:`~unimarch.sim.continuous.SlidingError`) the one-line error ends with the exact commands that
    run (the user's own arguments plus one ``--set``), so a first scenario from rest is one step from a
    result."""
    import shlex

    from ..errors import SimulationError
    from ..sim.continuous import SLIDING_ADVICE, SlidingError
    from ..study.run import run_scenario

    try:
        return run_scenario(scenario)  # with a testbed, its comparison with the ideal run
    except SlidingError as exc:
        base = ["unimarch", "run", *([scenario_file] if scenario_file else ["--preset", preset] if preset else [])]
        base += ["--law", law] if law else []

        def command(key, value):  # the user's arguments, without their own value of the key the fix sets
            kept = [x for item in overrides if item.partition("=")[0].strip() != key for x in ("--set", item)]
            return shlex.join([*base, *kept, "--set", f"{key}={value}"])

        runs = " or ".join(f"`{command(key, value)}` ({why})" for (key, value), why in exc.fixes)
        message = str(exc).replace(SLIDING_ADVICE, f"run {runs}; docs/readings.md says which to choose")
        raise SimulationError(message) from None


def physics_line(ph: dict) -> str:
    """The console line of a physics run: J beside the kinematic run's, torque limit, slip, body contacts."""
    contact = f"first body contact at t = {ph['first_body_contact_t']:.3g} s" if ph["contact"] else "no body contact"
    return (
        f"physics ({ph['physics_rate']:g} Hz): J_integral = {ph['J_integral']:.4f} (kinematic sampled "
        f"{ph['kinematic_J_integral']:.4f}); at the torque limit {max(ph['time_at_torque_limit']):.2f} s, "
        f"slipping {max(ph['time_slipping']):.2f} s (peak {max(ph['peak_wheel_slip']):.2g} m/s); {contact}"
    )


@click.command()
@click.argument("scenario_file", required=False, metavar="[SCENARIO.toml]")
@click.option("--preset", help="Run a shipped preset (see `unimarch presets`); default paper-4.1.")
@click.option(
    "--law",
    type=click.Choice(["eta1", "eta2", "eta3", "frontpoint", "tracking"]),
    help="Override controller.law (frontpoint, tracking: the baselines, docs/baselines.md).",
)
@click.option(
    "--set",
    "overrides",
    multiple=True,
    metavar="KEY=VALUE",
    help="Override a scenario field, e.g. --set controller.k0=4 (repeatable).",
)
@click.option(
    "--out", type=click.Path(file_okay=False), help="Output directory (default: results/<name>-<law>-<time>)."
)
@click.option("--force", is_flag=True, help="Replace the output directory if it exists.")
@click.option("--json", "as_json", is_flag=True, help="Print metrics.json to stdout.")
@click.option("--no-plots", is_flag=True, help="Skip the figures (report.html is still written).")
@click.option(
    "--timeseries",
    "timeseries",
    is_flag=True,
    help="Also write timeseries.csv (the trajectories of result.npz as text, one row per robot and time).",
)
@click.option(
    "--formats",
    metavar="png,svg,pdf",
    help="Figure file formats, comma-separated (default: the scenario's [output] formats, png).",
)
@click.option("--animate", "animate_", is_flag=True, help="Also write animation.gif (and .mp4).")
@click.option("--fps", type=float, default=None, help="Animation frames per second (default 15).")
@click.option("--duration", type=float, default=None, help="Animation playback length in s (default 10).")
def run(
    scenario_file, preset, law, overrides, out, force, as_json, no_plots, timeseries, formats, animate_, fps, duration
):
    """Simulate one scenario; write scenario.toml, metrics.json, result.npz, figures and report.html
    (timeseries.csv with --timeseries)."""
    from ..study.output import atomic_directory, check_target, default_directory, dumps, large_output_note, save_run
    from ..study.render import check_animation_options, figure_workers, parse_formats, render_run

    scenario = load_scenario_option(scenario_file, preset, overrides, law)
    if formats is not None:  # recorded in the saved scenario.toml, so a re-run writes the same files
        scenario = scenario.with_override("output.formats", list(parse_formats(formats)))
    formats = scenario.output.formats
    law_name = str(scenario.controller.law)
    target = Path(out) if out else default_directory(scenario.name, law_name)
    check_target(target, force)
    scenario.check()
    check_animation_options(fps, duration)
    big = large_output_note(scenario, timeseries=timeseries)
    if big:
        click.echo(f"note: {big}", err=True)
    if not as_json:
        status(
            f"simulating {scenario.name} with {law_name} ({scenario.simulation.method}, "
            f"t_f = {scenario.simulation.t_final:g} s)"
        )
    robots = scenario.initial_state.shape[0]
    with figure_workers(not no_plots, formats, robots) as workers:  # draw in parallel (warm, prepared during the run)
        run_ = run_or_suggest(scenario, scenario_file, preset, law, overrides)
        result, metrics = run_.result, run_.metrics
        for note in result.notes:
            click.echo(f"note: {note}", err=True)
        for line in result.warnings:
            click.echo(f"warning: {line}", err=True)
        with atomic_directory(target, force=force) as tmp:
            if workers is not None:  # the figures are drawn while the data files are written
                workers.start_run_figures(tmp, result, scenario.robot, formats)
            save_run(tmp, recorded_scenario(scenario, result), result, metrics, timeseries=timeseries)
            render_run(
                tmp,
                result,
                scenario.robot,
                plots=not no_plots,
                formats=formats,
                animate=animate_,
                fps=fps,
                duration=duration,
                progress=not as_json,
                workers=workers,
                say=quiet if as_json else status,
            )
    contact = proximity_warning(metrics.get("proximity", {}))
    if contact:
        click.echo(f"warning: {contact}", err=True)
    growth = error_growth_warning(result)
    if growth:
        click.echo(f"warning: {growth}", err=True)
    if as_json:
        click.echo(dumps(metrics), nl=False)
    else:
        click.echo(
            f"J_integral = {metrics['J_integral']:.4f}   J_normalized = {metrics['J_normalized']:.5f}   "
            f"final error = {metrics['final_formation_error']:.3g} m"
        )
        click.echo(f"time in eta4 (R1..R{result.n}): " + ", ".join(f"{x:.2f} s" for x in metrics["time_in_eta4"]))
        near = metrics.get("proximity", {})
        if near.get("min_distance") is not None:
            size = f"robot radius {near['radius']:g} m" if "radius" in near else "no robot.radius: contacts not checked"
            click.echo(
                f"closest approach: {near['min_distance']:.3g} m ({'-'.join(near['min_distance_pair'])} at "
                f"t = {near['min_distance_t']:.3g} s); {size}"
            )
        if "physics" in metrics:
            click.echo(physics_line(metrics["physics"]))
        if "testbed" in metrics:
            tb = metrics["testbed"]
            click.echo(
                f"testbed: J_integral = {tb['J_integral']:.4f} (ideal {tb['J_integral_ideal']:.4f})   "
                f"switches (R1..R{result.n}) = {tb['mode_switches']} "
                f"(ideal {tb['mode_switches_ideal']})   "
                f"saturated {100 * tb['saturated_share_all']:.1f} % of samples"
            )
        click.echo(f"wrote {target}/")
