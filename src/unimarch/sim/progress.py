"""Progress of a long run on the numpy reference: a line every few seconds with the simulated time, the
share done and an estimate of the time left.

The reference methods (:mod:`.rk4`, :mod:`.sampled`, :mod:`.continuous`) call a :class:`RunProgress` as
they advance; it says nothing unless a caller entered :func:`run_progress` (every CLI command does, with
its stderr progress printer, so a log that is not a terminal gets the same lines), and nothing in the
first :data:`QUIET_SECONDS` of a run, so short runs stay silent. The estimate assumes the rest of the run
costs what the part done cost per simulated second.
"""

from __future__ import annotations

import threading
import time

__all__ = ["QUIET_SECONDS", "EVERY_SECONDS", "run_progress", "RunProgress"]

#: a run says nothing during its first seconds
QUIET_SECONDS = 5.0
#: then one line every this many seconds
EVERY_SECONDS = 5.0


class _Sink:
    def __init__(self) -> None:
        self.say = None
        self.quiet, self.every = QUIET_SECONDS, EVERY_SECONDS
        self.lock = threading.Lock()


_SINK = _Sink()


class _Listening:
    def __init__(self, say, quiet: float, every: float) -> None:
        self._new, self._old = (say, quiet, every), None

    def __enter__(self) -> _Listening:
        with _SINK.lock:
            self._old = (_SINK.say, _SINK.quiet, _SINK.every)
            _SINK.say, _SINK.quiet, _SINK.every = self._new
        return self

    def __exit__(self, *exc) -> None:
        with _SINK.lock:
            _SINK.say, _SINK.quiet, _SINK.every = self._old


def run_progress(say, *, quiet: float | None = None, every: float | None = None) -> _Listening:
    """A context manager: while it is active, runs on the numpy reference report their progress.

    Parameters
    ----------
    say : callable of one str
        Receives each line, e.g. ``"rk4 on the numpy reference: t = 4.1 of 20 s (20 %), 31 s so far, about
        2 min left"``.
    quiet : float, optional
        Seconds of a run without a line (default :data:`QUIET_SECONDS`).
    every : float, optional
        Seconds between lines (default :data:`EVERY_SECONDS`).
    """
    return _Listening(
        say, float(QUIET_SECONDS if quiet is None else quiet), float(EVERY_SECONDS if every is None else every)
    )


class RunProgress:
    """What one run calls with its simulated time ``t`` as it advances (cheap when nobody listens).

    Parameters
    ----------
    what : str
        Names the run in the lines (e.g. ``"rk4 on the numpy reference"``).
    t_final : float
        The horizon (s).
    """

    def __init__(self, what: str, t_final: float) -> None:
        self.what, self.t_final = what, float(t_final)
        self.say, quiet, self.every = _SINK.say, _SINK.quiet, _SINK.every
        self.start = time.monotonic()
        self.next = self.start + quiet

    def __call__(self, t: float) -> None:
        if self.say is None:
            return
        now = time.monotonic()
        if now < self.next or not 0.0 < t < self.t_final:
            return
        self.next = now + self.every
        done = t / self.t_final
        spent = now - self.start
        self.say(
            f"{self.what}: t = {t:.3g} of {self.t_final:g} s ({100 * done:.0f} %), {_span(spent)} so far, "
            f"about {_span(spent * (1 - done) / done)} left"
        )


def _span(seconds: float) -> str:
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"
