"""``KEY=VALUE`` overrides as typed on the command line (``--set controller.k0=4``)."""

from __future__ import annotations

import tomllib
from collections.abc import Iterable

from ..errors import InputError

__all__ = ["parse_override", "parse_overrides"]


def parse_override(item: str) -> tuple[str, object]:
    """``"controller.k0=4"`` -> ``("controller.k0", 4)``; the value is read as TOML, a bare word as a string."""
    key, sep, text = item.partition("=")
    if not sep or not key.strip():
        raise InputError(f"--set expects KEY=VALUE such as controller.k0=4; got {item!r}")
    try:
        value = tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        value = text  # a bare word is a string
    except RecursionError:
        raise InputError(f"--set {key.strip()}: the value is nested too deeply to read; flatten it") from None
    return key.strip(), value


def parse_overrides(items: Iterable[str]) -> list[tuple[str, object]]:
    """:func:`parse_override` of every item, in order."""
    return [parse_override(item) for item in items]
