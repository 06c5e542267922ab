"""The compiled engine as the other layers use it: only :mod:`unimarch.sim` imports :mod:`unimarch.sim.kernels`.

* :func:`compile_notice` -- the first-compile notice every command installs (imports no numba);
* for the live controllers (:mod:`unimarch.live.agents`, :mod:`unimarch.live.controller`): the compiled
  per-robot step with its arguments packed once, for the robots one process hosts (:class:`HostedStep`) or
  one robot (:class:`AgentStep`), whether it is available (:func:`compiled_step`), rule (16) on the hosted
  robots (:func:`hosted_modes`), and the path table's rows (:func:`path_table`, what both steps read).

The callers pass the law's objects (:class:`~unimarch.model.laws.Law`, gains, commutation, the signal names
of :data:`~unimarch.model.laws.REQUIRED_INFORMATION`) and plain arrays; the kernels' codes, signal columns and
bit masks stay here.
"""

from __future__ import annotations

import numpy as np

from .batch import gain_row, path_table
from .kernels.layout import LAW_CODES
from .kernels.notice import compile_notice

__all__ = ["compile_notice", "compiled_step", "HostedStep", "AgentStep", "hosted_modes", "path_table"]


def compiled_step() -> tuple[bool, str]:
    """Whether the compiled per-robot step (:mod:`unimarch.sim.kernels.agent`) imports.

    Returns
    -------
    available : bool
        False where numba (a core dependency) fails to import.
    why : str
        Why it is unavailable (empty otherwise).
    """
    try:
        from .kernels import agent  # noqa: F401
    except Exception as exc:  # numba is a core dependency; a broken install must still leave the reference
        return False, f"the compiled step is unavailable ({type(exc).__name__}: {exc}); using the numpy laws"
    return True, ""


def _bits(kernel, required) -> int:
    """The step's mask of the signals a robot's law needs (names of ``REQUIRED_INFORMATION``)."""
    return sum(kernel.SIGNAL_BITS[name] for name in required if name in kernel.SIGNAL_BITS)


def _common(law, gains, commutation):
    from .kernels import agent as kernel

    return kernel, LAW_CODES[law], commutation.angle_error == "raw", gain_row(gains)


class HostedStep:
    """The compiled step of the robots one process hosts, each with one parent, rows in hosting order (a
    hosted parent's row before its followers'): :meth:`unimarch.model.agent.RobotAgent.command` of each.

    Parameters
    ----------
    law : Law
        The law (eta1, eta2 or eta3).
    gains : Gains
        Its gains.
    commutation : Commutation
        Its ``angle_error`` reading.
    leader : (h,) bool
        Which rows are the leader.
    parent_row : (h,) int
        The row of a hosted parent, else -1 (its signals come from the caller).
    offset : (h, 2)
        Each robot's offset from its parent.
    required : sequence of h collections of str
        The signals each robot's law needs (:data:`~unimarch.model.laws.REQUIRED_INFORMATION` names).
    """

    def __init__(self, law, gains, commutation, *, leader, parent_row, offset, required) -> None:
        k, self._code, self._raw, self._gains = _common(law, gains, commutation)
        self._run = k.hosted_laws
        self.signals = k.SIGNALS  # the signal names, in the order of the bits of ``missing``
        self.h = h = len(leader)
        self._leader = np.ascontiguousarray(leader, dtype=bool)
        self._needs = np.array([_bits(k, r) for r in required], dtype=np.int64)
        self._local = np.asarray(parent_row, dtype=np.int64).reshape(h, 1).copy()
        self._offset = np.asarray(offset, dtype=float).reshape(h, 1, 2).copy()
        self._weight = np.ones((h, 1))
        self._sig = np.full((h, 1, k.SIGNAL_COLUMNS), np.nan)
        self._cols = (k.POS, k.VEL, k.ACC)

    def __call__(self, state, mode, active, pred_position, pred_velocity, pred_acceleration, table, row: int):
        """One tick of every active row.

        Parameters
        ----------
        state : (h, 4)
            ``[x, y, xi, theta]`` per row (C-contiguous float64).
        mode : (h,) int8
            Rule (16)'s mode per row (another dtype would compile another specialisation).
        active : (h,) bool
            Rows to compute (the others get nan).
        pred_position, pred_velocity, pred_acceleration : (h, 2)
            The parent's signals (velocity and acceleration are read only for a parent not hosted).
        table : (G, TABLE_COLUMNS) array
            Path-table rows (:func:`path_table`); ``row`` is this tick's.

        Returns
        -------
        inputs, acceleration, velocity : (h, 2) arrays
            ``[u, w]``, the realised ``z''`` and ``z'`` of each row.
        missing : (h,) int array or None
            None, or per row the bits (order ``signals``) of needed signals that were nan.
        """
        sig, (pos, vel, acc) = self._sig, self._cols
        sig[:, 0, pos : pos + 2] = pred_position
        sig[:, 0, vel : vel + 2] = pred_velocity
        sig[:, 0, acc : acc + 2] = pred_acceleration
        h = self.h
        inputs = np.empty((h, 2))
        accel = np.empty((h, 2))
        velocity = np.empty((h, 2))
        missing = np.empty(h, dtype=np.int64)
        bad = self._run(
            self._code,
            self._raw,
            self._gains,
            table,
            row,
            state,
            mode,
            active,
            self._leader,
            self._needs,
            self._local,
            sig,
            self._offset,
            self._weight,
            inputs,
            accel,
            velocity,
            missing,
        )
        return inputs, accel, velocity, (missing if bad else None)


