"""sin and cos for the kernels: a Cody-Waite reduction with the fdlibm kernel polynomials.

glibc's sin/cos are scalar calls and numba's SVML path needs an SVML-patched llvmlite (the PyPI wheel is
not; installing ``icc-rt`` does not switch it on, measured), so a loop that calls them does not
vectorise. :func:`reduced_sincos` is branch-free (~1 ulp for |x| < 1e5 rad), so LLVM vectorises loops over
it; beyond 1e5 rad both forms fall back to libm.
"""

from __future__ import annotations

import math

import numpy as np

from .cache import compiled, inline
from .layout import THETA

__all__ = ["reduced_sincos", "sincos", "vsincos", "sincos_rows", "shifted_sincos_rows", "LIBM_BEYOND"]

_PIO2_1, _PIO2_2 = 1.57079632673412561417e00, 6.07710050630396597660e-11
_PIO2_2T = 2.02226624879595063154e-21
_INV_PIO2 = 6.36619772367581382433e-01
_S1, _S2, _S3 = -1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04
_S4, _S5, _S6 = 2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10
_C1, _C2, _C3 = 4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05
_C4, _C5, _C6 = -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11
#: |x| from which libm is used (the reduction's three-part pi/2 is exact enough below)
LIBM_BEYOND = 1e5


@inline
def reduced_sincos(x):
    """(cos, sin) of ``x`` for |x| < :data:`LIBM_BEYOND`, branch-free."""
    q = np.floor(x * _INV_PIO2 + 0.5)
    r = ((x - q * _PIO2_1) - q * _PIO2_2) - q * _PIO2_2T
    z = r * r
    sr = r + r * z * (_S1 + z * (_S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))))
    cr = 1.0 - 0.5 * z + z * z * (_C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6)))))
    m = q - 4.0 * np.floor(q * 0.25)
    odd = (m == 1.0) | (m == 3.0)
    sv = cr if odd else sr
    cv = sr if odd else cr
    return (-cv if (m == 1.0) | (m == 2.0) else cv), (-sv if m >= 2.0 else sv)


@inline
def sincos(x):
    """(cos, sin) of one angle: :func:`reduced_sincos`, libm beyond :data:`LIBM_BEYOND`."""
    if not abs(x) < LIBM_BEYOND:
        return math.cos(x), math.sin(x)
    return reduced_sincos(x)


# The one loop form of sin/cos: the libm fallback in a second loop keeps the first one vectorisable.
@compiled
def vsincos(x, c, s):
    """cos and sin of every element of the 1-D array ``x`` into ``c`` and ``s`` (vectorised)."""
    for b in range(x.shape[0]):
        c[b], s[b] = reduced_sincos(x[b])
    for b in range(x.shape[0]):  # not in the loop above: a branch there would stop vectorisation
        if not abs(x[b]) < LIBM_BEYOND:
            c[b] = math.cos(x[b])
            s[b] = math.sin(x[b])


@inline
def sincos_rows(state, cs, sn):
    """cos and sin of every robot's heading ``state[k, THETA]`` (one robot per row)."""
    for k in range(state.shape[0]):
        cs[k], sn[k] = sincos(state[k, THETA])


@inline
def shifted_sincos_rows(state, c0, s0, d, step, cs, sn):
    """cos, sin of each robot's stage angle ``state[k, THETA] = theta_k + step * d[k, THETA]``.

    RK4's stages move theta by ``step * w`` with ``|step * w|`` small; there sin and cos of the shift are
    short Taylor series (truncation < 3e-19 for shifts up to 0.1 rad), and the addition formula with
    ``c0``, ``s0`` (cos, sin of theta_k) gives the stage's: one sin/cos pair per robot and step serves all
    four stages. Larger shifts use libm on the stage angle. Agreement with direct evaluation: a few ulp.
    """
    for k in range(state.shape[0]):
        shift = step * d[k, THETA]
        if abs(shift) < 0.1:
            # Taylor to d^9 / d^10, Estrin's scheme for a short dependency chain (the stages are latency-bound)
            d2 = shift * shift
            d4 = d2 * d2
            sd = shift * ((1.0 - d2 * (1.0 / 6.0)) + d4 * ((1.0 / 120.0 - d2 * (1.0 / 5040.0)) + d4 * (1.0 / 362880.0)))
            cd = (1.0 - d2 * 0.5) + d4 * (
                (1.0 / 24.0 - d2 * (1.0 / 720.0)) + d4 * (1.0 / 40320.0 - d2 * (1.0 / 3628800.0))
            )
            cs[k] = c0[k] * cd - s0[k] * sd
            sn[k] = s0[k] * cd + c0[k] * sd
        else:
            cs[k] = math.cos(state[k, THETA])
            sn[k] = math.sin(state[k, THETA])
