"""numba's compiler with every pointer argument of the compiled function marked ``noalias``.

A lane loop that reads some twenty rows of the block's arrays and writes six (:func:`.simd._robot`) needs
LLVM's run-time alias checks to vectorise: one comparison per pair of a written and another row, ~170, over
LLVM's limit, so it stayed scalar; with the limit raised it vectorised but the checks cost as much as the
loop (measured: docs/performance.md, "Issue 23, sixth session"). numba passes a function's arrays (also
inside a record) as flattened arguments, the data pointer one of them; ``noalias`` on them tells LLVM that
no two of them reach the same memory written in the call, so the loop vectorises without checks.

Only for functions whose arrays written in the call reach it through one argument each and are not read
through another: two arguments may be views of the same data (a record holds the state and its flat view)
as long as the function writes through neither or reads and writes through the same one. The reference
counts are safe: the caller holds a reference to every array for the whole call.
"""

from __future__ import annotations

import numba.core.compiler

__all__ = ["NoAliasCompiler"]


class NoAliasCompiler(numba.core.compiler.Compiler):
    """numba's compiler with ``Flags.noalias`` set (numba's own option, not offered by ``njit``): the
    calling convention then marks the function's pointer arguments ``noalias`` (and ``nocapture``)."""

    def __init__(self, typingctx, targetctx, library, args, return_type, flags, locals):
        flags = flags.copy()
        flags.noalias = True
        super().__init__(typingctx, targetctx, library, args, return_type, flags, locals)
