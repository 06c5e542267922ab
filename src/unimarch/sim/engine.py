"""The compiled engine as the other layers use it: only :mod:`unimarch.sim` imports :mod:`unimarch.sim.kernels`.

* :func:`compile_notice` -- the first-compile notice every command installs (imports no numba);
* for the live controllers (:mod:`unimarch.live.agents`, :mod:`unimarch.live.controller`): the per-robot step
  (:func:`compiled_step`), rule (16) on the hosted robots (:func:`hosted_modes`), the path table's width
  (:data:`TABLE_COLUMNS`, the rows of :func:`unimarch.sim.batch.path_table`), a law's code (:func:`law_code`)
  and the gains row (:func:`unimarch.sim.batch.gain_row`).
"""

from __future__ import annotations

from .batch import gain_row, path_table
from .kernels.layout import LAW_CODES, TABLE_COLUMNS
from .kernels.notice import compile_notice

__all__ = ["compile_notice", "compiled_step", "hosted_modes", "law_code", "gain_row", "path_table", "TABLE_COLUMNS"]


def law_code(law) -> int:
    """The kernels' code of a :class:`~unimarch.model.laws.Law`."""
    return LAW_CODES[law]


def compiled_step():
    """The compiled per-robot step's module (:mod:`unimarch.sim.kernels.agent`), if it imports.

    Returns
    -------
    kernel : module or None
        The step (``agent_command``, ``hosted_laws`` and their signal layout), or None where numba (a core
        dependency) fails to import.
    why : str
        Why it is None (empty otherwise).
    """
    try:
        from .kernels import agent as kernel
    except Exception as exc:   # numba is a core dependency; a broken install must still leave the reference
        return None, f"the compiled step is unavailable ({type(exc).__name__}: {exc}); using the numpy laws"
    return kernel, ""


def hosted_modes(mode, xi, delta: float, delta_exit: float, min_dwell: float, t: float, eta4_since) -> None:
    """Rule (16) on each hosted robot's own ``xi``, in place, with the minimum dwell in eta4
    (:func:`unimarch.sim.kernels.agent.hosted_modes`, compiled)."""
    from .kernels.agent import hosted_modes as kernel

    kernel(mode, xi, delta, delta_exit, min_dwell, t, eta4_since)
