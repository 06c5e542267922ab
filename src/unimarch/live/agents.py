"""The laws of the robots one controller process hosts, evaluated together, each from its own signals.

Each hosted robot is a :class:`~unimarch.model.agent.RobotAgent` and receives exactly what
:data:`~unimarch.model.laws.REQUIRED_INFORMATION` lists for its law and role: its own pose and integrator,
its predecessor's position and shared signals (velocity; acceleration under eta2) and the path's m, m', m''
(the leader's m(t) from the shared start time; m', m'' for eta4's reference (17)). Signals a robot is not
entitled to are set to nan before the law runs, so a law that used one would produce nan and fail.

Why one call for all hosted robots
----------------------------------
The numpy law costs the same ~0.3-0.6 ms for 1 or 100 robots (its cost is call overhead on tiny arrays),
so the robots' rows are stacked and the law (:func:`~unimarch.model.laws.control_from_info`, eqs. 7-9, 15)
runs once per tick. Under eta2 a follower needs its predecessor's output acceleration of the same tick; the
bracket of (8) is ``a_i = z_p'' + b_i`` with ``b_i = -k1 (z_i' - z_p') - k0 e_i``, so one call with
``z_p'' = 0`` gives every ``b_i``, and adding the predecessors' accelerations from the leader outwards (an
addition per robot, not a law call) gives ``a_i``; ``[u, w] = A^{-1} a_i`` (4) follows in one call.
The result equals :meth:`GroupController.control` to rounding (``tests/live/test_agents.py``).

A predecessor hosted in another process is "remote": its velocity and acceleration are the latest values
it published, as a real decentralised testbed would have them.

The compiled step
-----------------
:meth:`HostedLaws.evaluate_compiled` runs each robot's step compiled (:mod:`unimarch.sim.kernels.agent`,
built from the one compiled copy of each law piece in :mod:`unimarch.sim.kernels.law`), robot by robot in
hosting order, so an eta2 follower reads its hosted predecessor's acceleration of the same tick directly:
the same operations as :meth:`RobotAgent.command` (``tests/live/test_agents_compiled.py``: <= 1e-12 relative). The
path terms and eq. (17) come in as rows of :func:`path_rows` (the reference functions). :class:`CompiledAgent`
is one robot's :meth:`RobotAgent.command` through the same step; a robot with collision avoidance (which
the step does not have) gets the reference, with the reason in :attr:`CompiledAgent.why`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..model.agent import RobotAgent, agents_for
from ..model.formation import paper_number
from ..model.laws import Law, LocalInfo, control_from_info
from ..model.switching import Mode
from ..model.unicycle import apply_decoupling_inverse, output_velocity
from ..sim.engine import AgentStep, HostedStep, compiled_step

__all__ = [
    "HostedLaws",
    "LawOutput",
    "CompiledAgent",
    "require_no_avoidance",
    "require_paper_law",
    "compiled_step",
    "path_rows",
]


def path_rows(path, times, commutation) -> np.ndarray:
    """The path-table rows the compiled step reads, from the reference (:func:`unimarch.sim.batch.path_table`).

    Parameters
    ----------
    path : ReferencePath
        The leader's path m(t).
    times : float or (G,) array
        Times since the start (s).
    commutation : Commutation
        Its ``theta_reading`` and ``eta4_reading`` select eq. (17)'s and eq. (15)'s readings.

    Returns
    -------
    (G, columns) array
        m, m', m'', eq. (17)'s ``h_d`` and (15)'s feed-forward per time (the rows both compiled steps read).
    """
    from ..sim.engine import path_table

    return path_table(
        path, np.atleast_1d(np.asarray(times, dtype=float)), commutation.theta_reading, commutation.eta4_reading
    )


class _Instant:
    """A path known at one instant only: the terms a robot was given."""

    def __init__(self, m, dm, ddm) -> None:
        self.terms = tuple(
            np.full((1, 2), np.nan) if a is None else np.asarray(a, float).reshape(1, 2) for a in (m, dm, ddm)
        )

    def evaluate(self, t):
        return self.terms


def _raise_missing(law, leader, missing, signals) -> None:
    """The reference's error (:func:`unimarch.model.laws.control_from_info`) for the missing-signal bits."""
    for role, rows in (("leader", leader), ("follower", ~leader)):
        bits = int(np.bitwise_or.reduce(missing[rows])) if np.any(rows) else 0
        for i, name in enumerate(signals):
            if bits & (1 << i):
                raise InputError(f"law {law} needs {name} for every {role} in the marching mode; it is missing (nan)")


