"""One robot's controller on its own: what runs on a robot (or in its own process) on a real testbed.

A :class:`RobotAgent` holds only that robot's parameters (law, role, its neighbours with their weights and
offsets, gains, commutation) and maps the signals it receives — its own state and exactly the signals
:data:`~unimarch.laws.REQUIRED_INFORMATION` lists for its law and role, one row per neighbour — to its
input ``[u, w]``. It calls the same pure law functions as the simulator's
:class:`~unimarch.controller.GroupController`, so the controller that was simulated is the one that drives
the robots. With collision avoidance it also needs :data:`~unimarch.laws.AVOIDANCE_INFORMATION` (the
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
    """The controller of robot ``index`` (array index; paper robot R_(index+1)).

    ``neighbours`` are the array indices it follows (none for the leader), ``weights`` and ``offsets``
    (desired ``z_index - z_neighbour``) one per neighbour; a signal ``pred_*`` given to :meth:`command`
    has one row ``[x, y]`` per neighbour in this order (a single neighbour may be given as one pair).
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
        return int(initial_mode(np.array([xi]), self.commutation)[0])

    def next_mode(self, mode: int, xi: float) -> int:
        """Rule (16) for this robot from its own ``xi`` (the controller's integrator state)."""
        return int(next_mode(np.array([mode]), np.array([xi]), self.commutation)[0])

    def command(self, state, mode: int, *, pred_position=None, pred_velocity=None, pred_acceleration=None,
                path_position=None, path_velocity=None, path_acceleration=None, near_positions=None,
                near_velocities=None) -> tuple[np.ndarray, np.ndarray]:
        """Input ``[u, w]`` and output acceleration ``z''`` (what a follower under eta2 is sent).

        ``pred_*``: ``(d, 2)``, one row per neighbour. Signals not given are unknown (nan); a signal the
        law needs but does not get raises :class:`~unimarch.errors.InputError`. With avoidance,
        ``near_positions`` and ``near_velocities`` ``(m, 2)`` are the robots this one senses (an empty list
        when none is in range; robots beyond the detection radius may be listed, they contribute nothing);
        the acceleration returned is then the marching law's, without the avoidance term.
        """
        d = max(len(self.neighbours), 1)

        def rows(value):
            return np.full((1, d, 2), np.nan) if value is None else np.asarray(value, float).reshape(1, d, 2)

        def pair(value):
            return np.full(2, np.nan) if value is None else np.asarray(value, float)

        info = LocalInfo(
            state=np.asarray(state, float).reshape(1, 4), is_leader=np.array([self.is_leader]),
            offset=np.asarray(self.offsets, float).reshape(1, d, 2) if self.offsets else np.zeros((1, 1, 2)),
            weight=np.asarray(self.weights, float).reshape(1, d) if self.weights else np.zeros((1, 1)),
            pred_position=rows(pred_position), pred_velocity=rows(pred_velocity),
            pred_acceleration=rows(pred_acceleration),
            path_position=pair(path_position), path_velocity=pair(path_velocity),
            path_acceleration=pair(path_acceleration),
        )
        inputs, accel = control_from_info(Law(self.law), info, np.array([mode]), self.gains, self.commutation)
        if self.avoidance is not None:
            if near_positions is None or near_velocities is None:
                raise InputError("a robot with avoidance needs near_positions and near_velocities (the robots within "
                                 "avoidance.detection_radius; an empty list when there are none)")
            own = info.state[0]
            f = neighbour_acceleration(output_position(own), output_velocity(own), near_positions, near_velocities,
                                       self.avoidance)
            with np.errstate(divide="ignore", invalid="ignore"):
                extra = apply_decoupling_inverse(own, f)
            inputs = inputs + (extra if mode == Mode.MARCHING else [extra[0], 0.0])   # see avoidance_inputs
        return inputs[0], accel[0]


def agents_for(controller) -> list[RobotAgent]:
    """One :class:`RobotAgent` per robot of a :class:`~unimarch.controller.GroupController`."""
    f = controller.formation
    agents = []
    for k in range(f.n):
        edges = f.neighbours(k)
        agents.append(RobotAgent(
            index=k, law=controller.law, is_leader=k == f.leader, neighbours=tuple(e.neighbour for e in edges),
            weights=tuple(e.weight for e in edges), offsets=tuple(e.offset for e in edges),
            gains=controller.gains, commutation=controller.commutation, avoidance=controller.avoidance))
    return agents
