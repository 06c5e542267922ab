"""Small validators shared by the parameter dataclasses; each raises a one-line :class:`InputError`."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .errors import InputError


def _is_number(value: object) -> bool:
    return isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool)


def finite(field: str, value: object) -> float:
    if not _is_number(value) or not math.isfinite(float(value)):
        raise InputError(f"{field} must be a finite number; got {value!r}")
    return float(value)


def positive(field: str, value: object, why: str = "") -> float:
    number = finite(field, value)
    if number <= 0:
        reason = f" ({why})" if why else ""
        raise InputError(f"{field} must be > 0{reason}; got {value!r}")
    return number


def non_negative(field: str, value: object) -> float:
    number = finite(field, value)
    if number < 0:
        raise InputError(f"{field} must be >= 0; got {value!r}")
    return number


def choice(field: str, value: object, allowed: Sequence[str]) -> str:
    if value not in allowed:
        raise InputError(
            f"{field} must be one of {', '.join(map(repr, allowed))}; got {value!r}" + did_you_mean(value, allowed)
        )
    return str(value)


def vector2(field: str, value: object) -> tuple[float, float]:
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{field} must be a pair of numbers [x, y]; got {value!r}") from None
    if array.shape != (2,) or not np.all(np.isfinite(array)):
        raise InputError(f"{field} must be a pair of finite numbers [x, y]; got {value!r}")
    return float(array[0]), float(array[1])


_LOOKALIKE = str.maketrans({"o": "0", "l": "1", "i": "1", "-": "_"})


def suggest(value: object, choices) -> str | None:
    """The choice ``value`` was probably meant to be (case, look-alike letters such as ``kO`` for ``k0``,
    and small typos forgiven), or None."""
    import difflib

    choices = [str(c) for c in choices]

    def norm(text: str) -> str:
        return text.lower().translate(_LOOKALIKE)

    normalised = {norm(c): c for c in choices}
    key = norm(str(value))
    if key in normalised:
        return normalised[key]
    hint = difflib.get_close_matches(key, list(normalised), n=1, cutoff=0.6)
    return normalised[hint[0]] if hint else None


def did_you_mean(value: object, choices) -> str:
    """``" (did you mean 'k0'?)"`` or an empty string."""
    hint = suggest(value, choices)
    return f" (did you mean {hint!r}?)" if hint else ""


#: Characters a one-line label may not hold beside the C0/C1 controls: bidirectional overrides and
#: isolates (they reorder what a terminal or a browser shows), zero-width joiners and the BOM.
_INVISIBLE = frozenset("\u200b\u200c\u200d\u200e\u200f\u202a\u202b\u202c\u202d\u202e\u2066\u2067\u2068\u2069\ufeff")


def text(field: str, value: object, *, limit: int, multiline: bool = False) -> str:
    """A text field of a scenario: a string of at most ``limit`` characters without control characters
    (newlines and tabs allowed when ``multiline``), bidirectional overrides or zero-width characters.

    Parameters
    ----------
    field : str
        The field's name in the one-line error.
    value : object
        The value to check.
    limit : int
        The largest number of characters accepted.
    multiline : bool
        Whether newlines and tabs are allowed (a description), or the text is one line (a name).

    Returns
    -------
    str
        ``value`` unchanged.

    Raises
    ------
    InputError
        Not a string, too long, or holding a character that would change how a terminal or a page shows it.
    """
    if not isinstance(value, str):
        raise InputError(f"{field} must be text; got {value!r}")
    if len(value) > limit:
        raise InputError(
            f"{field} must be at most {limit} characters; got {len(value)} ({value[:20]!r}...); shorten it"
        )
    allowed = "\n\t" if multiline else ""
    for ch in value:
        if (ord(ch) < 32 or 127 <= ord(ch) < 160 or ch in _INVISIBLE) and ch not in allowed:
            kind = "one line of text" if not multiline else "text"
            raise InputError(
                f"{field} must be {kind} without control characters; got {ch!r} at position "
                f"{value.index(ch) + 1}; remove it"
            )
    return value


def slug(label: str, *, limit: int = 48, fallback: str = "unnamed") -> str:
    """A file-name-safe form of a label: letters and digits (any script, NFKC-normalised), ``-``, ``_`` and
    ``.`` inside; every other run of characters one ``-``; no leading ``.`` or ``-``; at most ``limit``
    characters and 120 UTF-8 bytes; ``fallback`` when nothing is left.

    It never contains a path separator, never is ``.`` or ``..`` and never starts with ``-`` or ``.``, so
    ``directory / slug(x)`` always names an entry directly inside ``directory`` that is not hidden.

    Parameters
    ----------
    label : str
        Any text (a scenario's name).
    limit : int
        The largest number of characters kept.
    fallback : str
        The slug of a label with no letter or digit.

    Returns
    -------
    str
    """
    import re
    import unicodedata

    norm = unicodedata.normalize("NFKC", str(label))
    kept = "".join(ch if (ch.isalnum() or ch in "-_.") else "-" for ch in norm)
    kept = re.sub(r"-{2,}", "-", re.sub(r"\.{2,}", ".", kept)).lstrip(".-_").rstrip(".-")
    kept = kept[:limit]
    while len(kept.encode("utf-8")) > 120:
        kept = kept[:-1]
    kept = kept.rstrip(".-")
    return kept if kept else fallback
