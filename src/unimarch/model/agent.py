"""One robot's controller on its own: what runs on a robot (or in its own process) on a real testbed.

A :class:`RobotAgent` holds only that robot's parameters (law, role, its neighbours with their weights and
offsets, gains, commutation) and maps the signals it receives — its own state and exactly the signals
:data:`~unimarch.model.laws.REQUIRED_INFORMATION` lists for its law and role, one row per neighbour — to its
input ``[u, w]``. It calls the same pure law functions as the simulator's
:class:`~unimarch.model.controller.GroupController`, so the controller that was simulated is the one that drives
the robots. With collision avoidance it also needs :data:`~unimarch.model.laws.AVOIDANCE_INFORMATION` (the
robots it senses). On a directed cycle of followers under eta2 the robots exchange accelerations in rounds
(each round one :meth:`RobotAgent.command` per robot from its neighbours' last messages); the rounds
converge to what the group controller computes (``docs/graphs.md``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .avoidance import Avoidance, neighbour_acceleration
from .laws import AVOIDANCE_INFORMATION, PARAMETERS, REQUIRED_INFORMATION, Gains, Law, LocalInfo, control_from_info
from .switching import Commutation, Mode, initial_mode, next_mode
from .unicycle import apply_decoupling_inverse, output_position, output_velocity

__all__ = ["RobotAgent", "agents_for"]


@dataclass(frozen=True, kw_only=True)
class RobotAgent:
    """The controller of robot ``index`` (array index; paper robot R_(index+1)): its law (7)-(9), eta4 (15)
    and rule (16), with only its own parameters.

    Parameters
    ----------
    index : int
        Array index of the robot.
    law : Law or {"eta1", "eta2", "eta3"}
        The formation's marching strategy.
    is_leader : bool
        Whether this robot tracks ``m(t)`` (gains ``c0, c1``) rather than its neighbours.
    neighbours : tuple of int
        Array indices of the robots it follows; empty for the leader (the paper's chain: ``(index + 1,)``).
        A signal ``pred_*`` given to :meth:`command` has one row per neighbour in this order.
    weights : tuple of float
        One weight ``w > 0`` per neighbour (eq. 5 generalised to a weighted average).
    offsets : tuple of pairs of float
        One desired offset ``z_index - z_neighbour`` (m) per neighbour (``c_(i+1)i`` of eq. 5).
    gains : Gains
        ``k0, k1`` (followers), ``c0, c1`` (leader), ``q0`` (eta4).
    commutation : Commutation
        Rule (16) and the readings of (15) and (17).
    avoidance : Avoidance, optional
        The repulsive field; the robot then also needs :data:`~unimarch.model.laws.AVOIDANCE_INFORMATION`.
    """

    index: int
    law: Law
    is_leader: bool
    neighbours: tuple[int, ...]
    weights: tuple[float, ...]
    offsets: tuple[tuple[float, float], ...]
    gains: Gains
    commutation: Commutation
    avoidance: Avoidance | None = None

    @property
    def role(self) -> str:
        """``"leader"`` or ``"follower"`` (the key of :data:`~unimarch.model.laws.REQUIRED_INFORMATION`)."""
        return "leader" if self.is_leader else "follower"

    @property
    def offset(self) -> tuple[float, float]:
        """The single neighbour's offset (a robot of a tree); ``(0, 0)`` for the leader."""
        if len(self.offsets) > 1:
            raise AttributeError(f"robot R{self.index + 1} has {len(self.offsets)} neighbours; use offsets")
        return self.offsets[0] if self.offsets else (0.0, 0.0)

    @property
    def required(self) -> frozenset[str]:
        """Names of the signals this robot needs (besides its own state and parameters)."""
        need = REQUIRED_INFORMATION[(Law(self.law), self.role)] - PARAMETERS
        return (need | AVOIDANCE_INFORMATION) if self.avoidance is not None else need

    def initial_mode(self, xi: float) -> int:
        """Rule (16) at the start, from this robot's own ``xi``.

        Parameters
        ----------
        xi : float
            The robot's longitudinal speed ``xi`` (m/s) at ``t = 0``.

        Returns
        -------
        int
            :attr:`Mode.ETA4 <unimarch.model.switching.Mode.ETA4>` if ``|xi| < delta``, else ``Mode.MARCHING``.
        """
        return int(initial_mode(np.array([xi]), self.commutation)[0])

    def next_mode(self, mode: int, xi: float) -> int:
        """Rule (16) for this robot from its own ``xi`` (the controller's integrator state).

        Parameters
        ----------
        mode : int
            The current :class:`~unimarch.model.switching.Mode`.
        xi : float
            The robot's longitudinal speed ``xi`` (m/s).

        Returns
        -------
        int
            The next mode: enter eta4 when ``|xi| < delta``, leave it when ``|xi| >= delta_exit``, else keep.
        """
        return int(next_mode(np.array([mode]), np.array([xi]), self.commutation)[0])

    def command(
        self,
        state,
        mode: int,
        *,
        pred_position=None,
        pred_velocity=None,
        pred_acceleration=None,
        path_position=None,
        path_velocity=None,
        path_acceleration=None,
        near_positions=None,
        near_velocities=None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Input ``[u, w]`` and output acceleration ``z''`` (what a follower under eta2 is sent).

        Signals not given are unknown (nan); which ones the law needs is :attr:`required`.

        Parameters
        ----------
        state : array_like, shape (4,)
            The robot's own ``[x, y, xi, theta]``.
        mode : int
            Its :class:`~unimarch.model.switching.Mode` (from :meth:`next_mode`).
        pred_position : array_like, shape (d, 2), optional
            Each neighbour's ``z`` (m), one row per neighbour (a single neighbour may be one pair).
        pred_velocity : array_like, shape (d, 2), optional
            Each neighbour's ``z'`` (m/s); eta1 and eta2 followers.
        pred_acceleration : array_like, shape (d, 2), optional
            Each neighbour's realised ``z''`` (m/s^2), the acceleration its own :meth:`command` returned; eta2
            followers.
        path_position : array_like, shape (2,), optional
            ``m(t)`` (m); the leader.
        path_velocity : array_like, shape (2,), optional
            ``m'(t)`` (m/s); every robot (eta4's reference (17)).
        path_acceleration : array_like, shape (2,), optional
            ``m''(t)`` (m/s^2); every robot.
        near_positions : array_like, shape (p, 2), optional
            With avoidance: the positions of the robots this one senses (an empty list when none is in
            range; robots beyond the detection radius may be listed, they contribute nothing).
        near_velocities : array_like, shape (p, 2), optional
            With avoidance: their velocities ``z'``.

        Returns
        -------
        inputs : ndarray, shape (2,)
            ``[u, w]`` (m/s^2, rad/s), the avoidance term included.
        accel : ndarray, shape (2,)
            The realised ``z''``; with avoidance the marching law's, without its term.

        Raises
        ------
        InputError
            A signal the law needs is missing (nan), or avoidance is on and ``near_*`` are not given.
        """
        d = max(len(self.neighbours), 1)

        def rows(value):
            return np.full((1, d, 2), np.nan) if value is None else np.asarray(value, float).reshape(1, d, 2)

        def pair(value):
            return np.full(2, np.nan) if value is None else np.asarray(value, float)

        info = LocalInfo(
            state=np.asarray(state, float).reshape(1, 4),
            is_leader=np.array([self.is_leader]),
            offset=np.asarray(self.offsets, float).reshape(1, d, 2) if self.offsets else np.zeros((1, 1, 2)),
            weight=np.asarray(self.weights, float).reshape(1, d) if self.weights else np.zeros((1, 1)),
            pred_position=rows(pred_position),
            pred_velocity=rows(pred_velocity),
            pred_acceleration=rows(pred_acceleration),
            path_position=pair(path_position),
            path_velocity=pair(path_velocity),
            path_acceleration=pair(path_acceleration),
        )
        inputs, accel = control_from_info(Law(self.law), info, np.array([mode]), self.gains, self.commutation)
        if self.avoidance is not None:
            if near_positions is None or near_velocities is None:
                raise InputError(
                    "a robot with avoidance needs near_positions and near_velocities (the robots within "
                    "avoidance.detection_radius; an empty list when there are none)"
                )
            own = info.state[0]
            f = neighbour_acceleration(
                output_position(own), output_velocity(own), near_positions, near_velocities, self.avoidance
            )
            with np.errstate(divide="ignore", invalid="ignore"):
                extra = apply_decoupling_inverse(own, f)
            inputs = inputs + (extra if mode == Mode.MARCHING else [extra[0], 0.0])  # see avoidance_inputs
        return inputs[0], accel[0]


def agents_for(controller) -> list[RobotAgent]:
    """One :class:`RobotAgent` per robot of a :class:`~unimarch.model.controller.GroupController`."""
    f = controller.formation
    agents = []
    for k in range(f.n):
        edges = f.neighbours(k)
        agents.append(
            RobotAgent(
                index=k,
                law=controller.law,
                is_leader=k == f.leader,
                neighbours=tuple(e.neighbour for e in edges),
                weights=tuple(e.weight for e in edges),
                offsets=tuple(e.offset for e in edges),
                gains=controller.gains,
                commutation=controller.commutation,
                avoidance=controller.avoidance,
            )
        )
    return agents
