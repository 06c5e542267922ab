"""The group's closed-loop controller: every robot's law evaluated for a whole formation at once.

:class:`GroupController` gathers, for each robot, exactly the :class:`~unimarch.model.laws.LocalInfo` that the
robot would receive on a real testbed (its own state, each neighbour's signals, the path terms) and
calls the same pure law functions a single robot would run. Under eta2 a follower needs its neighbours'
realised accelerations, so robots are evaluated stage by stage from the leader outwards
(:attr:`GroupController.stages`).

Directed cycles under eta2
--------------------------
When followers follow each other in a directed cycle (``i`` follows ``j`` and ``j`` follows ``i``), the
realised accelerations of the marching robots of the cycle depend on each other: ``a_i = sum_j W_ij a_j +
b_i`` (eq. 8 generalised; ``b_i`` holds the rest of the law and the contributions of robots outside the
cycle and of its robots in eta4, whose ``z''`` is their own). The controller solves this linear system,
``(I - W_MM) a_M = b_M`` over the marching robots ``M`` of the cycle: ``I - W_MM`` is invertible because
every robot reaches the leader (the spectral radius of ``W_MM`` is below 1). The solution is also the
limit of the decentralised message iteration ``a_i <- sum_j W_ij a_j + b_i`` (each robot resends its
acceleration computed from its neighbours' last messages, :meth:`RobotAgent.command`), which converges
geometrically for the same reason; the simulation takes the limit, i.e. assumes the message rounds within
one control period are fast enough to converge (see ``docs/graphs.md``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import SimulationError
from .avoidance import Avoidance, avoidance_inputs
from .formation import Formation, paper_number
from .laws import Gains, Law, LocalInfo, control_from_info
from .switching import Commutation, Mode, heading_reference
from .unicycle import output_position, output_velocity

__all__ = ["GroupController", "Stage"]


@dataclass(frozen=True)
class Stage:
    """Robots evaluated together under eta2: ``robots`` (array indices) need only accelerations of earlier
    stages, except that the robots of a ``cycle`` need each other's (solved jointly)."""

    robots: np.ndarray
    cycle: bool


