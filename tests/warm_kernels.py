"""Compile the numba kernels that the test suite and the docs build call, once each, on both cores, first.

``make test`` runs this before pytest. Without it, on a fresh machine (empty kernel cache) every process
that needs a kernel before another has written it to the cache compiles it again: the two xdist workers
and the docs build (tests/test_docs.py) each compiled rk4_run, sampled_run, ... (numba does not
coordinate). Here each kernel's specialisation compiles once, in one of two processes (the cases split
longest first), and the suite and the gallery then load them from the cache. On a warm cache this costs
the two processes' imports and cache loads (a few seconds).

Each case is an ordinary run through the public API, so it compiles exactly the specialisations the
suite's runs do (the scalar kernels have two: below and from ``SWEEP_FROM`` robots). Usage:
``python -m tests.warm_kernels [processes]``.
"""

from __future__ import annotations

import os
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

def line(n, **sim):  # a line of n robots (n >= SWEEP_FROM: the closest pair by sweep, another specialisation)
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

#: case: (its CPU seconds into an empty cache, measured at load 3-4 in that order (later cases reuse the
#: callees earlier ones compiled); the code that compiles it)
CASES = {
    "closed_loop_rhs": (3, 'short("paper-4.1", method="continuous").run()'),
    "rk4_run": (29, 'short("paper-4.1", method="rk4").run()'),
    "sampled_run": (27, 'short("paper-4.1", method="sampled").run()'),
    "rk4_run, sweep": (65, 'line(24, method="rk4").run()'),
    "sampled_run, sweep": (62, 'line(24, method="sampled").run()'),
    "graph_rk4_run": (38, 'short("graph-5", method="rk4").run()'),
    "graph_rk4_run, sweep": (79, 'wedge(30, method="rk4").run()'),
    "graph_sampled_run": (34, 'short("graph-5", method="sampled").run()'),
    "graph_sampled_run, sweep": (64, 'wedge(30, method="sampled").run()'),
    "rk4_batch": (33, 'batch(2, "rk4", "scalar")'),
    "sampled_batch": (4, 'batch(2, "sampled", "scalar")'),
    "rk4_blocks": (37, 'batch(2, "rk4", "simd")'),
    "robot_lanes_rk4": (16, 'batch(1, "rk4", "lanes")'),
}


def split(cases: dict, processes: int) -> list[list[str]]:
    """The cases in ``processes`` groups, longest first to the group with the least so far."""
    groups: list[list[str]] = [[] for _ in range(processes)]
    load = [0.0] * processes
    for name in sorted(cases, key=lambda k: -cases[k][0]):
        i = load.index(min(load))
        groups[i].append(name)
        load[i] += cases[name][0]
    return [g for g in groups if g]


def main(processes: int = 2) -> int:
    t0 = time.perf_counter()
    children = []
    for group in split(CASES, processes):
        code = _HEAD + "".join(f"t = time.process_time(); {CASES[name][1]}; done({name!r}, t)\n" for name in group)
        children.append(
            (group, subprocess.Popen([sys.executable, "-c", code], env={**os.environ, "MPLBACKEND": "Agg"}))
        )
    failed = [group for group, child in children if child.wait() != 0]
    took = time.perf_counter() - t0
    print(f"warm_kernels: {len(CASES)} cases in {len(children)} processes, {took:.1f} s", file=sys.stderr)
    for group in failed:
        print(f"warm_kernels: failed: {', '.join(group)}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(int(sys.argv[1]) if len(sys.argv) > 1 else 2))
