"""run_each: every run once, on the asked threads, errors raised in the caller; a scalar batch on threads
gives each run's own result, bit for bit, whatever the thread count."""

from __future__ import annotations

import threading
import time

import numba
import numpy as np
import pytest

from unimarch.config.presets import load_preset
from unimarch.sim.batch import run_batch
from unimarch.sim.run_threads import run_each, thread_count


@pytest.mark.parametrize("runs", [0, 1, 2, 7, 100])
@pytest.mark.parametrize("threads", [1, 2, 4])
def test_every_run_once(runs, threads):
    seen, names = [], set()
    lock = threading.Lock()

    def call(r):
        with lock:
            seen.append(r)
            names.add(threading.current_thread().name)

    run_each(call, runs, threads)
    assert sorted(seen) == list(range(runs))
    if threads == 1 or runs <= 1:
        assert names <= {threading.current_thread().name}  # in the calling thread
    else:
        assert threading.current_thread().name not in names


def test_an_error_stops_new_runs_and_is_raised_here():
    started = []

    def call(r):
        started.append(r)
        if r == 3:
            raise ValueError("run 3 failed")
        time.sleep(0.001)  # a run takes time (and lets the other thread run): 2000 of them ~1 s on two threads

    with pytest.raises(ValueError, match="run 3 failed"):
        run_each(call, 2000, 2)
    # the other thread starts a run or two more before it sees the stop; not all (it would take ~1 s)
    assert 3 in started and len(started) < 2000


def test_thread_count_follows_numba():
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        assert thread_count(50) == 1
        if numba.config.NUMBA_NUM_THREADS >= 2:
            numba.set_num_threads(2)
            assert thread_count(50) == 2
            assert thread_count(1) == 1
    finally:
        numba.set_num_threads(before)


@pytest.mark.parametrize("method", ["rk4", "sampled"])
def test_a_scalar_batch_on_threads_is_each_runs_own_result(method):
    sc = load_preset("paper-4.1")
    c, p, x0 = sc.controller, sc.path, sc.initial_state
    R = 6
    x0s = np.repeat(x0[None], R, 0)
    x0s[..., 3] += np.random.default_rng(3).normal(0, 0.2, (R, 3))
    x0s[2, 0, 2] = 1e300  # diverges at once: stops early, frees its thread
    kw = dict(method=method, t_final=2.0, kernel="scalar", record=True, log_capacity=16)
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one_thread = run_batch([c] * R, [p] * R, x0s, **kw)
        numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
        threads = run_batch([c] * R, [p] * R, x0s, **kw)
    finally:
        numba.set_num_threads(before)
    alone = [run_batch([c], [p], x0s[r : r + 1], **kw) for r in range(R)]
    for name in ("J_integral", "time_in_eta4", "switch_counts", "status", "fail_step", "states", "inputs", "modes"):
        a, b = np.asarray(getattr(one_thread, name)), np.asarray(getattr(threads, name))
        assert np.array_equal(a, b, equal_nan=True), name
        for r in range(R):
            assert np.array_equal(a[r], np.asarray(getattr(alone[r], name))[0], equal_nan=True), (name, r)
    for r in range(R):
        assert np.array_equal(one_thread.switch_log[r], threads.switch_log[r])
        assert np.array_equal(one_thread.switch_log[r], alone[r].switch_log[0])
    assert one_thread.status[2] != one_thread.status[0]  # the diverged run is told apart
