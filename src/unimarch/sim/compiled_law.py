"""Every robot's law at a sample time through the compiled per-robot step: what the sampled-data loops call
instead of :meth:`~unimarch.model.controller.GroupController.control` where the compiled engine is taken.

The step is the live controller's (:class:`unimarch.sim.engine.HostedStep`, built from the one compiled copy
of each law piece, its arguments packed once): every robot is hosted, in the formation's breadth-first order, so an eta2
follower reads its parent's acceleration of the same instant. The path terms and eq. (17) come from the path
table (:func:`unimarch.sim.batch.path_table`, the reference functions) at the loop's sample times. The
result equals the numpy law to rounding (``tests/sim/test_compiled_law.py``), not bit for bit: the kernels'
sin/cos and operation order are their own.

Covered: the paper's laws eta1-eta3 on a tree formation, without collision avoidance. Elsewhere
:func:`compiled_law` says why not and the caller keeps the numpy law.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..model.agent import agents_for
from ..model.laws import Law
from ..model.unicycle import X, Y
from .engine import HostedStep, compiled_step, path_table

__all__ = ["CompiledLaw", "compiled_law"]


def compiled_law(controller, path, times: np.ndarray) -> tuple[CompiledLaw | None, str]:
    """The compiled group law of ``controller`` at ``times``, or None and why it cannot run.

    Parameters
    ----------
    controller : GroupController
        The law, formation, gains and commutation.
    path : ReferencePath
        The leader's path m(t).
    times : (G,) array
        The sample times the loop will ask for (seconds), row ``k`` for :meth:`CompiledLaw.control`.

    Returns
    -------
    law : CompiledLaw or None
    why : str
        Empty, or why the numpy law runs instead.
    """
    law = str(getattr(controller, "law", ""))
    if law not in ("eta1", "eta2", "eta3"):
        return None, f"the compiled step runs eta1-eta3 only (law {law})"
    if getattr(controller, "avoidance", None) is not None:
        return None, "the compiled step has no collision avoidance"
    if not controller.formation.is_tree:
        return None, "the compiled step of a sampled-data loop runs tree formations only"
    available, why = compiled_step()
    if not available:
        return None, why
    return CompiledLaw(controller, path, times), ""


class CompiledLaw:
    """:meth:`GroupController.control`'s inputs through the compiled step; build it with :func:`compiled_law`.

    Parameters
    ----------
    controller : GroupController
    path : ReferencePath
    times : (G,) array
        Sample times (seconds).
    """

    def __init__(self, controller, path, times: np.ndarray) -> None:
        f = controller.formation
        self.controller, self.path = controller, path
        c = controller.commutation
        self.times = np.asarray(times, dtype=float)
        self.table = path_table(path, self.times, c.theta_reading, c.eta4_reading)
        self.order = np.array(f.order, dtype=np.int64)  # parents before their followers
        rank = np.empty(f.n, dtype=np.int64)
        rank[self.order] = np.arange(f.n)
        parents = np.array(f.parents, dtype=np.int64)[self.order]
        leader = parents < 0
        self.parent = np.where(leader, self.order, parents)  # the leader reads itself (never used)
        every = agents_for(controller)
        agents = [every[k] for k in self.order]
        self.step = HostedStep(
            Law(controller.law),
            controller.gains,
            c,
            leader=leader,
            parent_row=np.where(leader, -1, rank[np.maximum(parents, 0)]),
            offset=np.array([a.offset for a in agents], dtype=float),
            required=[a.required for a in agents],
        )
        self.active = np.ones(f.n, dtype=bool)
        self._unused = np.full((f.n, 2), np.nan)  # every parent is hosted: its z', z'' are read in the step

    def control(self, state: np.ndarray, mode: np.ndarray, row: int) -> np.ndarray:
        """Every robot's ``[u, w]`` ``(n, 2)`` at ``times[row]`` (array order, as ``GroupController.control``).

        Parameters
        ----------
        state : (n, 4)
            ``[x, y, xi, theta]`` per robot, array order.
        mode : (n,) int
            :class:`~unimarch.model.switching.Mode` per robot.
        row : int
            The sample time's row of ``times``.

        Returns
        -------
        (n, 2) ndarray
            ``[u, w]`` per robot (m/s^2, rad/s), array order.

        Raises
        ------
        SimulationError
            A non-finite input (the numpy law is asked again for the reference's error).
        InputError
            A signal the law needs is nan (e.g. a path term).
        """
        o = self.order
        st = np.ascontiguousarray(state[o], dtype=float)
        pred = np.ascontiguousarray(state[self.parent][:, [X, Y]])
        got, _, _, missing = self.step(
            st, np.asarray(mode, np.int8)[o], self.active, pred, self._unused, self._unused, self.table, row
        )
        inputs = np.empty((o.size, 2))
        inputs[o] = got
        bad = 0 if missing is None else int(np.bitwise_or.reduce(missing))
        if bad or not np.all(np.isfinite(inputs)):
            self._reference(state, mode, row)  # raises the reference's error
            raise InputError(
                f"the compiled law gave a non-finite input where the numpy law did not (missing-signal "
                f"bits {bad}); set simulation.engine = 'numpy'"
            )
        return inputs

    def _reference(self, state, mode, row) -> None:
        m, dm, ddm = self.path.evaluate(float(self.times[row]))
        self.controller.control(state, mode, m, dm, ddm)
