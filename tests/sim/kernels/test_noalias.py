"""kernels/noalias.py: numba's compiler with the compiled function's pointer arguments marked noalias."""

from __future__ import annotations

import re

import numpy as np
import pytest

numba = pytest.importorskip("numba")

from unimarch.sim.kernels.cache import OPTIONS  # noqa: E402
from unimarch.sim.kernels.noalias import NoAliasCompiler  # noqa: E402


def _add_rows(out, a, b):
    for i in range(out.shape[1]):
        out[0, i] = a[0, i] + b[1, i]
        out[1, i] = a[1, i] * b[0, i]


def _definition(fn) -> str:
    ir = fn.inspect_llvm(fn.signatures[0])
    return next(line for line in ir.splitlines() if line.startswith("define") and "_add_rows" in line)


def test_the_compiler_marks_the_arrays_noalias_and_computes_the_same():
    plain = numba.njit(cache=False, **OPTIONS)(_add_rows)
    marked = numba.njit(cache=False, pipeline_class=NoAliasCompiler, **OPTIONS)(_add_rows)
    a, b = np.arange(32.0).reshape(2, 16), np.linspace(-1.0, 1.0, 32).reshape(2, 16)
    out_plain, out_marked = np.zeros((2, 16)), np.zeros((2, 16))
    plain(out_plain, a, b)
    marked(out_marked, a, b)
    assert np.array_equal(out_plain, out_marked)
    # the data pointer of each array (and every other pointer argument) is noalias; without the
    # compiler, none is
    assert len(_noalias_arguments(marked)) >= 3
    assert _noalias_arguments(plain) == []


def _noalias_arguments(fn) -> list[str]:
    """The arguments marked noalias, other than numba's return and exception pointers (always marked)."""
    return [a for a in re.findall(r"ptr noalias [^,]*%([\w.]+)", _definition(fn)) if a not in ("retptr", "excinfo")]