@dataclass(frozen=True, kw_only=True, eq=False)
class GroupController:
    """Law, gains, commutation rule and formation: everything that maps states to inputs.

    The closed loop is (3) with, per robot, ``[u, w] = A^{-1}(theta, xi) a`` for the marching law's
    acceleration ``a`` ((7)-(9)) or eta4 (15), as rule (16) selects.

    Parameters
    ----------
    law : Law or {"eta1", "eta2", "eta3"}
        The marching strategy of the followers (eq. 7, 8 or 9).
    formation : Formation
        Who follows whom, with weights and offsets (eq. 5).
    gains : Gains
        ``k0, k1, c0, c1, q0``.
    commutation : Commutation
        Threshold(s) of rule (16) and the readings of (15) and (17).
    avoidance : Avoidance, optional
        Adds the repulsive field of :mod:`~unimarch.model.avoidance` to the marching robots' accelerations;
        None (default): the paper's laws alone.

    Attributes
    ----------
    stages : tuple of Stage
        The order of evaluation under eta2: each stage needs only the accelerations of earlier ones,
        except the robots of a directed cycle, solved jointly (see the module docstring).

    Raises
    ------
    InputError
        An avoidance detection radius larger than the formation's smallest desired distance.
    ValueError
        A ``law`` that is not one of the :class:`Law` values.
    """

    law: Law
    formation: Formation
    gains: Gains
    commutation: Commutation
    avoidance: Avoidance | None = None
    stages: tuple[Stage, ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "law", Law(self.law))
        if self.avoidance is not None:
            self.avoidance.check_formation(self.formation)
        f = self.formation
        depth = f.depth
        singles: dict[int, list[int]] = {}
        cycles: dict[int, list[np.ndarray]] = {}
        for c in f.components:  # one pass: a long line has as many depths as robots
            d = int(depth[c[0]])
            if len(c) == 1:
                singles.setdefault(d, []).append(c[0])
            else:
                cycles.setdefault(d, []).append(np.array(c))
        stages = []
        for d in sorted(singles.keys() | cycles.keys()):
            if d in singles:
                stages.append(Stage(np.array(sorted(singles[d]), dtype=int), False))
            stages += [Stage(c, True) for c in cycles.get(d, [])]
        object.__setattr__(self, "stages", tuple(stages))

    @property
    def n(self) -> int:
        """Number of robots (of the formation)."""
        return self.formation.n

    @property
    def levels(self) -> tuple[np.ndarray, ...]:
        """The robots of each stage (for a tree: by distance from the leader)."""
        return tuple(s.robots for s in self.stages)

    def local_info(self, state, m, dm, ddm, robots=None, pred_acceleration=None) -> LocalInfo:
        """The signals the robots ``robots`` receive: their own state, their neighbours' and the path's.

        Parameters
        ----------
        state : array_like, shape (..., n, 4)
            Every robot's ``[x, y, xi, theta]``.
        m : array_like, shape (..., 2)
            The path point ``m(t)`` (m) at the same instant(s).
        dm : array_like, shape (..., 2)
            ``m'(t)`` (m/s).
        ddm : array_like, shape (..., 2)
            ``m''(t)`` (m/s^2).
        robots : array_like of int, shape (k,), optional
            Array indices of the robots; default all, in index order.
        pred_acceleration : array_like, shape (..., k, d, 2), optional
            Each neighbour's realised ``z''``, needed by eta2 only; default nan.

        Returns
        -------
        LocalInfo
            With ``k`` robots, ``d`` neighbour slots each (the formation's :class:`NeighbourTable` padding).
        """
        state = np.asarray(state, dtype=float)
        table = self.formation.table
        idx = np.arange(self.n) if robots is None else np.asarray(robots)
        nbr = table.index[idx]
        z, zd = output_position(state), output_velocity(state)
        nan = np.full(state.shape[:-2] + nbr.shape + (2,), np.nan)
        return LocalInfo(
            state=state[..., idx, :],
            is_leader=self.formation.leader_mask()[idx],
            offset=table.offset[idx],
            weight=table.weight[idx],
            pred_position=z[..., nbr, :],
            pred_velocity=zd[..., nbr, :],
            pred_acceleration=nan if pred_acceleration is None else pred_acceleration,
            path_position=m,
            path_velocity=dm,
            path_acceleration=ddm,
        )

    def control(self, state, mode, m, dm, ddm) -> tuple[np.ndarray, np.ndarray]:
        """Every robot's input and realised output acceleration at one instant (or a batch of them).

        Parameters
        ----------
        state : array_like, shape (..., n, 4)
            ``[x, y, xi, theta]`` per robot.
        mode : array_like of int, shape (..., n)
            :class:`~unimarch.model.switching.Mode` per robot: the marching law (7)-(9) or eta4 (15).
        m : array_like, shape (..., 2)
            The path point ``m(t)`` (m) at the same instant(s).
        dm : array_like, shape (..., 2)
            ``m'(t)`` (m/s).
        ddm : array_like, shape (..., 2)
            ``m''(t)`` (m/s^2).

        Returns
        -------
        inputs : ndarray, shape (..., n, 2)
            ``[u, w]`` (m/s^2, rad/s), the avoidance term included.
        accel : ndarray, shape (..., n, 2)
            The realised ``z''`` (eq. 4) that a follower under eta2 receives from its neighbour; with
            avoidance, the marching laws' acceleration without the avoidance term.

        Raises
        ------
        SimulationError
            An input or acceleration that is not finite (the closed loop diverged).
        InputError
            A signal the law needs is nan (e.g. a path term).
        """
        state = np.asarray(state, dtype=float)
        mode = np.asarray(mode)
        with np.errstate(over="ignore", invalid="ignore"):
            if self.law != Law.ETA2:
                info = self.local_info(state, m, dm, ddm)
                inputs, accel = control_from_info(self.law, info, mode, self.gains, self.commutation)
            else:
                inputs = np.empty(state.shape[:-1] + (2,))
                accel = np.full(state.shape[:-1] + (2,), np.nan)
                nbr = self.formation.table.index
                ref = heading_reference(dm, ddm, self.commutation.theta_reading)  # eq. (17): one for all stages
                for stage in self.stages:
                    robots = stage.robots
                    if stage.cycle:
                        accel[..., robots, :] = self._cycle_accelerations(state, mode, m, dm, ddm, robots, accel)
                    info = self.local_info(state, m, dm, ddm, robots, accel[..., nbr[robots], :])
                    inputs[..., robots, :], accel[..., robots, :] = control_from_info(
                        self.law, info, mode[..., robots], self.gains, self.commutation, ref
                    )
                    _check_finite(accel[..., robots, :], robots)
            if self.avoidance is not None:
                inputs = inputs + avoidance_inputs(state, mode, self.avoidance)
        _check_finite(inputs, np.arange(self.n))
        return inputs, accel

    def _cycle_accelerations(self, state, mode, m, dm, ddm, robots, accel) -> np.ndarray:
        """Realised accelerations of a directed cycle's robots under eta2 (see the module docstring)."""
        table = self.formation.table
        nbr = table.index[robots]  # (s, d)
        inside = np.searchsorted(robots, nbr)  # position in the cycle, if there
        inside = np.where((inside < robots.size) & (robots[np.minimum(inside, robots.size - 1)] == nbr), inside, -1)
        marching = mode[..., robots] == Mode.MARCHING  # (..., s)
        # b: the law with the cycle's own accelerations set to 0 (the eta4 robots' come out exact)
        known = accel[..., nbr, :].copy()
        known[..., inside >= 0, :] = 0.0
        info = self.local_info(state, m, dm, ddm, robots, known)
        _, b = control_from_info(self.law, info, mode[..., robots], self.gains, self.commutation)
        W = np.zeros((robots.size, robots.size))
        rows, slots = np.nonzero(inside >= 0)
        np.add.at(W, (rows, inside[rows, slots]), table.normalised[robots][rows, slots])
        # a_i - sum_j W_ij a_j = b_i for marching i (j marching; eta4 neighbours' a_j = b_j enter exactly:
        # move them to the right-hand side); a_i = b_i for robots in eta4
        Wm = W * marching[..., :, None]
        rhs = b + np.einsum("...ij,...jc->...ic", Wm * ~marching[..., None, :], b)
        system = np.eye(robots.size) - Wm * marching[..., None, :]
        return np.linalg.solve(system, rhs)


def _check_finite(values: np.ndarray, robots: np.ndarray) -> None:
    bad = ~np.all(np.isfinite(values), axis=-1)
    if np.any(bad):
        k = int(robots[np.flatnonzero(bad.reshape(-1, len(robots)).any(axis=0))[0]])
        raise SimulationError(
            f"the control of robot R{paper_number(k)} is not finite (the closed loop diverged); "
            "the gains or the commutation threshold may be unsuitable"
        )
