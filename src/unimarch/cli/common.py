"""What every command shares: exit codes, error reporting, progress lines and loading a scenario."""

from __future__ import annotations

import sys

import click

from ..errors import InputError, UnimarchError
from ..extras import describe_missing

__all__ = [
    "proximity_warning",
    "EXIT_OK",
    "EXIT_FAILURE",
    "EXIT_BAD_INPUT",
    "ErrorReportingGroup",
    "status",
    "quiet",
    "load_scenario_option",
]

EXIT_OK, EXIT_FAILURE, EXIT_BAD_INPUT = 0, 1, 2


class ErrorReportingGroup(click.Group):
    """A click group that turns errors into one line on stderr and an exit code (``--debug``: traceback)."""

    def invoke(self, ctx):
        from ..sim.engine import compile_notice  # numba-free: numba loads only if a command compiles
        from ..sim.progress import run_progress

        debug = "--debug" in sys.argv[1:] or bool(ctx.params.get("debug"))
        try:
            # a kernel missing from the on-disk cache says so once before compiling (stderr, also under
            # --json and --quiet: it explains a pause of seconds, and only the first run pays it)
            # a long run on the numpy reference says how far it is every few seconds (stderr, any log)
            with compile_notice(status), run_progress(status):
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
        except ModuleNotFoundError as exc:  # an extra not installed (exit 2) or a broken installation
            if debug:
                raise
            message, optional = describe_missing(exc)
            click.echo(f"error: {message}", err=True)
            ctx.exit(EXIT_BAD_INPUT if optional else EXIT_FAILURE)
        except Exception as exc:  # noqa: BLE001 - the CLI's last line of defence
            if debug:
                raise
            click.echo(
                f"error: internal error: {type(exc).__name__}: {exc} (run with --debug for a traceback)", err=True
            )
            ctx.exit(EXIT_FAILURE)


def status(message: str) -> None:
    """A progress line on stderr (stdout stays clean for ``--json``)."""
    click.echo(f"  {message} ...", err=True)


def quiet(_message: str) -> None:
    """The progress callback of a silent run."""


def proximity_warning(near: dict) -> str | None:
    """The warning line when robots touch (closer than twice their radius), else None."""
    if not near.get("contact"):
        return None
    first = "-".join(near["first_contact_pair"])
    closest = "-".join(near.get("min_distance_pair") or near["first_contact_pair"])
    where = "" if closest == first else f" ({closest} at t = {near['min_distance_t']:.3g} s)"
    # each distance is named with its own pair: the first pair to touch need not be the closest one
    return (
        f"robots touch: {first} closer than 2 x radius = "
        f"{near['contact_distance']:g} m from t = {near['first_contact_t']:.3g} s; robots in contact "
        f"{near['time_in_contact']:.3g} s in all; closest approach {near['min_distance']:.3g} m{where} "
        "(see the [avoidance] options in docs/avoidance.md, or the formation's offsets)"
    )


def load_scenario_option(scenario_file: str | None, preset: str | None, overrides=(), law: str | None = None):
    """The scenario of a command's ``SCENARIO`` / ``--preset`` / ``--set`` / ``--law`` arguments."""
    from ..config.overrides import parse_overrides
    from ..config.presets import load

    scenario = load(scenario_file, preset)
    return scenario.with_overrides(parse_overrides(overrides) + ([("controller.law", law)] if law else []))
