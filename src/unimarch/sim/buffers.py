"""Zeroed arrays carved out of one allocation.

A recorded run's arrays (states, inputs, modes, the metric samples: ~5 MB for the paper's 20 s at 1 ms)
as separate ``np.zeros`` are separate ``mmap`` s wherever the C allocator does not serve them from its
heap, and the first touch of each page is a page fault: 1 335 faults per call (~1 ms of a ~5 ms run)
where a loop drops each result before the next call (docs/performance.md, "Issue 23, sixth session").
One allocation of 4 MiB or more is one that numpy advises the kernel to back with huge pages
(``MADV_HUGEPAGE``, where transparent huge pages are on ``madvise``), a fault per 2 MiB.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["packed_zeros"]

#: each array starts on a multiple of this many bytes (a cache line; any dtype's alignment)
ALIGN = 64


def packed_zeros(*specs: tuple[tuple[int, ...], type | np.dtype]) -> list[np.ndarray]:
    """Zeroed C-contiguous arrays of the ``(shape, dtype)`` specs, views of one zeroed buffer, in order.

    Each is writeable and disjoint from the others; together they keep the buffer alive (as any view)."""
    layout, size = [], 0
    for shape, dtype in specs:
        dt = np.dtype(dtype)
        # not np.prod (~3 us a call, 7 arrays a run); int() of each: numpy integers would keep their own width
        nbytes = math.prod(int(d) for d in shape) * dt.itemsize
        layout.append((size, nbytes, tuple(shape), dt))
        size += -(-nbytes // ALIGN) * ALIGN
    buffer = np.zeros(size + ALIGN, dtype=np.uint8)
    start = -buffer.ctypes.data % ALIGN  # the buffer itself aligned too
    return [buffer[start + o : start + o + nbytes].view(dt).reshape(shape) for o, nbytes, shape, dt in layout]
