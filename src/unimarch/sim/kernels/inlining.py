"""numba's inlining of this package's ``@inline`` pieces, without its copies of the scope per block.

At every call site of an ``inline="always"`` function numba copies the callee's IR twice
(``numba.core.inline_closurecall.InlineWorker.inline_ir``: a ``copy.deepcopy`` of each block), and the
deep copy of a block copies the whole scope of the function again (``ir.Var.__deepcopy__`` copies the
variable's scope, and the scope holds every variable): blocks x variables per copy, at every level of
nested pieces. That was half of numba's inlining pass in the kernels' compile (``rk4_run``: 2.1 of ~10
CPU-s, profiled).

:func:`install` makes the blocks of one such copy share one copy of the scope, while ``inline_ir`` copies
a piece of this package; each block is otherwise copied as before, and numba's own code does the rest.
The copies are equal either way (numba's copies of the scope are equal to each other), and the compiled
kernels are the same: ``rk4_run``'s optimised LLVM IR and machine code are byte-identical with and
without it (``tests/sim/kernels/test_inlining.py`` compares a kernel's machine code). Where numba's code is not
the one this was written for (``inline_ir`` without a nested ``copy_ir`` that calls ``copy.deepcopy``), nothing is
changed.
"""

from __future__ import annotations

import copy
import threading
import types

__all__ = ["install", "uninstall", "installed", "sharing"]

_PACKAGE = __package__.split(".")[0] + "."
_state = threading.local()  # the scopes copied so far by the current inline_ir call (None: not sharing)
_installed = False


class _SharedScopeCopy:
    """The ``copy`` module as ``inline_closurecall`` sees it, whose ``deepcopy`` of a block reuses the copy of
    the block's scope that an earlier block of the same ``inline_ir`` call made."""

    def __getattr__(self, name):
        return getattr(copy, name)

    @staticmethod
    def deepcopy(x, memo=None):
        scopes = getattr(_state, "scopes", None)
        scope = getattr(x, "scope", None)
        if scopes is None or memo is not None or scope is None:
            return copy.deepcopy(x, memo)
        memo = {}
        known = scopes.get(id(scope))
        if known is not None:
            memo[id(scope)] = known[1]
        out = copy.deepcopy(x, memo)
        if known is None and id(scope) in memo:
            scopes[id(scope)] = (scope, memo[id(scope)])  # the original held: its id stays its own
        return out


def sharing() -> bool:
    """True while an ``inline_ir`` call on a piece of this package copies blocks with one scope copy."""
    return getattr(_state, "scopes", None) is not None


def installed() -> bool:
    """Whether :func:`install` changed numba's inliner (False where numba's code differs from the expected)."""
    return _installed


def _copies_blocks_with_deepcopy(inline_ir) -> bool:
    """Whether numba's ``inline_ir`` is the code this was written for: its nested ``copy_ir`` calls
    ``copy.deepcopy`` (read from the code object, not the source: no file read at import)."""
    code = getattr(inline_ir, "__code__", None)
    if code is None:
        return False
    nested = (c for c in code.co_consts if isinstance(c, types.CodeType))
    return any(c.co_name == "copy_ir" and {"copy", "deepcopy", "blocks"} <= set(c.co_names) for c in nested)


def install() -> bool:
    """Make ``InlineWorker.inline_ir`` copy the blocks of this package's pieces with one scope copy per
    copy of the IR (idempotent); returns :func:`installed`."""
    global _installed
    if _installed:
        return True
    from numba.core import inline_closurecall as icc

    original = icc.InlineWorker.inline_ir
    if getattr(icc, "copy", None) is not copy or not _copies_blocks_with_deepcopy(original):
        return False

    def inline_ir(self, caller_ir, block, i, callee_ir, callee_freevars, arg_typs=None):
        func = getattr(getattr(callee_ir, "func_id", None), "func", None)
        ours = getattr(func, "__module__", "").startswith(_PACKAGE)
        if not ours or sharing():
            return original(self, caller_ir, block, i, callee_ir, callee_freevars, arg_typs=arg_typs)
        _state.scopes = {}
        try:
            return original(self, caller_ir, block, i, callee_ir, callee_freevars, arg_typs=arg_typs)
        finally:
            _state.scopes = None

    inline_ir.__wrapped__ = original
    icc.copy = _SharedScopeCopy()
    icc.InlineWorker.inline_ir = inline_ir
    _installed = True
    return True


def uninstall() -> None:
    """Give numba its own ``inline_ir`` and ``copy`` back (for comparisons: :func:`install` does it again)."""
    global _installed
    if not _installed:
        return
    from numba.core import inline_closurecall as icc

    icc.InlineWorker.inline_ir = icc.InlineWorker.inline_ir.__wrapped__
    icc.copy = copy
    _installed = False
