"""numba's inliner with one scope copy per copy of a piece's IR (unimarch.sim.kernels.inlining) compiles the
same kernels: a kernel's machine code is the same with and without it (compiled twice in one process, which
changes only numba's counters in names; rk4_run's IR and machine code, compiled in two processes, were
byte-identical)."""

from __future__ import annotations

import re

import numpy as np
import pytest

numba = pytest.importorskip("numba")

from unimarch.sim.kernels import continuous, inlining  # noqa: E402
from unimarch.sim.kernels.cache import OPTIONS  # noqa: E402


def _rhs_arguments():
    """The arguments ``unimarch.sim.batch.compiled_rhs`` passes to ``closed_loop_rhs`` for paper 4.1."""
    from unimarch.config.presets import load_preset
    from unimarch.sim.batch import compiled_rhs

    sc = load_preset("paper-4.1")
    seen = []
    real = continuous.closed_loop_rhs
    continuous.closed_loop_rhs = lambda *args: seen.append(args) or np.zeros(args[1].shape)
    try:
        y = np.ascontiguousarray(sc.initial_state.ravel(), dtype=float)
        compiled_rhs(sc.controller, sc.path)(0.5, y, np.zeros(sc.initial_state.shape[0], dtype=np.int8))
    finally:
        continuous.closed_loop_rhs = real
    return seen[0]


def _canonical(asm: str) -> str:
    """Machine code ``asm`` without what differs between two compiles of the same code in one process: numba's
    unique ids (``$12``) and the version tag of the mangled names (``B3v13``: the 13th compile of the function),
    also in the size of the string that names the function's environment."""
    asm = re.sub(r"B\d+v\d+", "Bv", re.sub(r"\$\d+", "$", asm))
    return "\n".join(line for line in asm.splitlines() if "missing Environment" not in line)


def _fresh_asm(args) -> str:
    """``closed_loop_rhs`` compiled afresh (no cache): its machine code, :func:`_canonical`."""
    fresh = numba.njit(cache=False, **OPTIONS)(continuous.closed_loop_rhs.py_func)
    fresh(*args)
    return _canonical(fresh.inspect_asm(fresh.signatures[0]))


def test_installed_on_the_tested_numba():
    # the kernels import it; a numba whose inliner differs leaves it off (this fails then: look again)
    assert inlining.installed()


def test_the_kernel_compiles_to_the_same_machine_code_with_and_without(monkeypatch):
    args = _rhs_arguments()
    shared = []
    deepcopy = inlining._SharedScopeCopy.deepcopy

    def counted(x, memo=None):
        shared.append(inlining.sharing())
        return deepcopy(x, memo)

    monkeypatch.setattr(inlining._SharedScopeCopy, "deepcopy", staticmethod(counted))
    with_it = _fresh_asm(args)
    assert sum(shared) > 10  # the pieces' blocks were copied with one scope copy
    inlining.uninstall()
    try:
        without = _fresh_asm(args)
    finally:
        inlining.install()
    assert inlining.installed()
    assert with_it == without
