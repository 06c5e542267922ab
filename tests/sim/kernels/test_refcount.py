"""The step loop of the scalar RK4 kernel holds no reference counting (its optimised LLVM IR).

An array that a metric point takes from the run's record inside the step loop kept an ``NRT_incref`` /
``NRT_decref`` pair (atomic) there per array and step: five a step cost a metrics-only paper-4.1 run
~0.8 ms of ~4.7 (docs/performance.md, fifth session). ``rk4_loop`` takes them once before the loop
(``hold``). numba's pruning of such pairs depends on the shape of the code around them, so an edit of a
kernel can bring them back without changing a result: this test compiles ``rk4_run`` afresh (no cache:
a cached kernel has no IR; 10-15 CPU-s, hence ``slow``) and counts the calls inside the function's largest
loop. Before the change: 6 ``NRT_incref`` and 5 ``NRT_decref`` call sites there (numba 0.68.1).
"""

from __future__ import annotations

import re

import numpy as np
import pytest

numba = pytest.importorskip("numba")

from tests.cycles import cycles  # noqa: E402
from unimarch.sim.kernels.cache import OPTIONS  # noqa: E402
from unimarch.sim.kernels.scalar import rk4_run  # noqa: E402


def _blocks(body: list[str]) -> dict[str, list[str]]:
    blocks, current = {"entry": []}, "entry"
    for line in body:
        label = re.match(r'^"?([\w.$\-]+)"?:', line)
        if label:
            current = label.group(1)
            blocks[current] = []
        else:
            blocks[current].append(line)
    return blocks


def _loops(blocks: dict[str, list[str]]) -> list[list[str]]:
    """The control-flow graph's strongly connected components with a cycle."""
    succ = {
        b: [t for t in re.findall(r'label %"?([\w.$\-]+)"?', "\n".join(lines)) if t in blocks]
        for b, lines in blocks.items()
    }
    return cycles(succ)


def _function(ir: str, name: str) -> list[str]:
    lines = ir.splitlines()
    for i, line in enumerate(lines):
        if line.startswith("define ") and re.search(rf"@\"?_ZN[\w$]*{name}", line):
            end = lines.index("}", i)
            return lines[i + 1 : end]
    raise AssertionError(f"no function {name} in the IR")


@pytest.mark.slow
def test_the_step_loop_of_rk4_run_has_no_reference_counting():
    from unimarch.config.presets import load_preset
    from unimarch.sim import batch as B
    from unimarch.sim.kernels.layout import RK4Grid
    from unimarch.sim.kernels.scalar import Recording

    sc = load_preset("paper-4.1")
    c, p, x0 = sc.controller, sc.path, sc.initial_state
    grid = B.Grid.build("rk4", 0.01, dt=0.001, output_dt=0.002, control_period=0.02)
    tables, index = B._tables([c], [p], grid)
    runs, law = B._runs([c], np.ascontiguousarray(x0[None], dtype=float), index, B._bodies(None, 1))
    n = x0.shape[0]
    none = Recording(
        states=np.zeros((1, 0, n, 4)),
        inputs=np.zeros((1, 0, n, 2)),
        modes=np.zeros((1, 0, n), dtype=np.int8),
        sample_states=np.zeros((1, 0, n, 4)),
        sample_inputs=np.zeros((1, 0, n, 2)),
        sample_figures=np.zeros((1, 0, 2)),
        sample_pairs=np.zeros((1, 0, 2), dtype=np.int64),
    )
    # the kernel's own code and compiler (its loop vectoriser off), compiled here
    pipeline = rk4_run._compiler.pipeline_class
    fresh = numba.njit(cache=False, pipeline_class=pipeline, **OPTIONS)(rk4_run.py_func)
    kg = RK4Grid(h=grid.h, steps=grid.steps, every=grid.every)
    fresh(0, runs, law, B.kernel_formation(c.formation), tables, kg, none, B._outcome((1,), n, 0))
    body = _function(fresh.inspect_llvm(fresh.signatures[0]), "rk4_run")
    blocks = _blocks(body)
    loops = _loops(blocks)
    step = max(loops, key=len)  # the step loop with every loop nested in it
    text = "\n".join(line for b in step for line in blocks[b])
    assert len(step) > 100  # the step loop, not an inner one
    increfs = text.count("@NRT_incref(")
    decrefs = text.count("@NRT_decref(")
    assert (increfs, decrefs) == (0, 0), f"{increfs} NRT_incref, {decrefs} NRT_decref in rk4_run's step loop"
