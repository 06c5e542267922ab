"""Files that appear whole: written beside their target under a hidden temporary name, then renamed.

A reader (a browser, a test, the atomic run directory being renamed into place) never sees half a file,
and a failure leaves no temporary file behind. New files get the permissions any new file would get
(``0o666`` less the umask; :func:`tempfile.mkstemp` alone makes them ``0o600``). One helper for every layer
(a base module, like :mod:`unimarch.errors`): the figures, the run and sweep files, the live processes' records.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

__all__ = ["temporary_beside", "publish", "atomic_file", "write_text_atomic", "save_npz_atomic"]


def temporary_beside(file: Path, suffix: str | None = None) -> Path:
    """A new, empty, hidden file in ``file``'s directory (``.<name>.XXXX<suffix>``; suffix: ``file``'s)."""
    fd, tmp = tempfile.mkstemp(
        prefix=f".{file.name}.", suffix=file.suffix if suffix is None else suffix, dir=file.parent
    )
    os.close(fd)
    return Path(tmp)


def publish(tmp: Path, file: Path) -> None:
    """Give ``tmp`` a new file's permissions and rename it to ``file`` (atomic on POSIX)."""
    mask = os.umask(0)
    os.umask(mask)
    os.chmod(tmp, 0o666 & ~mask)
    os.replace(tmp, file)


@contextmanager
def atomic_file(file: str | Path, suffix: str | None = None) -> Iterator[Path]:
    """A temporary file beside ``file`` to write; renamed to ``file`` when the block ends, removed when it fails.

    Parameters
    ----------
    file : str or Path
        The target.
    suffix : str, optional
        The temporary's suffix (default ``file``'s, so writers that go by the suffix, such as
        :func:`numpy.savez` or matplotlib, write the right format).

    Yields
    ------
    Path
        The temporary file (empty; write it by name).
    """
    file = Path(file)
    tmp = temporary_beside(file, suffix)
    try:
        yield tmp
        publish(tmp, file)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_text_atomic(file: str | Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``file`` through a temporary file and a rename."""
    with atomic_file(file, ".tmp") as tmp:
        tmp.write_text(text, encoding="utf-8")


def save_npz_atomic(file: str | Path, *, compressed: bool = False, **arrays) -> None:
    """:func:`numpy.savez` (or ``savez_compressed``) of ``arrays`` to ``file`` through a temporary file."""
    import numpy as np

    with atomic_file(file, ".npz") as tmp:
        (np.savez_compressed if compressed else np.savez)(tmp, **arrays)
