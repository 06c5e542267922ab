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
without it (``tests/sim/kernels/test_inlining.py`` compares the IR of a kernel). Where numba's code is not
the one this was written for (``inline_ir`` not copying blocks with ``copy.deepcopy``), nothing is changed.
"""

from __future__ import annotations

import copy
import inspect
import threading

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


def install() -> bool:
    """Make ``InlineWorker.inline_ir`` copy the blocks of this package's pieces with one scope copy per
    copy of the IR (idempotent); returns :func:`installed`."""
    global _installed
    if _installed:
        return True
    from numba.core import inline_closurecall as icc

    original = icc.InlineWorker.inline_ir
    try:
        source = inspect.getsource(original)
    except (OSError, TypeError):
        return False
    if getattr(icc, "copy", None) is not copy or "copy.deepcopy(the_ir.blocks[block_label])" not in source:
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
