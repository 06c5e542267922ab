"""Reading a scenario file into its raw table (TOML, bounded in size, never executed); the table is then
checked against :mod:`unimarch.config.schema` and built by :meth:`unimarch.config.scenario.Scenario.from_dict`
(:func:`unimarch.config.scenario.load_scenario` does both)."""

from __future__ import annotations

import tomllib
from pathlib import Path

from ..errors import ScenarioError
from .schema import MAX_SCENARIO_BYTES

__all__ = ["read_scenario_data", "parse_toml"]


def read_scenario_data(path: str | Path) -> dict:
    """The raw table of a scenario file (TOML, not validated); raises :class:`ScenarioError` if unreadable."""
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > MAX_SCENARIO_BYTES and path.is_file():
            raise ScenarioError(
                f"{str(path)!r} is {size / 1e6:.1f} MB; a scenario is at most "
                f"{MAX_SCENARIO_BYTES // 1_000_000} MB of TOML (a few kB usually)"
            )
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ScenarioError(f"cannot read scenario file {str(path)!r}: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise ScenarioError(
            f"{str(path)!r} is not a text file (a scenario is TOML text, UTF-8); "
            "give a .toml scenario such as `unimarch presets --show paper-4.1` prints"
        ) from None
    return parse_toml(text, str(path))


def parse_toml(text: str, where: str) -> dict:
    """``tomllib.loads(text)`` with its failures as one-line :class:`ScenarioError` naming ``where``: invalid
    TOML, and arrays or tables nested too deeply for the parser (which recurses once per level).

    Parameters
    ----------
    text : str
        TOML text.
    where : str
        What the text is (a file name, ``--set x``), named first in the error.

    Returns
    -------
    dict
        The parsed table.

    Raises
    ------
    ScenarioError
        Not valid TOML, or nested more deeply than the parser can follow.
    """
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{where}: not valid TOML: {exc}") from None
    except RecursionError:
        raise ScenarioError(
            f"{where}: arrays or tables nested too deeply to read (a scenario nests a few levels); flatten the value"
        ) from None
