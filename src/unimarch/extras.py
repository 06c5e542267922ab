"""What ``pip install unimarch`` brings, what an extra adds, and the one line to print when a part is missing.

Every default command (``run`` with figures and report, ``reproduce``, ``plot``, ``animate``, ``analyze``,
``sweep`` on one machine) needs only the core dependencies. An extra is something a user opts into; a
command that needs one and does not find it stops with exit code 2 and the exact ``pip install`` to run.
Any other missing module means the installation itself is broken. Standard library only: this module must
import when everything else is missing.
"""

from __future__ import annotations

import importlib
import re
from types import ModuleType

from .errors import InputError

__all__ = ["OPTIONAL", "MissingExtraError", "pip_install", "require", "missing_module", "describe_missing"]

#: Top-level import name -> the extra of ``pyproject.toml`` that installs it.
OPTIONAL: dict[str, str] = {
    "dask": "cluster",
    "distributed": "cluster",
    "cyclonedds": "live",
    "rosbags": "live",
    "mcap": "live",
    "mcap_ros2": "live",
    "networkx": "graphs",
    "mujoco": "physics",
}

_REINSTALL = "pip install --force-reinstall unimarch (from a checkout: pip install --force-reinstall .)"


class MissingExtraError(InputError):
    """A command needs an optional part of unimarch that is not installed (exit code 2)."""


def pip_install(extra: str) -> str:
    """The command that installs ``extra``: ``pip install 'unimarch[extra]'``."""
    return f"pip install 'unimarch[{extra}]'"


def missing_module(exc: ImportError) -> str | None:
    """The (dotted) name of the module ``exc`` failed to import, None when it cannot be told."""
    name = getattr(exc, "name", None)
    if not name:
        m = re.search(r"No module named '([^']+)'", str(exc))
        name = m.group(1) if m else None
    return name or None


def describe_missing(exc: ModuleNotFoundError, purpose: str | None = None) -> tuple[str, bool]:
    """One line for a failed import and whether it is an optional part (True) or a broken installation.

    Parameters
    ----------
    exc : ModuleNotFoundError
        The failed import.
    purpose : str, optional
        What needed the module (``"--scheduler"``), to start the line with.
    """
    name = missing_module(exc)
    top = name.split(".")[0] if name else None
    extra = OPTIONAL.get(top or "")
    if extra is not None:
        what = f"{purpose} needs" if purpose else "this needs"
        return f"{what} {top}, which is not installed: {pip_install(extra)}", True
    return f"unimarch's installation is broken (module {name or '?'!r} is missing); reinstall: {_REINSTALL}", False


def require(module: str, purpose: str) -> ModuleType:
    """Import ``module`` (one of :data:`OPTIONAL`) or raise :class:`MissingExtraError` naming its extra."""
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        message, optional = describe_missing(exc, purpose)
        if not optional:
            raise
        raise MissingExtraError(message) from None
