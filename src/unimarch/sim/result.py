"""The result of a simulation: sampled trajectories, inputs, modes and the switching log."""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..errors import SimulationError
from ..model.formation import Formation, paper_number
from ..model.switching import Mode

__all__ = [
    "SwitchEvent",
    "MetricSamples",
    "SimulationResult",
    "DIVERGENCE_BOUND",
    "divergence_error",
    "check_bounded",
    "switch_events",
    "trapezoid_weights",
    "METRIC_SUBSTEPS",
]

#: Points per control period at which the sampled-data methods sample the metrics (independent of output_dt).
METRIC_SUBSTEPS = 10

#: A state component beyond this (metres, m/s or rad) means the closed loop has diverged.
DIVERGENCE_BOUND = 1e6


def divergence_error(t: float, robot: int) -> SimulationError:
    """The error every method raises when robot ``robot`` (array index) leaves :data:`DIVERGENCE_BOUND`."""
    return SimulationError(
        f"the closed loop diverged at t = {t:.6g} s: robot R{paper_number(robot)}'s state left "
        f"|x|, |y|, |xi|, |theta| < {DIVERGENCE_BOUND:g}; the gains or the commutation threshold may be unsuitable"
    )


def check_bounded(t: float, states: np.ndarray) -> None:
    """Raise :func:`divergence_error` for the first robot whose state row is non-finite or out of bounds."""
    bad = np.flatnonzero(~np.all(np.isfinite(states) & (np.abs(states) < DIVERGENCE_BOUND), axis=-1))
    if bad.size:
        raise divergence_error(t, int(bad[0]))


def switch_events(t: float, old: np.ndarray, new: np.ndarray) -> list[SwitchEvent]:
    """The :class:`SwitchEvent` of every robot whose mode differs between ``old`` and ``new`` at ``t``."""
    return [SwitchEvent(float(t), int(k), int(old[k]), int(new[k])) for k in np.flatnonzero(old != new)]


def trapezoid_weights(t: np.ndarray) -> np.ndarray:
    """Weights ``q`` with ``sum(q * f) == numpy.trapezoid(f, t)`` for samples ``f`` at the times ``t``."""
    t = np.asarray(t, dtype=float)
    q = np.zeros_like(t)
    if t.size > 1:
        dt = np.diff(t)
        q[:-1] += dt / 2
        q[1:] += dt / 2
    return q


@dataclass(frozen=True, kw_only=True, eq=False)
class MetricSamples:
    """What the method itself evaluated, whatever the output grid: the points the metrics come from.

    Attributes
    ----------
    t : ndarray, shape (K,)
        Times (s), non-decreasing from 0 to ``t_final``.
    weight : ndarray, shape (K,)
        The method's quadrature weights (s): ``J_integral = sum(weight * total_error)`` (trapezoid over every
        RK4 step or sampled-data sub-step, Gauss-Legendre nodes of every solver step in continuous time).
    total_error : ndarray, shape (K,)
        The integrand of J (Sec. 4.2), ``sqrt(sum_i |e_i|^2)`` (m) with the errors (6).
    xi : ndarray, shape (K, n)
        Every robot's ``xi`` (m/s), from which the peaks are taken.
    u : ndarray, shape (K, n)
        Every robot's ``u`` (m/s^2).
    w : ndarray, shape (K, n)
        Every robot's ``w`` (rad/s).
    min_distance : ndarray, shape (K,), optional
        The smallest centre-to-centre distance between two robots (m), from
        :func:`unimarch.sim.proximity.closest_pairs` (``inf`` for a single robot); None when not recorded.
    closest : ndarray of int, shape (K, 2), optional
        Which two robots (array indices, ``i < j``) are that close (``-1`` for a single robot).
    scale : ndarray, shape (K, n), optional
        A wheel-limited ``rk4`` or ``continuous`` run's saturation factor
        (:class:`~unimarch.sim.testbed.WheelLimit`): the robots realise ``scale * xi`` and ``scale * w``;
        None when nothing limits the wheels (realised = commanded).
    """

    t: np.ndarray
    weight: np.ndarray
    total_error: np.ndarray
    xi: np.ndarray
    u: np.ndarray
    w: np.ndarray
    min_distance: np.ndarray | None = None
    closest: np.ndarray | None = None
    scale: np.ndarray | None = None

    @classmethod
    def of(cls, formation: Formation, t, weight, states, inputs, m, scale=None) -> MetricSamples:
        """The samples at the method's own points.

        Parameters
        ----------
        formation : Formation
            Gives the errors (6).
        t : array_like, shape (K,)
            Times (s).
        weight : array_like, shape (K,)
            The method's quadrature weights at ``t`` (s).
        states : array_like, shape (K, n, 4)
            ``[x, y, xi, theta]`` at ``t``.
        inputs : array_like, shape (K, n, 2)
            ``[u, w]`` at ``t``.
        m : array_like, shape (K, 2)
            The path position ``m(t)`` (m).
        scale : array_like, shape (K, n), optional
            The wheel saturation factor at ``t`` (a wheel-limited run), else None.

        Returns
        -------
        MetricSamples
        """
        from .proximity import closest_pairs

        states = np.asarray(states, dtype=float)
        errors = formation.errors(states[..., :2], m)
        distance, pair = closest_pairs(states[..., :2])
        return cls(
            t=np.asarray(t, dtype=float),
            weight=np.asarray(weight, dtype=float),
            total_error=np.sqrt(np.sum(errors * errors, axis=(-2, -1))),
            xi=states[..., 2].copy(),
            u=np.asarray(inputs[..., 0], dtype=float).copy(),
            w=np.asarray(inputs[..., 1], dtype=float).copy(),
            min_distance=distance,
            closest=pair,
            scale=None if scale is None else np.asarray(scale, dtype=float),
        )

    @property
    def J_integral(self) -> float:
        """``int_0^t_f sqrt(sum_i e_i^2) dt`` by the method's quadrature."""
        return float(np.dot(self.weight, self.total_error))