class AgentStep:
    """The compiled step of one robot with ``d`` neighbours (:meth:`unimarch.model.agent.RobotAgent.command`
    without avoidance).

    Parameters
    ----------
    law, gains, commutation :
        As :class:`HostedStep`.
    leader : bool
        Whether the robot is the leader.
    required : collection of str
        The signals its law needs.
    neighbours : int
        How many neighbours it follows (``d``; 0 for the leader).
    offsets : (d, 2), optional
        Its offsets from its neighbours (none: no offset).
    weights : (d,), optional
        Their weights.
    """

    def __init__(
        self, law, gains, commutation, *, leader: bool, required, neighbours: int, offsets=None, weights=None
    ) -> None:
        k, self._code, self._raw, self._gains = _common(law, gains, commutation)
        self._kernel, self._run = k, k.agent_command
        self.signals = k.SIGNALS  # the signal names, in the order of the bits of ``missing``
        self._leader = bool(leader)
        self._needs = _bits(k, required)
        self.d = d = max(int(neighbours), 1)
        given = offsets is not None and len(offsets) > 0
        self._offset = np.asarray(offsets, float).reshape(d, 2) if given else np.zeros((1, 2))
        given = weights is not None and len(weights) > 0
        self._weight = np.asarray(weights, float).reshape(d) if given else np.zeros(1)

    def __call__(self, state, mode: int, pred_position, pred_velocity, pred_acceleration, table, row: int = 0):
        """``([u, w], z'', missing)`` of the robot; ``pred_*`` are ``(d, 2)`` or None (not given), ``missing``
        the bits (order ``signals``) of needed signals that were nan (0: none)."""
        k, d = self._kernel, self.d
        sig = np.full((d, k.SIGNAL_COLUMNS), np.nan)
        for col, value in ((k.POS, pred_position), (k.VEL, pred_velocity), (k.ACC, pred_acceleration)):
            if value is not None:
                sig[:, col : col + 2] = np.asarray(value, float).reshape(d, 2)
        out = np.empty(4)
        missing = self._run(
            self._code,
            self._leader,
            self._needs,
            np.ascontiguousarray(state, dtype=float).reshape(4),
            int(mode),
            sig,
            self._offset,
            self._weight,
            table,
            row,
            self._gains,
            self._raw,
            out,
        )
        return out[:2], out[2:], missing


def hosted_modes(mode, xi, delta: float, delta_exit: float, min_dwell: float, t: float, eta4_since) -> None:
    """Rule (16) on each hosted robot's own ``xi``, in place, with the minimum dwell in eta4
    (:func:`unimarch.sim.kernels.agent.hosted_modes`, compiled)."""
    from .kernels.agent import hosted_modes as kernel

    kernel(mode, xi, delta, delta_exit, min_dwell, t, eta4_since)
