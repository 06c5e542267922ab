"""The first-compile notice: one line per kernel, once per process, just before it compiles (imports no numba).

:func:`compile_notice` is what a caller enters (every CLI command does, with its progress printer);
:mod:`.cache` calls :func:`announce` from its listener of numba's ``numba:compile`` event, which numba
fires only when its cache lookup missed. Kept apart from :mod:`.cache` so that asking for the notice does
not import numba (a command that compiles nothing would pay ~0.3 s for it).
"""

from __future__ import annotations

import threading

__all__ = ["compile_notice", "announce", "NOTICE"]


class Notice:
    """The process's notice state: who is listening (``say``) and which kernels were announced already."""

    def __init__(self) -> None:
        self.say = None  # a function of one str, or None
        self.said: set[str] = set()
        self.lock = threading.Lock()


#: the one notice of the process
NOTICE = Notice()


class _Listening:
    def __init__(self, say) -> None:
        self._say, self._previous = say, None

    def __enter__(self) -> _Listening:
        with NOTICE.lock:
            self._previous, NOTICE.say = NOTICE.say, self._say
        return self

    def __exit__(self, *exc) -> None:
        with NOTICE.lock:
            NOTICE.say = self._previous


def compile_notice(say) -> _Listening:
    """A context manager: while it is active, ``say(message)`` is called just before a kernel compiles, once
    per kernel and process (a run that compiles a second kernel says so too).

    The message (:func:`unimarch.sim.kernels.cache.first_compile_message`) names the kernel, says that
    compiling happens once (the machine code is then cached) and about how long it takes. Nothing is said
    when every kernel a run needs loads from the cache: numba compiles, and this fires, only on a miss.
    """
    return _Listening(say)


def announce(message, kernel: str | None = None) -> None:
    """Say ``message()`` (a function returning the line, called only when said) through the active
    :func:`compile_notice`, unless this process announced ``kernel`` already; ``kernel`` None (a function
    compiled inside another, or not an entry kernel) is said only when nothing was said yet. Nothing is
    said, and nothing used up, when no notice is active."""
    with NOTICE.lock:
        say = NOTICE.say
        key = "*" if kernel is None else kernel
        if say is None or key in NOTICE.said or (kernel is None and NOTICE.said):
            return
        NOTICE.said.add(key)
    say(message())
