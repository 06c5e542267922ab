"""Independent runs of a compiled kernel on several threads, one kernel call per run.

The scalar kernels (:mod:`unimarch.sim.kernels.scalar`) release the GIL (``nogil``), so Python threads
run them in parallel. This replaces a ``prange`` wrapper per kernel: numba links a called kernel's LLVM
module into its caller's and optimises and generates machine code for it again, so each wrapper compiled
its run kernel a second time (5-6 CPU-s each, four wrappers; docs/performance.md, "Issue 23, sixth
session"). A call costs ~10 us of dispatch, against milliseconds a run.
"""

from __future__ import annotations

import itertools
import threading
from collections.abc import Callable

__all__ = ["run_each", "thread_count"]


def thread_count(runs: int) -> int:
    """Threads for ``runs`` runs: numba's thread count (``NUMBA_NUM_THREADS``, :func:`numba.set_num_threads`
    in the calling thread), at most one per run."""
    import numba

    return max(1, min(int(numba.get_num_threads()), int(runs)))


def run_each(call: Callable[[int], object], runs: int, threads: int | None = None) -> None:
    """``call(r)`` for every ``r`` in ``range(runs)``, on ``threads`` threads (default :func:`thread_count`);
    in the calling thread where that is one.

    Runs are handed out one at a time in order (a run that stops early frees its thread for the next). An
    exception in any call stops the others from starting new runs and is raised here; so is Ctrl-C in the
    calling thread (the runs under way finish first: a compiled call cannot be interrupted)."""
    threads = thread_count(runs) if threads is None else max(1, min(int(threads), int(runs)))
    if threads == 1:
        for r in range(runs):
            call(r)
        return
    counter = itertools.count()  # next() on it is atomic under the GIL
    stop = threading.Event()
    errors: list[BaseException] = []

    def work() -> None:
        try:
            while not stop.is_set():
                r = next(counter)
                if r >= runs:
                    return
                call(r)
        except BaseException as exc:  # handed to the calling thread
            errors.append(exc)
            stop.set()

    workers = [threading.Thread(target=work, name=f"unimarch-run-{k}", daemon=True) for k in range(threads)]
    for w in workers:
        w.start()
    try:
        for w in workers:
            w.join()
    except BaseException:
        stop.set()
        for w in workers:
            w.join()
        raise
    if errors:
        raise errors[0]
