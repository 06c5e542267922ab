"""``simulation.method = "physics"``: the sampled-data controller against the MuJoCo plant.

The loop is the testbed's (:func:`unimarch.sim.testbed_loop.simulate_testbed`): the same camera model
(noise, rate, latency, drops of ``[measurement]``), the same law code and control period, the same radio
link (``[command]``: losses, hold or stop) and wheel-speed saturation; only the robots differ: instead of
realising the set-point ramp exactly, rigid bodies (:class:`.plant.PhysicsPlant`) follow it through their
wheel servos, motors, tyres and skids. ``command.wheel_lag``, the kinematic loop's stand-in for the
robots' velocity loop, is not used (the servos are that loop, ``robot.servo_bandwidth``; a note says so).

The result is a :class:`PhysicsResult`: a :class:`~unimarch.sim.testbed_loop.TestbedResult` (so metrics,
figures, ``report.html`` and ``result.npz`` treat it as any run) with what only physics shows.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, fields

import numpy as np

from ... import validate
from ...errors import InputError
from ...model.formation import paper_number
from ..testbed import Testbed
from ..testbed_loop import TestbedResult, simulate_testbed
from .robot import PhysicalRobot

__all__ = ["PhysicsSettings", "PhysicsResult", "simulate_physics", "physics_metrics", "DEFAULT_RATE"]

#: Physics steps per second unless ``simulation.physics_rate`` says otherwise.
DEFAULT_RATE = 500.0


@dataclass(frozen=True, kw_only=True)
class PhysicsSettings:
    """What a physics run needs beyond a testbed: the robot and the physics rate.

    Parameters
    ----------
    robot : PhysicalRobot
        Every robot's rigid-body parameters.
    rate : float
        Physics steps per second (>= 100; a control period is cut into ``ceil(T_s rate)`` equal steps).
    """

    robot: PhysicalRobot
    rate: float = DEFAULT_RATE

    def __post_init__(self) -> None:
        if not isinstance(self.robot, PhysicalRobot):
            raise InputError(f"physics.robot must be a PhysicalRobot; got {self.robot!r}")
        rate = validate.positive("simulation.physics_rate", self.rate, "physics steps per second")
        if rate < 100:
            raise InputError(
                f"simulation.physics_rate = {rate:g} Hz is too slow for the wheel servos and "
                "contacts; choose simulation.physics_rate >= 500"
            )
        object.__setattr__(self, "rate", rate)


@dataclass(frozen=True, kw_only=True, eq=False)
class PhysicsResult(TestbedResult):
    """A :class:`~unimarch.sim.testbed_loop.TestbedResult` of rigid-body robots.

    ``states`` hold the pose of the wheel-axis midpoint and the realised forward speed; ``realised`` the
    realised ``[v, w]``. Extra fields:

    * ``physics`` -- the :class:`PhysicsSettings` (robot, rate);
    * ``peak_torque``, ``time_at_limit``, ``peak_slip``, ``time_slipping``, ``peak_skid``,
      ``time_in_contact`` ``(n,)`` -- see :class:`~unimarch.sim.physics.plant.PhysicsRecord`;
    * ``period_torque``, ``period_slip`` ``(K, n)`` -- per control period (times ``sample_t``), the largest
      motor torque and wheel slip speed;
    * ``contacts`` -- ``((i, j), first_time, total_time)`` of every pair of chassis that touched, from
      MuJoCo's contact list.
    """

    physics: PhysicsSettings
    peak_torque: np.ndarray
    time_at_limit: np.ndarray
    peak_slip: np.ndarray
    time_slipping: np.ndarray
    peak_skid: np.ndarray
    time_in_contact: np.ndarray
    period_torque: np.ndarray
    period_slip: np.ndarray
    contacts: tuple


def simulate_physics(
    controller,
    path,
    x0: np.ndarray,
    t_final: float,
    *,
    control_period: float,
    output_dt: float,
    testbed: Testbed | None,
    physics: PhysicsSettings,
    engine: str = "auto",
) -> PhysicsResult:
    """Simulate the sampled-data loop with MuJoCo robots.

    Parameters
    ----------
    controller, path, x0, t_final :
        As for :func:`unimarch.sim.simulate.simulate` (``x0`` already checked, ``(n, 4)``).
    control_period, output_dt : float
        ``T_s`` and the output spacing, as for ``method = "sampled"``.
    testbed : Testbed or None
        Camera, radio link, wheel-speed limit, dwell and seed; None: an ideal camera and link. Its
        ``robot`` geometry, if any, must be the physical robot's.
    physics : PhysicsSettings
        The robot and the physics rate.
    engine : {"auto", "numpy", "numba"}
        Who computes the law each period: the compiled per-robot step (:mod:`unimarch.sim.compiled_law`;
        ``"auto"`` where it covers the controller), or the numpy reference ``GroupController.control``.

    Returns
    -------
    PhysicsResult

    Raises
    ------
    InputError
        A testbed robot other than the physical one (``command.wheel_lag`` is not used: the servos stand
        for it, and a note says so); ``engine = "numba"`` for a controller the compiled step does not cover.
    MissingExtraError
        MuJoCo is not installed.
    """
    from .plant import PhysicsPlant

    if not isinstance(physics, PhysicsSettings):
        raise InputError("simulation.method = 'physics' needs the robot's physical parameters ([robot])")
    drive = physics.robot.drive()
    testbed = testbed if testbed is not None else Testbed()
    notes = []
    if testbed.command.wheel_lag:  # the kinematic stand-in for the velocity loop; the servos are the real one
        notes.append(
            f"command.wheel_lag = {testbed.command.wheel_lag:g} s is not used by simulation.method = "
            f"'physics': the wheel servos (robot.servo_bandwidth = {physics.robot.servo_bandwidth:g} rad/s) "
            "are the robots' velocity loop"
        )
        testbed = dataclasses.replace(testbed, command=dataclasses.replace(testbed.command, wheel_lag=0.0))
    if testbed.robot is not None and testbed.robot != drive:
        raise InputError("the testbed's robot geometry differs from the physical robot's; give one [robot]")
    testbed = dataclasses.replace(testbed, robot=drive)
    law = _law(controller, path, engine)
    plant = PhysicsPlant(physics.robot, x0, physics.rate)
    base = simulate_testbed(
        controller,
        path,
        x0,
        t_final,
        control_period=control_period,
        output_dt=output_dt,
        testbed=testbed,
        plant=plant,
        method="physics",
        law=law,
    )
    rec = plant.record
    contacts = tuple((pair, rec.first_contact[pair], rec.pair_time[pair]) for pair in sorted(rec.first_contact))
    return PhysicsResult(
        **{f.name: getattr(base, f.name) for f in fields(TestbedResult) if f.name != "notes"},
        physics=physics,
        peak_torque=rec.peak_torque.copy(),
        time_at_limit=rec.time_at_limit.copy(),
        peak_slip=rec.peak_slip.copy(),
        time_slipping=rec.time_slipping.copy(),
        peak_skid=rec.peak_skid.copy(),
        time_in_contact=rec.time_in_contact.copy(),
        period_torque=np.array(rec.period_torque),
        period_slip=np.array(rec.period_slip),
        contacts=contacts,
        notes=tuple(notes),
    )


def _law(controller, path, engine: str):
    """The loop's ``law`` argument for ``engine``: None (numpy) or a builder of the compiled law."""
    if engine == "numpy":
        return None
    from ..compiled_law import compiled_law

    def build(times):
        law, why = compiled_law(controller, path, times)
        if law is None and engine == "numba":
            raise InputError(f"simulation.engine = 'numba': {why}; set simulation.engine = 'auto' or 'numpy'")
        return law

    return build


