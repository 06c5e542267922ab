"""The ``unimarch`` command line: parse, call the library, print, return an exit code.

Exit codes: 0 success, 2 bad input (one line on stderr, no traceback unless ``--debug``), 1 any other
failure. Output directories are written atomically; an existing one is replaced only with ``--force``.
Every command is registered here, each defined in its own module of this package.
"""

from __future__ import annotations

import sys

import click

from .analyze import analyze
from .animate import animate
from .common import EXIT_BAD_INPUT, EXIT_FAILURE, EXIT_OK, ErrorReportingGroup
from .compare import compare
from .live import live
from .plot import plot
from .presets import presets
from .reproduce import reproduce
from .run import run
from .sweep import sweep

__all__ = ["cli", "main", "entry"]


@click.group(cls=ErrorReportingGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--debug", is_flag=True, help="Show full tracebacks on errors.")
@click.version_option(package_name="unimarch")
def cli(debug: bool) -> None:
    """Formation tracking of unicycle robots (Hernandez-Martinez et al., IJARS 2013)."""


for _command in (run, reproduce, presets, analyze, plot, animate, sweep, compare, live):
    cli.add_command(_command)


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
