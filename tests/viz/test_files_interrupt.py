"""Ctrl-C while simulating: the caller stops, the figure workers neither print a traceback nor linger
(issue 19, item 7). Ctrl-C reaches the whole foreground process group, so the worker gets SIGINT too."""

import os
import signal
import time

import pytest

pytest.importorskip("matplotlib")

from unimarch.viz.files import FigureWorkers  # noqa: E402


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def test_an_idle_figure_worker_leaves_ctrl_c_to_its_parent(capfd):
    with FigureWorkers(1) as workers:
        if not workers.parallel:
            pytest.skip("no fork here")
        for f in workers._warm:  # the worker is idle, waiting for figures, as during a simulation
            f.result()
        (pid,) = list(workers._pool._processes)
        os.kill(pid, signal.SIGINT)
        time.sleep(0.5)
        assert _alive(pid)
    err = capfd.readouterr().err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err


def test_ctrl_c_in_the_caller_ends_the_workers_at_once():
    workers = FigureWorkers(1)
    with pytest.raises(KeyboardInterrupt), workers:
        if not workers.parallel:
            pytest.skip("no fork here")
        pids = list(workers._pool._processes) or [None]
        raise KeyboardInterrupt
    deadline = time.monotonic() + 10
    while pids[0] is not None and _alive(pids[0]) and time.monotonic() < deadline:
        time.sleep(0.05)
        try:
            os.waitpid(pids[0], os.WNOHANG)
        except ChildProcessError:
            break
    assert pids[0] is None or not _alive(pids[0])
