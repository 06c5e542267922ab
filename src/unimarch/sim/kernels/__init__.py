"""Compiled (numba) kernels of the closed loop; the Python side that drives them is :mod:`unimarch.sim.batch`.

The numpy methods (:mod:`unimarch.sim.rk4`, :mod:`unimarch.sim.sampled`, :mod:`unimarch.sim.continuous`
with :mod:`unimarch.model.laws` and :mod:`unimarch.model.switching`) are the readable reference; the
kernels compute the same closed loop and agree with it to rounding (``tests/sim/test_batch.py`` checks <= 1e-9
on states for every law, mode and reading, including runs that switch).

Modules, lowest first
---------------------
* :mod:`.notice` - the first-compile notice (:func:`compile_notice`; imports no numba);
* :mod:`.cache` - the on-disk kernel cache keyed by a hash of these sources; the ``@compiled``/``@inline``
  decorators every kernel uses; the listener that passes numba's compile events to the notice;
* :mod:`.layout` - the name of every table column, metric slot, status field, law and mode code;
* :mod:`.trig` - sin/cos that vectorise (Cody-Waite reduction, fdlibm polynomials);
* :mod:`.law` - the law pieces, one compiled copy each: the leader's and followers' brackets of (7)-(9),
  ``A`` and ``A^{-1}`` (4), eta4 (15) with the wrapped or raw heading error, rule (16) with hysteresis, the
  divergence check;
* :mod:`.metrics` - what a metric point accumulates: the formation error (6), J, the peaks, settling, the
  closest pair and the contacts;
* :mod:`.integrate` - the one RK4 loop (the family supplies its vector field, rule (16), its output point
  and its stop as functions of its record), the time in eta4, the exact zero-order-hold step;
* the families, each calling the pieces above: :mod:`.scalar` (one run per call, RK4 or
  sampled-data ZOH; the only kernels that record trajectories and the switch log), :mod:`.simd` (blocks
  of up to 256 metrics-only RK4 runs on the vector lanes), :mod:`.lanes` (one large formation with the
  robots on the vector lanes), :mod:`.continuous` (the right-hand side for scipy's solver), :mod:`.agent`
  (one robot's control step and the steps of the robots a live controller hosts, for ``unimarch live``).

Path terms and eq. (17) come in as a table computed by the reference functions themselves
(:func:`unimarch.sim.batch.path_table`), so every path kind and both readings of (17) are supported and
the same numbers enter both engines. Law, readings and flags are run-time values, so each entry point
compiles once per machine (and source version); importing a module compiles nothing.

:func:`compile_notice` (importable from here without importing numba) has ``say`` called once per
process just before the first kernel that is not in the on-disk cache compiles.
"""

from __future__ import annotations

from .notice import compile_notice

__all__ = ["compile_notice"]
