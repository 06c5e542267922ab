"""Compile the numba kernels that the test suite and the docs build call, once each, on both cores, first.

``make test`` runs this before pytest. Without it, on a fresh machine (empty kernel cache) every process
that needs a kernel before another has written it to the cache compiles it again: the two xdist workers
and the docs build (tests/test_docs.py) each compiled rk4_run, sampled_run, ... (numba does not
coordinate). Here each kernel's specialisation compiles once, in one of two processes (the cases handed
out longest first, each process taking the next one when it is done with its last), and the suite and the
gallery then load them from the cache. On a warm cache this costs the two processes' imports and cache
loads (a few seconds).

Each case is an ordinary run through the public API, so it compiles exactly the specialisations the
suite's runs do (the scalar kernels come in two: below and from ``SWEEP_FROM`` robots, ``*_swept``). Usage:
``python -m tests.warm_kernels [processes]``.
"""

from __future__ import annotations

import os
import selectors
import subprocess
import sys
import time

_HEAD = """
import sys, time
import numpy as np
from unimarch.config.presets import load_preset
from unimarch.config.scenario import Scenario

def done(case, t):
    print(f"warm_kernels: {case}: {time.process_time() - t:.1f} CPU-s", file=sys.stderr, flush=True)

def short(name, **sim):
    s = load_preset(name).to_dict()
    s["simulation"].update(t_final=0.05, **sim)
    return Scenario.from_dict(s)

def line(n, **sim):  # a line of n robots (n >= SWEEP_FROM: the closest pair by the sweep, the *_swept kernels)
    s = load_preset("paper-4.1").to_dict()
    s["formation"] = {"kind": "line", "spacing": 0.3}
    s["robots"] = [{"x": -0.3 * (n - 1 - k), "y": 0.03 * (k % 3 - 1), "xi": 0.0, "theta": 0.0} for k in range(n)]
    s["simulation"].update(t_final=0.05, **sim)
    return Scenario.from_dict(s)

def wedge(n, **sim):  # a formation graph of n robots
    s = load_preset("paper-4.1").to_dict()
    s["formation"] = {"kind": "wedge", "spacing": 0.3, "neighbours": "two-ahead"}
    s["robots"] = [{"x": -0.2 * (n - 1 - k), "y": 0.15 * (k % 5 - 2), "xi": 0.0, "theta": 0.0} for k in range(n)]
    s["simulation"].update(t_final=0.05, **sim)
    return Scenario.from_dict(s)

def batch(runs, method, kernel, n=3):
    from unimarch.sim.batch import run_batch
    s = short("paper-4.1") if n == 3 else line(n)
    c, p, x = s.controller, s.path, s.initial_state
    run_batch([c] * runs, [p] * runs, np.repeat(x[None], runs, 0), method=method, t_final=0.05, kernel=kernel)
"""

#: case: (its CPU seconds into an empty cache, each alone: benchmarks/run.py's COMPILE_CASES in an A-B against
#: 37bfd06 at load 1.0, 2026-12-25 14:56-15:00 (docs/performance.md, "Issue 23, seventh session"), only the order
#: the cases are handed out in (longest first) depends on them; the code that compiles it. The sampled kernel
#: from SWEEP_FROM robots: test_layout's 50-robot line and, in a process of its own, test_budget_memory's
#: 300-robot sampled run (left out, it compiled there: 50 instead of 4 CPU-s). A batch of scalar runs calls the
#: run's kernel on threads (unimarch.sim.run_threads): nothing more to compile.
CASES = {
    "closed_loop_rhs": (2, 'short("paper-4.1", method="continuous").run()'),
    "rk4_run": (8, 'short("paper-4.1", method="rk4").run()'),
    "sampled_run": (12, 'short("paper-4.1", method="sampled").run()'),
    "rk4_run_swept": (10, 'line(24, method="rk4").run()'),
    "sampled_run_swept": (10, 'line(24, method="sampled").run()'),
    "graph_rk4_run": (10, 'short("graph-5", method="rk4").run()'),
    "graph_rk4_run_swept": (10, 'wedge(30, method="rk4").run()'),
    "graph_sampled_run": (11, 'short("graph-5", method="sampled").run()'),
    "graph_sampled_run_swept": (10, 'wedge(30, method="sampled").run()'),
    "rk4_blocks": (14, 'batch(2, "rk4", "simd")'),
    "robot_lanes_rk4": (9, 'batch(1, "rk4", "lanes")'),
}

#: a process's loop: each line of its stdin names a case; it runs it and answers "ok <case>" or "failed <case>"
_LOOP = """
import traceback
for _line in sys.stdin:  # names of its own: the cases' code runs in these globals (line() is a helper)
    _case = _line.rstrip("\\n")
    _t = time.process_time()
    try:
        exec(CODE[_case])
        _status = "ok"
    except BaseException:
        traceback.print_exc()
        _status = "failed"
    done(_case, _t)
    print(_status, _case, flush=True)
"""


def order(cases: dict) -> list[str]:
    """The cases longest first: each process takes the next one when it is done with its last."""
    return sorted(cases, key=lambda k: -cases[k][0])


def main(processes: int = 2) -> int:
    t0 = time.perf_counter()
    queue = order(CASES)
    codes = {name: code for name, (_, code) in CASES.items()}
    code = _HEAD + f"CODE = {codes!r}\n" + _LOOP
    env = {**os.environ, "MPLBACKEND": "Agg"}
    children = [
        subprocess.Popen(
            [sys.executable, "-c", code], env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
        )
        for _ in range(max(1, min(processes, len(queue))))
    ]
    running: dict = {}  # child -> the case it runs
    failed: list[str] = []

    sel = selectors.DefaultSelector()

    def feed(child) -> None:
        if queue:
            running[child] = queue.pop(0)
            child.stdin.write(running[child] + "\n")
            child.stdin.flush()
        else:  # nothing left: the process ends
            running.pop(child, None)
            sel.unregister(child.stdout)
            child.stdin.close()

    with sel:
        for child in children:
            sel.register(child.stdout, selectors.EVENT_READ, child)
            feed(child)
        while running:
            for key, _ in sel.select():
                child = key.data
                answer = child.stdout.readline().split(" ", 1)
                if len(answer) != 2:  # the process ended without an answer: its case failed
                    sel.unregister(child.stdout)
                    failed.append(running.pop(child))
                    continue
                if answer[0] != "ok":
                    failed.append(answer[1].rstrip("\n"))
                feed(child)
    rcs = [child.wait() for child in children]
    took = time.perf_counter() - t0
    print(f"warm_kernels: {len(CASES)} cases in {len(children)} processes, {took:.1f} s", file=sys.stderr)
    if failed:
        print(f"warm_kernels: failed: {', '.join(failed)}", file=sys.stderr)
    return 1 if failed or any(rcs) else 0


if __name__ == "__main__":
    sys.exit(main(int(sys.argv[1]) if len(sys.argv) > 1 else 2))
