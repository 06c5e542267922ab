"""The shipped scenarios (``src/unimarch/scenarios/*.toml``) and :func:`load`, a file or a preset by name."""

from __future__ import annotations

import tomllib
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import InputError, ScenarioError

if TYPE_CHECKING:  # the scenario module is imported where a scenario is built: reading a preset's text is light
    from .scenario import Scenario

__all__ = ["DEFAULT_PRESET", "preset_files", "preset_text", "list_presets", "load_preset", "load"]

#: What ``unimarch run`` simulates when given neither a file nor a preset: the paper's Sec. 4.1.
DEFAULT_PRESET = "paper-4.1"


def preset_files() -> dict[str, Traversable]:
    """Preset name -> its TOML file inside the installed package."""
    folder = resources.files("unimarch") / "scenarios"
    return {p.name.removesuffix(".toml"): p for p in folder.iterdir() if p.name.endswith(".toml")}


def _file(name: str) -> Traversable:
    files = preset_files()
    if name not in files:
        from .. import validate

        hint = validate.suggest(name, files)
        fix = f"; did you mean {hint!r}?" if hint else ""
        raise ScenarioError(f"unknown preset {name!r}{fix} (see `unimarch presets`)")
    return files[name]


def preset_text(name: str) -> str:
    """The TOML text of preset ``name`` (to copy and edit); raises :class:`ScenarioError` if unknown."""
    return _file(name).read_text(encoding="utf-8")


def list_presets() -> dict[str, str]:
    """The shipped presets (``unimarch presets`` prints them).

    Returns
    -------
    dict of str to str
        Preset name -> its one-line description, sorted by name.
    """
    return {
        name: tomllib.loads(file.read_text(encoding="utf-8")).get("description", "")
        for name, file in sorted(preset_files().items())
    }


def load_preset(name: str) -> Scenario:
    """The validated :class:`~unimarch.config.scenario.Scenario` of a shipped preset.

    Parameters
    ----------
    name : str
        A preset name as listed by :func:`list_presets` (``"paper-4.1"``: the paper's Sec. 4.1, eq. (7) with
        the printed gains and initial state; ``"paper-4.3"``: the experiment's set-up of Sec. 4.3, eq. (8)).

    Returns
    -------
    Scenario
        Ready to :meth:`~unimarch.config.scenario.Scenario.run` or to change with ``with_override``.

    Raises
    ------
    ScenarioError
        For an unknown name, with a "did you mean" suggestion.
    """
    from .scenario import Scenario

    return Scenario.from_dict(tomllib.loads(preset_text(name)), origin=f"preset {name}")


def load(scenario_file: str | Path | None = None, preset: str | None = None) -> Scenario:
    """A scenario file or a preset (not both); neither gives :data:`DEFAULT_PRESET`."""
    if scenario_file and preset:
        raise InputError("give either a SCENARIO file or --preset, not both")
    if scenario_file:
        from .scenario import load_scenario

        return load_scenario(scenario_file)
    return load_preset(preset or DEFAULT_PRESET)