@dataclass(frozen=True)
class LawOutput:
    """One tick's result for the hosted robots (rows in hosting order; nan rows: not evaluated)."""

    inputs: np.ndarray  # (h, 2) [u, w]
    acceleration: np.ndarray  # (h, 2) realised z'' (what an eta2 follower is sent)
    velocity: np.ndarray  # (h, 2) z' = xi [cos theta, sin theta] (what every follower is sent)


def require_no_avoidance(controller) -> None:
    """Refuse a controller with collision avoidance: the live loop does not give robots the positions of
    the robots near them, so it would run without the field rather than with it."""
    if getattr(controller, "avoidance", None) is not None:
        raise InputError(
            "unimarch live does not support collision avoidance yet ([avoidance] enabled = true); "
            "set avoidance.enabled = false, or simulate it with unimarch run"
        )


def require_paper_law(controller) -> None:
    """Refuse a baseline law (``frontpoint``, ``tracking``): the live agents run eqs. (7)-(9) and (15) only."""
    law = str(getattr(controller, "law", ""))
    if law not in ("eta1", "eta2", "eta3"):
        raise InputError(
            f"unimarch live runs controller.law = eta1, eta2 or eta3; got {law!r} (the baselines run in "
            "simulation: unimarch run or unimarch compare)"
        )


