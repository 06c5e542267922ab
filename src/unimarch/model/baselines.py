"""The baseline laws as a group controller: front point ([7]) and per-robot tracking (Kanayama 1990).

:class:`BaselineController` has the interface the simulators use for
:class:`~unimarch.model.controller.GroupController` (``law``, ``formation``, ``gains``, ``commutation``,
``avoidance``, ``n``,
``control(state, mode, m, dm, ddm)``), so the numpy reference methods (``rk4``, ``sampled``, ``continuous``)
and the testbed loop run it unchanged. It has no commutation (``commutation is None``: rule (16) never
switches, every robot stays in the marching mode) and no compiled kernels.

How a kinematic law enters the dynamic extension (3)
----------------------------------------------------
Both baselines are kinematic laws: they command ``(v, w)``. The plant keeps the paper's state
``[x, y, xi, theta]`` with ``xi' = u`` for every law, so that every law is scored on the same model,
and ``w`` is applied as it is. The commanded ``v`` enters through a velocity servo
``u = k_v (v - xi)``: a first-order lag of time constant ``1/k_v``, what a robot's built-in velocity loop
does (the paper's YSR-A robots have one). The alternative, "xi is commanded" (``xi := v``), would make
``xi`` jump and leave the plant (3) for these laws only; feeding forward ``v'`` as well would make the
followers of the front-point law need their neighbours' velocities and ``m''``, which [7] does not use.
The price is a tracking lag of order ``|v'| / k_v``; with the default ``k_v = 50 /s`` (20 ms, the testbed
preset's assumed wheel lag) it is well below a millimetre on the paper's parabola.

Information pattern
-------------------
:data:`BASELINE_INFORMATION` declares, as :data:`~unimarch.model.laws.REQUIRED_INFORMATION` does for
eqs. (7)-(9), what each robot's law uses; :func:`required_information` answers for every law.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from ..errors import InputError, SimulationError
from .formation import Formation, paper_number
from .frontpoint import FrontPointGains, front_point, front_point_demand, front_point_inverse
from .laws import REQUIRED_INFORMATION, Law
from .tracking import TrackingGains, kanayama, tracking_reference
from .unicycle import THETA, XI, apply_decoupling

__all__ = [
    "BaselineLaw",
    "BASELINE_INFORMATION",
    "BASELINE_LAWS",
    "ALL_LAWS",
    "required_information",
    "velocity_servo",
    "BaselineController",
    "DEFAULT_LOOKAHEAD",
    "DEFAULT_VELOCITY_GAIN",
    "KANAYAMA_GAINS",
]


class BaselineLaw(StrEnum):
    """A baseline: ``"frontpoint"`` (the front-point marching law of [7]) or ``"tracking"`` (Kanayama 1990)."""

    FRONTPOINT = "frontpoint"
    TRACKING = "tracking"


#: The baselines' names, and every law a scenario can name: the paper's three, then the baselines.
BASELINE_LAWS: tuple[str, ...] = tuple(law.value for law in BaselineLaw)
ALL_LAWS: tuple[str, ...] = tuple(law.value for law in Law) + BASELINE_LAWS

#: Default look-ahead ``l`` (m): about the half-width of the paper's robots (a 7.5 cm cube). ASSUMED.
DEFAULT_LOOKAHEAD = 0.05
#: Default velocity-servo gain ``k_v`` (1/s): a 20 ms velocity loop, as the testbed preset assumes.
DEFAULT_VELOCITY_GAIN = 50.0
#: Kanayama et al.'s published gains ``(k_x, k_y, k_theta)`` (1/s, 1/m^2, 1/m).
KANAYAMA_GAINS = (10.0, 64.0, 16.0)

#: Signals each baseline uses, by role (names as in REQUIRED_INFORMATION; ``pred_front_point`` is each
#: neighbour's front point, ``slot`` the robot's own desired displacement from the leader).
BASELINE_INFORMATION: dict[tuple[BaselineLaw, str], frozenset[str]] = {
    (BaselineLaw.FRONTPOINT, "leader"): frozenset({"state", "path_position", "path_velocity"}),
    (BaselineLaw.FRONTPOINT, "follower"): frozenset({"state", "offset", "weight", "pred_front_point", "path_velocity"}),
    (BaselineLaw.TRACKING, "leader"): frozenset({"state", "path_position", "path_velocity", "path_acceleration"}),
    (BaselineLaw.TRACKING, "follower"): frozenset(
        {"state", "slot", "path_position", "path_velocity", "path_acceleration"}
    ),
}


def required_information(law: str, role: str) -> frozenset[str]:
    """The signals robot role ``role`` (``"leader"`` or ``"follower"``) uses under ``law`` (any of :data:`ALL_LAWS`).

    For eqs. (7)-(9) this is :data:`~unimarch.model.laws.REQUIRED_INFORMATION` (path terms for eta4
    included); for the baselines :data:`BASELINE_INFORMATION`.
    """
    if law in BASELINE_LAWS:
        return BASELINE_INFORMATION[(BaselineLaw(law), role)]
    if law in ALL_LAWS:
        return REQUIRED_INFORMATION[(Law(law), role)]
    raise InputError(f"controller.law must be one of {', '.join(ALL_LAWS)}; got {law!r}")


def velocity_servo(v_command: np.ndarray, xi: np.ndarray, velocity_gain: float) -> np.ndarray:
    """``u = k_v (v - xi)``: how a commanded speed enters the dynamic extension (3) (module docstring)."""
    return velocity_gain * (np.asarray(v_command, dtype=float) - np.asarray(xi, dtype=float))


@dataclass(frozen=True, kw_only=True, eq=False)
class BaselineController:
    """A baseline law for a whole formation; drop-in for :class:`~unimarch.model.controller.GroupController`.

    Parameters
    ----------
    law : BaselineLaw or {"frontpoint", "tracking"}
    formation : Formation
        Who follows whom with which offsets (front point); the slots (tracking).
    gains : FrontPointGains or TrackingGains
        Matching the law.

    Attributes
    ----------
    commutation : None
        No rule (16): every robot is always in the marching mode.
    avoidance : None
        The baselines run without the repulsive field.

    Raises
    ------
    InputError
        Gains of the other law.
    """

    law: BaselineLaw
    formation: Formation
    gains: FrontPointGains | TrackingGains
    commutation: None = None
    avoidance: None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "law", BaselineLaw(self.law))
        wanted = FrontPointGains if self.law == BaselineLaw.FRONTPOINT else TrackingGains
        if not isinstance(self.gains, wanted):
            raise InputError(f"law {self.law} needs {wanted.__name__}; got {type(self.gains).__name__}")

    @property
    def n(self) -> int:
        """Number of robots (of the formation)."""
        return self.formation.n

    def kinematic_command(self, state, m, dm, ddm) -> tuple[np.ndarray, np.ndarray]:
        """The law's ``(v, w)`` for every robot, ``(..., n)`` each, before the velocity servo.

        Parameters
        ----------
        state : array_like, shape (..., n, 4)
            ``[x, y, xi, theta]`` per robot.
        m : array_like, shape (..., 2)
            The path point ``m(t)`` at the same instant(s).
        dm : array_like, shape (..., 2)
            ``m'(t)``.
        ddm : array_like, shape (..., 2)
            ``m''(t)`` (used by the tracking law's turn rate only).

        Returns
        -------
        v, w : ndarray, shape (..., n)
            Commanded speed (m/s) and turn rate (rad/s).
        """
        state = np.asarray(state, dtype=float)
        f = self.formation
        if self.law == BaselineLaw.TRACKING:
            ref = tracking_reference(f.slots(), m, dm, ddm, self.gains.theta_reading)
            return kanayama(state, ref, self.gains)
        ell = self.gains.lookahead
        table = f.table
        p = front_point(state, ell)
        demand = front_point_demand(
            p, p[..., table.index, :], table.offset, table.weight, f.leader_mask(), m, dm, self.gains
        )
        return front_point_inverse(state[..., THETA], demand, ell)

    def control(self, state, mode, m, dm, ddm) -> tuple[np.ndarray, np.ndarray]:
        """Every robot's ``[u, w]`` and realised ``z''`` (eq. 4); ``mode`` is ignored (always marching).

        Parameters
        ----------
        state : array_like, shape (..., n, 4)
            ``[x, y, xi, theta]`` per robot.
        mode : array_like, shape (..., n)
            Unused: the baselines have no eta4.
        m : array_like, shape (..., 2)
            The path point.
        dm : array_like, shape (..., 2)
            Its velocity.
        ddm : array_like, shape (..., 2)
            Its acceleration.

        Returns
        -------
        inputs : ndarray, shape (..., n, 2)
            ``[k_v (v - xi), w]``.
        accel : ndarray, shape (..., n, 2)
            The realised output acceleration ``A(theta, xi) [u, w]``.

        Raises
        ------
        SimulationError
            A non-finite input (the closed loop diverged).
        """
        state = np.asarray(state, dtype=float)
        with np.errstate(over="ignore", invalid="ignore"):
            v, w = self.kinematic_command(state, m, dm, ddm)
            inputs = np.stack([velocity_servo(v, state[..., XI], self.gains.velocity_gain), w], axis=-1)
        bad = ~np.all(np.isfinite(inputs), axis=-1)
        if np.any(bad):
            k = int(np.flatnonzero(bad.reshape(-1, self.n).any(axis=0))[0])
            raise SimulationError(f"the control of robot R{paper_number(k)} is not finite (the closed loop diverged)")
        return inputs, apply_decoupling(state, inputs)