class SwitchEvent(NamedTuple):
    """Robot ``robot`` (array index) changed from mode ``old`` to ``new`` at time ``t`` (rule (16)).

    Attributes
    ----------
    t : float
        Time of the switch (s); located exactly by ``"continuous"``, a step or sampling instant otherwise.
    robot : int
        Array index of the robot.
    old : int
        Its :class:`~unimarch.model.switching.Mode` before.
    new : int
        Its mode after.
    """

    t: float
    robot: int
    old: int
    new: int


@dataclass(frozen=True, kw_only=True, eq=False)
class SimulationResult:
    """Everything a simulation produced, on its output grid.

    ``initial_modes`` and ``switches`` give the exact mode history, independent of the output grid.

    Attributes
    ----------
    t : ndarray, shape (T,)
        Output times (s).
    states : ndarray, shape (T, n, 4)
        ``[x, y, xi, theta]`` of the extended model (3).
    inputs : ndarray, shape (T, n, 2)
        ``[u, w]``.
    modes : ndarray of int8, shape (T, n)
        :class:`~unimarch.model.switching.Mode` per robot at each output time.
    path : ndarray, shape (T, 3, 2)
        ``[m, m', m'']`` at ``t``.
    desired : ndarray, shape (T, n, 2)
        ``z*`` of eq. (5) (the leader's row is ``m``).
    errors : ndarray, shape (T, n, 2)
        ``e = z - z*`` of eq. (6) (m).
    initial_modes : ndarray of int8, shape (n,)
        Modes at ``t[0]``.
    switches : tuple of SwitchEvent
        Every switch of rule (16), in time order.
    formation : Formation
        The formation that ran.
    law : str
        ``"eta1"``, ``"eta2"`` or ``"eta3"``.
    method : str
        ``"continuous"``, ``"rk4"`` or ``"sampled"``.
    samples : MetricSamples, optional
        What the method evaluated between the output instants, from which J and the peaks are computed;
        None for a result saved without them, whose metrics then come from the output grid.
    notes : tuple of str
        What the simulation adjusted in the settings it was given (printed by the command line).
    realised : ndarray, shape (T, n, 2), optional
        The ``[v, w]`` the robots realise where a wheel limit scales the commanded ``[xi, w]`` (a
        :class:`~unimarch.sim.testbed.WheelLimit` run; a testbed run's own field); None: realised = commanded.
    warnings : tuple of str
        What makes the run's numbers doubtful (e.g. a held input that turns a robot more than a radian per
        control period, :mod:`unimarch.sim.held_input`), each said once (printed as a warning).
    """

    t: np.ndarray
    states: np.ndarray
    inputs: np.ndarray
    modes: np.ndarray
    path: np.ndarray
    desired: np.ndarray
    errors: np.ndarray
    initial_modes: np.ndarray
    switches: tuple[SwitchEvent, ...]
    formation: Formation
    law: str
    method: str
    samples: MetricSamples | None = None
    notes: tuple[str, ...] = ()
    realised: np.ndarray | None = None
    warnings: tuple[str, ...] = ()

    @classmethod
    def assemble(
        cls,
        controller,
        path,
        t,
        states,
        inputs,
        modes,
        initial_modes,
        switches,
        method: str,
        *,
        path_terms=None,
        samples: MetricSamples | None = None,
        realised: np.ndarray | None = None,
    ) -> SimulationResult:
        """The result of recorded arrays: adds the path terms, the desired positions (5) and errors (6).

        Parameters
        ----------
        controller : GroupController
            The controller that ran (its formation and law are recorded).
        path : ReferencePath
            Its path.
        t : ndarray, shape (T,)
            Output times (s).
        states : ndarray, shape (T, n, 4)
            States at ``t``.
        inputs : ndarray, shape (T, n, 2)
            Inputs at ``t``.
        modes : ndarray, shape (T, n)
            Modes at ``t``.
        initial_modes : ndarray, shape (n,)
            Modes at ``t[0]``.
        switches : iterable of SwitchEvent
            The switching log, in time order.
        method : str
            The method's name.
        path_terms : ndarray, shape (T, 3, 2), optional
            ``m, m', m''`` at ``t`` when the caller has them already (the compiled engine's path table);
            default: evaluated here.
        samples : MetricSamples, optional
            The method's own metric points.
        realised : ndarray, shape (T, n, 2), optional
            The ``[v, w]`` the robots realise at ``t`` when a wheel limit scales the commanded ``[xi, w]``.

        Returns
        -------
        SimulationResult
        """
        if path_terms is None:
            path_terms = np.stack(path.evaluate(t), axis=1)
        formation = controller.formation
        desired = formation.desired_positions(states[..., :2], path_terms[:, 0])
        return cls(
            t=t,
            states=states,
            inputs=inputs,
            modes=modes.astype(np.int8, copy=False),
            path=path_terms,
            desired=desired,
            errors=states[..., :2] - desired,
            initial_modes=initial_modes.astype(np.int8),
            switches=tuple(switches),
            formation=formation,
            law=str(controller.law),
            method=method,
            samples=samples,
            realised=realised,
        )

    @property
    def n(self) -> int:
        """Number of robots."""
        return self.states.shape[1]

    @property
    def t_final(self) -> float:
        """The last output time (s)."""
        return float(self.t[-1])

    def mode_intervals(self, robot: int) -> list[tuple[float, float, int]]:
        """Exact ``(start, end, mode)`` intervals of one robot over ``[t0, t_final]``.

        Parameters
        ----------
        robot : int
            Array index of the robot.

        Returns
        -------
        list of (float, float, int)
            Consecutive intervals (s) with the :class:`~unimarch.model.switching.Mode` held in each, from the
            switching log (not the output grid).
        """
        start, mode, out = float(self.t[0]), int(self.initial_modes[robot]), []
        for ev in self.switches:
            if ev.robot == robot:
                out.append((start, ev.t, mode))
                start, mode = ev.t, ev.new
        out.append((start, self.t_final, mode))
        return out

    def switch_counts(self) -> list[int]:
        """Mode switches per robot (both directions), in array order; a measure of chattering.

        Returns
        -------
        list of int
            One count per robot.
        """
        return [sum(1 for ev in self.switches if ev.robot == k) for k in range(self.n)]

    def time_in_mode(self, mode: Mode = Mode.ETA4) -> np.ndarray:
        """Total time each robot spent in ``mode`` (s), from the exact switching log.

        Parameters
        ----------
        mode : Mode
            Default eta4 (15).

        Returns
        -------
        ndarray, shape (n,)
            Seconds per robot.
        """
        return np.array([sum(b - a for a, b, m in self.mode_intervals(k) if m == mode) for k in range(self.n)])