class HostedLaws:
    """The hosted robots' :class:`RobotAgent` laws, stacked.

    Parameters
    ----------
    controller : GroupController
        The scenario's controller (law, formation, gains, commutation).
    hosted : sequence of int
        Array indices of the robots this process hosts, in any order.
    """

    def __init__(self, controller, hosted: Sequence[int]) -> None:
        require_no_avoidance(controller)
        require_paper_law(controller)
        formation = controller.formation
        hosted = [int(k) for k in hosted]
        if not hosted or len(set(hosted)) != len(hosted) or not all(0 <= k < formation.n for k in hosted):
            raise InputError(
                f"hosted robots must be distinct numbers 1..{formation.n}; got {[paper_number(k) for k in hosted]}"
            )
        all_agents = agents_for(controller)
        # parents before their followers (the formation's breadth-first order)
        self.hosted = [k for k in formation.order if k in hosted]
        self.agents: list[RobotAgent] = [all_agents[k] for k in self.hosted]
        self.law = Law(controller.law)
        self.gains, self.commutation = controller.gains, controller.commutation
        self.h = len(self.hosted)
        row = {k: i for i, k in enumerate(self.hosted)}
        parents = [formation.parents[k] for k in self.hosted]
        self.is_leader = np.array([p < 0 for p in parents])
        self.parent = np.array(parents)  # array index, -1 for the leader
        self.local_row = np.array([row.get(p, -1) for p in parents])  # row of a hosted predecessor, else -1
        self.offset = np.array([a.offset for a in self.agents], dtype=float)
        need = [a.required for a in self.agents]
        self._mask = {
            name: np.array([name in r for r in need])
            for name in ("pred_position", "pred_velocity", "pred_acceleration")
        }
        self._chained = self.law == Law.ETA2
        ok, self.why_not_compiled = compiled_step()
        self.step = (
            HostedStep(
                self.law,
                self.gains,
                self.commutation,
                leader=self.is_leader,
                parent_row=self.local_row,
                offset=self.offset,
                required=[a.required for a in self.agents],
            )
            if ok
            else None
        )

    def row(self, index: int) -> int:
        """Row of robot ``index`` (array index) among the hosted robots."""
        return self.hosted.index(index)

    def evaluate(self, state, mode, active, pred_position, pred_velocity, pred_acceleration, m, dm, ddm) -> LawOutput:
        """The law of every active hosted robot for one tick.

        Parameters
        ----------
        state : (h, 4)
            Each robot's measured ``[x, y, theta]`` with its own integrator ``xi`` (``[x, y, xi, theta]``).
        mode : (h,)
            :class:`~unimarch.model.switching.Mode` per robot (rule 16 already applied).
        active : (h,) bool
            Robots whose signals are fresh (the others hold); a follower of an inactive hosted predecessor
            must be inactive too (the caller's watchdog ensures it).
        pred_position : (h, 2)
            The predecessor's measured position (every follower).
        pred_velocity, pred_acceleration : (h, 2)
            Used only for rows whose predecessor is remote: its last published z' (and z'' under eta2).
            Rows with a hosted predecessor get them from that predecessor in this tick.
        m, dm, ddm : (2,)
            The path terms at the tick's time since the shared start.
        """
        state = np.asarray(state, dtype=float)
        active = np.asarray(active, dtype=bool)
        velocity = output_velocity(state)
        inputs = np.full((self.h, 2), np.nan)
        accel = np.full((self.h, 2), np.nan)
        rows = np.flatnonzero(active)
        if rows.size == 0:
            return LawOutput(inputs, accel, velocity)
        local = self.local_row >= 0
        pv = np.where(local[:, None], velocity[np.maximum(self.local_row, 0)], pred_velocity)
        pa = np.where(local[:, None], 0.0, pred_acceleration)  # a hosted predecessor's is added below
        nan = np.nan
        info = LocalInfo(
            state=state[rows],
            is_leader=self.is_leader[rows],
            offset=self.offset[rows],
            pred_position=np.where(self._mask["pred_position"][rows, None], pred_position[rows], nan),
            pred_velocity=np.where(self._mask["pred_velocity"][rows, None], pv[rows], nan),
            pred_acceleration=np.where(self._mask["pred_acceleration"][rows, None], pa[rows], nan),
            path_position=m,
            path_velocity=dm,
            path_acceleration=ddm,
        )
        mode = np.asarray(mode)
        with np.errstate(over="ignore", invalid="ignore"):
            inputs[rows], accel[rows] = control_from_info(self.law, info, mode[rows], self.gains, self.commutation)
            if self._chained:
                chained = local & active & (np.asarray(mode) == Mode.MARCHING) & ~self.is_leader
                if np.any(chained):
                    idx = np.flatnonzero(chained)  # increasing rows: predecessors first
                    ax, ay = accel[:, 0].tolist(), accel[:, 1].tolist()
                    for i, p in zip(idx.tolist(), self.local_row[idx].tolist(), strict=True):
                        ax[i] += ax[p]  # a_i = z_p'' + b_i, z_p'' final since p comes first
                        ay[i] += ay[p]
                    accel[idx, 0], accel[idx, 1] = np.take(ax, idx), np.take(ay, idx)
                    inputs[idx] = apply_decoupling_inverse(state[idx], accel[idx])
        return LawOutput(inputs, accel, velocity)

    def evaluate_compiled(
        self, state, mode, active, pred_position, pred_velocity, pred_acceleration, table, row: int
    ) -> LawOutput:
        """:meth:`evaluate` through the compiled step (the module docstring), robot by robot in hosting order.

        Parameters
        ----------
        state : (h, 4)
            As :meth:`evaluate`.
        mode : (h,) int8
            As :meth:`evaluate` (another dtype would compile another specialisation of the step).
        active : (h,) bool
            As :meth:`evaluate`.
        pred_position : (h, 2)
            As :meth:`evaluate`.
        pred_velocity : (h, 2)
            As :meth:`evaluate`.
        pred_acceleration : (h, 2)
            As :meth:`evaluate`.
        table : (G, columns) array
            Path-table rows (:func:`path_rows`).
        row : int
            The row of this tick.

        Returns
        -------
        LawOutput
            As :meth:`evaluate`; rows of inactive robots nan. Raises :class:`~unimarch.errors.InputError` as
            the reference does where a marching robot lacks a signal its law needs.
        """
        inputs, accel, velocity, missing = self.step(
            state, mode, active, pred_position, pred_velocity, pred_acceleration, table, row
        )
        if missing is not None:
            _raise_missing(self.law, self.is_leader & active & (mode == Mode.MARCHING), missing, self.step.signals)
        return LawOutput(inputs, accel, velocity)

    def evaluate_each(
        self, state, mode, active, pred_position, pred_velocity, pred_acceleration, m, dm, ddm
    ) -> LawOutput:
        """:meth:`evaluate` robot by robot with :meth:`RobotAgent.command` (the per-robot reference, and the
        baseline of ``benchmarks/live_bench.py``): the same signals, one law call per robot."""
        state = np.asarray(state, dtype=float)
        velocity = output_velocity(state)
        inputs = np.full((self.h, 2), np.nan)
        accel = np.full((self.h, 2), np.nan)
        for i, agent in enumerate(self.agents):
            if not active[i]:
                continue
            signals = {}
            if not self.is_leader[i]:
                local = self.local_row[i]
                offered = {
                    "pred_position": pred_position[i],
                    "pred_velocity": velocity[local] if local >= 0 else pred_velocity[i],
                    "pred_acceleration": accel[local] if local >= 0 else pred_acceleration[i],
                }
                signals = {key: value for key, value in offered.items() if key in agent.required}
            with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
                inputs[i], accel[i] = agent.command(
                    state[i], int(mode[i]), path_position=m, path_velocity=dm, path_acceleration=ddm, **signals
                )
        return LawOutput(inputs, accel, velocity)