def physics_metrics(result: PhysicsResult) -> dict:
    """What only physics shows, as plain JSON-ready values (per robot in array order R1..Rn).

    Parameters
    ----------
    result : PhysicsResult

    Returns
    -------
    dict
        ``physics_rate`` (Hz), ``max_torque`` (N m), ``peak_motor_torque`` (N m), ``time_at_torque_limit``
        (s), ``peak_wheel_slip`` (m/s), ``time_slipping`` (s, slip above ``slip_threshold``),
        ``peak_lateral_skid`` (m/s), ``time_in_body_contact`` (s), ``body_contacts`` (one entry per pair:
        robots by paper number, ``first_t``, ``time``), ``first_body_contact_t`` (s or None).
    """
    from .plant import SLIP_THRESHOLD

    first = min((c[1] for c in result.contacts), default=None)
    return {
        "physics_rate": result.physics.rate,
        "max_torque": result.physics.robot.max_torque,
        "peak_motor_torque": result.peak_torque.tolist(),
        "time_at_torque_limit": result.time_at_limit.tolist(),
        "peak_wheel_slip": result.peak_slip.tolist(),
        "slip_threshold": SLIP_THRESHOLD,
        "time_slipping": result.time_slipping.tolist(),
        "peak_lateral_skid": result.peak_skid.tolist(),
        "time_in_body_contact": result.time_in_contact.tolist(),
        "body_contacts": [
            {"robots": [f"R{paper_number(i)}", f"R{paper_number(j)}"], "first_t": float(t0), "time": float(dt)}
            for (i, j), t0, dt in result.contacts
        ],
        "first_body_contact_t": None if first is None else float(first),
        "contact": first is not None and math.isfinite(first),
    }
