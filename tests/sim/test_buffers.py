"""packed_zeros: zeroed, aligned, disjoint views of one buffer, of the asked shapes and dtypes."""

from __future__ import annotations

import numpy as np
import pytest

from unimarch.sim.buffers import ALIGN, packed_zeros

SPECS = [((2, 5, 3, 4), np.float64), ((3,), np.int8), ((0, 4), np.float64), ((7, 2), np.int64), ((1, 1), np.int8)]


def test_shapes_dtypes_zeroed_aligned_contiguous():
    arrays = packed_zeros(*SPECS)
    assert len(arrays) == len(SPECS)
    for a, (shape, dtype) in zip(arrays, SPECS, strict=True):
        assert a.shape == shape and a.dtype == np.dtype(dtype)
        assert a.flags.c_contiguous and a.flags.writeable and a.flags.aligned
        assert a.ctypes.data % ALIGN == 0 or a.size == 0
        assert not a.any()
    base = {id(a.base.base if a.base is not None and a.base.base is not None else a.base) for a in arrays}
    assert len(base) == 1  # one allocation


def test_views_are_disjoint():
    arrays = packed_zeros(*SPECS)
    for k, a in enumerate(arrays):
        a[...] = -1 if a.dtype.kind != "u" else 255
        for other in arrays[k + 1 :]:
            assert not other.any() or other.size == 0
    for k, a in enumerate(arrays):
        for b in arrays[k + 1 :]:
            assert not np.shares_memory(a, b)


@pytest.mark.parametrize("n", [0, 1])
def test_empty_and_single(n):
    arrays = packed_zeros(*([((n, 3), np.float64)] * 2))
    assert [a.shape for a in arrays] == [(n, 3), (n, 3)]


def test_numpy_integer_dimensions_are_sized_as_python_ints():
    # a narrow or unsigned numpy integer in a shape must not overflow or turn the size into a float
    specs = [
        ((np.uint8(200), np.uint8(200)), np.int8),
        ((np.int32(70), np.int64(3)), float),
        ((2, np.uint64(3)), np.int64),
    ]
    arrays = packed_zeros(*specs)
    assert [a.shape for a in arrays] == [(200, 200), (70, 3), (2, 3)]
    assert [a.nbytes for a in arrays] == [40000, 70 * 3 * 8, 2 * 3 * 8]
    for k, a in enumerate(arrays):
        for b in arrays[k + 1 :]:
            assert not np.shares_memory(a, b)