class CompiledAgent:
    """One robot's :meth:`RobotAgent.command` through the compiled step (:mod:`unimarch.sim.kernels.agent`).

    Eqs. (7)-(9) through ``A^{-1}`` (4), or eta4 (15) with (17), over the agent's neighbours and weights.
    Where the step cannot run the agent (collision avoidance, or no numba) :meth:`command` is the
    reference's and :attr:`why` says why (else it is empty). Each call computes eq. (17) with the numpy
    reference (:func:`path_rows`), which costs more than the step: the live controller precomputes it.

    Parameters
    ----------
    agent : RobotAgent
        The robot's controller.
    """

    def __init__(self, agent: RobotAgent) -> None:
        self.agent = agent
        ok, self.why = compiled_step()
        if ok and agent.avoidance is not None:
            ok, self.why = False, "collision avoidance is not in the compiled step; using RobotAgent.command"
        self.step = (
            AgentStep(
                Law(agent.law),
                agent.gains,
                agent.commutation,
                leader=agent.is_leader,
                required=agent.required,
                neighbours=len(agent.neighbours),
                offsets=agent.offsets,
                weights=agent.weights,
            )
            if ok
            else None
        )

    @property
    def compiled(self) -> bool:
        """True where :meth:`command` runs the compiled step."""
        return self.step is not None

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
        """See :meth:`RobotAgent.command` (the same signals and results, to rounding)."""
        if self.step is None:
            return self.agent.command(
                state,
                mode,
                pred_position=pred_position,
                pred_velocity=pred_velocity,
                pred_acceleration=pred_acceleration,
                path_position=path_position,
                path_velocity=path_velocity,
                path_acceleration=path_acceleration,
                near_positions=near_positions,
                near_velocities=near_velocities,
            )
        table = path_rows(_Instant(path_position, path_velocity, path_acceleration), 0.0, self.agent.commutation)
        inputs, accel, missing = self.step(state, mode, pred_position, pred_velocity, pred_acceleration, table)
        if missing:
            _raise_missing(
                Law(self.agent.law), np.array([self.agent.is_leader]), np.array([missing]), self.step.signals
            )
        return inputs, accel
