"""Testbed realism: what the controller sees, what reaches the robots and what the robots can do.

The paper's experiment (Sec. 4.3) ran the laws at ``T_s = 20 ms`` on a control PC, from pose estimates of
an overhead camera (64 frames/s) processed on a second PC, and sent the inputs over an RF link to YSR-A
robots with built-in wheel-velocity loops. This module describes such a testbed as data; the loop that
simulates it is :func:`unimarch.sim.testbed_loop.simulate_testbed` (``simulate(..., method="sampled",
testbed=Testbed(...))``). Every part is optional and its zero value is the ideal sampled-data loop.

Who owns which state
--------------------
The dynamic extension (3) adds the integrator ``xi' = u``. On a testbed that integrator lives in the
**controller**: the law computes ``[u, w]`` from the measured pose ``[x, y, theta]`` and its own ``xi``,
then advances ``xi`` by ``u T_s``. What is sent to a robot is a velocity set-point, the ramp
``v(s) = xi_k + u_k s`` with ``w = w_k`` over the period (so that with nothing else in the way the robot
realises the dynamic extension exactly), and the robot realises ``v`` and ``w`` with its own velocity
loop, subject to its wheel limits. So the same law code (:meth:`GroupController.control`) runs in
simulation and on robots; a robot that cannot follow (saturated wheels, a lost packet, a slow velocity
loop) makes the realised ``v`` differ from the controller's ``xi``, and that mismatch is simulated and
reported (:attr:`unimarch.sim.testbed_loop.TestbedResult.xi_command` against ``states[..., XI]``).

Parts
-----
* :class:`Measurement` -- pose noise, camera rate, latency (pose age when used), dropped frames, and an
  optional predictor that brings a stale pose up to date with the controller's own past commands.
* :class:`CommandPath` -- command packet loss (the robot holds its last set-point, or stops after a
  timeout) and a first-order lag of the robot's velocity loop.
* :class:`RobotLimits` -- maximum wheel speed (saturation that keeps the commanded curvature ``w / v`` by
  scaling both wheels), and controller-side limits on ``xi`` and ``u``.
* :data:`ROBOT_PRESETS` -- robot dimensions with their sources; assumptions are marked as such.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .. import validate
from ..errors import InputError
from ..model.unicycle import DifferentialDrive, wheel_speeds

__all__ = [
    "Measurement",
    "CommandPath",
    "RobotLimits",
    "Testbed",
    "RobotPreset",
    "ROBOT_PRESETS",
    "robot_preset",
    "with_preset",
    "PRESET_KEYS",
    "wheel_scale",
    "saturate_wheels",
    "WheelLimit",
    "COMPENSATIONS",
    "ON_LOSS",
]

COMPENSATIONS = ("none", "predict")
ON_LOSS = ("hold", "stop")


def _probability(name: str, value: object) -> float:
    number = validate.finite(name, value)
    if not 0.0 <= number < 1.0:
        raise InputError(f"{name} must be a probability in [0, 1) (1 would lose everything); got {value!r}")
    return number


def _optional_positive(name: str, value: object, why: str) -> float | None:
    return None if value is None else validate.positive(name, value, why)


@dataclass(frozen=True, kw_only=True)
class Measurement:
    """What the controller sees: camera pose estimates of every robot.

    Parameters
    ----------
    sigma_x, sigma_y : float
        Standard deviation of white Gaussian position noise, metres (>= 0).
    sigma_theta : float
        Standard deviation of the heading noise, radians (>= 0). Noise is added to the continuous
        (unwrapped) heading, as a tracker that unwraps the angle would report it.
    camera_rate : float or None
        Frames per second (> 0). ``None``: one frame at every control sample (synchronous camera).
        Frames are taken at ``j / camera_rate``, ``j = 0, 1, ...``.
    latency : float
        Time from a frame's capture to its availability to the controller, seconds (>= 0). The pose age
        when used is this latency plus the time since the newest delivered frame.
    drop_probability : float
        Probability that a whole frame is lost (in [0, 1)). The controller keeps the last pose it has and
        knows its age.
    compensation : {"none", "predict"}
        ``"predict"`` propagates the (stale) pose to the control instant with the controller's own
        commanded ``[xi, u, w]`` history through the exact held-input solution of (3); it cannot know
        about saturation, lost packets or lag on the robot side.

    Notes
    -----
    Before the first frame has arrived (``t < latency``) the controller uses the initial pose, which it
    is given at ``t = 0`` (its age grows from 0). The noise of every frame is drawn even when the frame
    is then dropped, so changing ``drop_probability`` does not reshuffle the noise sequence.
    """

    sigma_x: float = 0.0
    sigma_y: float = 0.0
    sigma_theta: float = 0.0
    camera_rate: float | None = None
    latency: float = 0.0
    drop_probability: float = 0.0
    compensation: str = "none"

    def __post_init__(self) -> None:
        for name in ("sigma_x", "sigma_y", "sigma_theta", "latency"):
            object.__setattr__(self, name, validate.non_negative(f"measurement.{name}", getattr(self, name)))
        object.__setattr__(
            self,
            "camera_rate",
            _optional_positive(
                "measurement.camera_rate", self.camera_rate, "frames per second; leave it out for a synchronous camera"
            ),
        )
        object.__setattr__(
            self, "drop_probability", _probability("measurement.drop_probability", self.drop_probability)
        )
        validate.choice("measurement.compensation", self.compensation, COMPENSATIONS)

    @property
    def sigma(self) -> np.ndarray:
        """``[sigma_x, sigma_y, sigma_theta]``."""
        return np.array([self.sigma_x, self.sigma_y, self.sigma_theta])


@dataclass(frozen=True, kw_only=True)
class CommandPath:
    """What reaches the robots: the RF link and the robots' built-in velocity loops.

    Parameters
    ----------
    loss_probability : float
        Probability that one robot's command packet of one control period is lost (in [0, 1)),
        independently per robot and period.
    on_loss : {"hold", "stop"}
        ``"hold"``: a robot without a new packet keeps its last set-point (the end value of the last ramp
        it received, with zero acceleration). ``"stop"``: it holds until ``stop_timeout`` seconds have
        passed since the last packet it received, then sets ``v = w = 0``.
    stop_timeout : float
        Seconds without a packet after which a robot with ``on_loss = "stop"`` stops (>= 0; 0 stops at
        the first lost packet).
    wheel_lag : float
        Time constant ``tau`` of the robot's velocity loop, seconds (>= 0): the realised ``[v, w]``
        follow the (saturated) set-point through ``tau [v, w]' = set-point - [v, w]``. 0: no lag.
    """

    loss_probability: float = 0.0
    on_loss: str = "hold"
    stop_timeout: float = 0.0
    wheel_lag: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "loss_probability", _probability("command.loss_probability", self.loss_probability))
        validate.choice("command.on_loss", self.on_loss, ON_LOSS)
        for name in ("stop_timeout", "wheel_lag"):
            object.__setattr__(self, name, validate.non_negative(f"command.{name}", getattr(self, name)))


@dataclass(frozen=True, kw_only=True)
class RobotLimits:
    """Limits of the robots (wheel speed) and of the controller's integrator (``xi``, ``u``).

    Parameters
    ----------
    max_wheel_speed : float or None
        Largest wheel angular speed, rad/s (> 0). A set-point that would exceed it on either wheel is
        scaled down, both wheels by the same factor, so the curvature ``w / v`` is kept
        (:func:`saturate_wheels`). Needs the robot's geometry (:class:`~unimarch.model.unicycle.DifferentialDrive`).
    max_xi : float or None
        Controller-side bound on ``|xi|``, m/s (> 0): ``u`` is limited so that the integrator lands on the
        bound at the end of the period instead of passing it (an anti-windup clamp).
    max_u : float or None
        Controller-side bound on ``|u|``, m/s^2 (> 0).
    """

    max_wheel_speed: float | None = None
    max_xi: float | None = None
    max_u: float | None = None

    def clip_acceleration(self, u: np.ndarray, xi: np.ndarray, period: float) -> np.ndarray:
        """The controller-side limits: ``u`` clipped to ``max_u`` and so that ``xi + u period`` stays within
        ``max_xi`` (the simulated testbed and the live controllers apply the same).

        Parameters
        ----------
        u : (n,) array
            The law's accelerations (m/s^2).
        xi : (n,) array
            The controllers' speeds (m/s).
        period : float
            The control period (s).

        Returns
        -------
        (n,) array
            The clipped accelerations (``u`` itself when neither limit is set).
        """
        if self.max_u is not None:
            u = np.clip(u, -self.max_u, self.max_u)
        if self.max_xi is not None:
            u = np.clip(u, (-self.max_xi - xi) / period, (self.max_xi - xi) / period)
        return u

    def __post_init__(self) -> None:
        object.__setattr__(
            self,
            "max_wheel_speed",
            _optional_positive(
                "robot.max_wheel_speed", self.max_wheel_speed, "rad/s; leave it out for unlimited wheels"
            ),
        )
        object.__setattr__(
            self, "max_xi", _optional_positive("robot.max_xi", self.max_xi, "m/s; leave it out for no limit")
        )
        object.__setattr__(
            self, "max_u", _optional_positive("robot.max_u", self.max_u, "m/s^2; leave it out for no limit")
        )


@dataclass(frozen=True, kw_only=True)
class Testbed:
    """A testbed: measurement, command path, robot geometry and limits, anti-chattering, seed.

    Parameters
    ----------
    measurement : Measurement
        What the controller sees (pose noise, camera rate, latency, drops); default ideal.
    command : CommandPath
        What reaches the robots (packet loss, velocity-loop lag); default ideal.
    robot : DifferentialDrive or None
        Geometry, needed for ``limits.max_wheel_speed`` and for wheel-speed metrics.
    limits : RobotLimits
        Wheel-speed saturation and the controller's limits on ``xi`` and ``u``; default none.
    min_dwell : float
        Minimum time a robot stays in eta4 once it has entered it, seconds (>= 0): rule (16) may only
        return it to the marching law after ``min_dwell``. An anti-chattering option for noisy ``xi``
        (see ``docs/realism.md`` for a measured comparison with the exit hysteresis
        ``controller.delta_exit``). 0: rule (16) as is.
    seed : int
        Seed of the run's random numbers (>= 0). Noise, frame drops and packet losses draw from three
        independent streams spawned from it (``numpy.random.SeedSequence(seed).spawn(3)``), so enabling
        one does not change the others; no global random state is used.

    Raises
    ------
    InputError
        A part of the wrong type, ``limits.max_wheel_speed`` without ``robot``, ``min_dwell < 0``, a seed that
        is not a whole number >= 0.
    """

    __test__ = False  # not a pytest test class, despite the name

    measurement: Measurement = field(default_factory=Measurement)
    command: CommandPath = field(default_factory=CommandPath)
    robot: DifferentialDrive | None = None
    limits: RobotLimits = field(default_factory=RobotLimits)
    min_dwell: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name, kind in (("measurement", Measurement), ("command", CommandPath), ("limits", RobotLimits)):
            if not isinstance(getattr(self, name), kind):
                raise InputError(f"testbed.{name} must be a {kind.__name__}; got {getattr(self, name)!r}")
        if self.robot is not None and not isinstance(self.robot, DifferentialDrive):
            raise InputError(f"testbed.robot must be a DifferentialDrive or None; got {self.robot!r}")
        if self.limits.max_wheel_speed is not None and self.robot is None:
            raise InputError(
                "robot.max_wheel_speed needs the robot's geometry; set robot.wheel_radius and "
                "robot.axle_length (or robot.preset)"
            )
        object.__setattr__(self, "min_dwell", validate.non_negative("controller.min_dwell", self.min_dwell))
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise InputError(f"simulation.seed must be a whole number >= 0; got {self.seed!r}")
        object.__setattr__(self, "seed", int(self.seed))

    def generators(self) -> tuple[np.random.Generator, np.random.Generator, np.random.Generator]:
        """Independent random generators, spawned from ``seed``, one per source of randomness.

        Returns
        -------
        noise, drops, losses : numpy.random.Generator
            For pose noise, frame drops and packet losses; the same seed gives the same streams.
        """
        return tuple(np.random.default_rng(s) for s in np.random.SeedSequence(self.seed).spawn(3))


# ---------------------------------------------------------------------------------------------- saturation
def wheel_scale(v, w, robot: DifferentialDrive, max_wheel_speed: float) -> np.ndarray:
    """Factor ``sigma in (0, 1]`` that brings both wheel speeds of ``(v, w)`` within ``max_wheel_speed``.

    ``sigma = min(1, max_wheel_speed / max(|omega_R|, |omega_L|))`` with the wheel speeds of
    :func:`unimarch.model.unicycle.wheel_speeds`; ``(sigma v, sigma w)`` keeps the curvature ``w / v``.
    """
    right, left = wheel_speeds(v, w, robot)
    peak = np.maximum(np.abs(right), np.abs(left))
    over = peak > max_wheel_speed
    return np.divide(max_wheel_speed, peak, out=np.ones_like(peak), where=over)


def saturate_wheels(v, w, robot: DifferentialDrive, max_wheel_speed: float):
    """Curvature-preserving saturation: returns ``(sigma v, sigma w, sigma)`` (see :func:`wheel_scale`)."""
    sigma = wheel_scale(v, w, robot, max_wheel_speed)
    return sigma * np.asarray(v, float), sigma * np.asarray(w, float), sigma


@dataclass(frozen=True, kw_only=True)
class WheelLimit:
    """The wheel limit of a robot under ``rk4`` and ``continuous``: the same curvature-keeping saturation as
    the sampled testbed's (:func:`wheel_scale`), applied at every instant.

    The controller's integrator ``xi`` (3) integrates ``u`` as commanded; the robot realises
    ``v = sigma xi`` and ``sigma w`` with ``sigma = min(1, max_wheel_speed r / (|xi| + |w| L / 2))``, so
    ``x' = sigma xi cos(theta)``, ``y' = sigma xi sin(theta)``, ``theta' = sigma w``. This is the limit, as
    the control period goes to 0, of what the sampled testbed loop simulates (``docs/realism.md``).

    Parameters
    ----------
    robot : DifferentialDrive
        Wheel radius ``r`` and axle length ``L``.
    max_wheel_speed : float
        Largest wheel angular speed, rad/s (> 0).
    """

    robot: DifferentialDrive
    max_wheel_speed: float

    def __post_init__(self) -> None:
        if not isinstance(self.robot, DifferentialDrive):
            raise InputError(f"a wheel limit needs the robot's geometry (a DifferentialDrive); got {self.robot!r}")
        object.__setattr__(
            self, "max_wheel_speed", validate.positive("robot.max_wheel_speed", self.max_wheel_speed, "rad/s")
        )

    def excess(self, xi, w) -> np.ndarray:
        """``max(|omega_R|, |omega_L|) - max_wheel_speed`` (rad/s): > 0 where the wheels saturate.

        Parameters
        ----------
        xi : array_like
            Commanded speed (m/s).
        w : array_like
            Commanded turn rate (rad/s), broadcast against ``xi``.

        Returns
        -------
        ndarray
        """
        r, half = self.robot.wheel_radius, self.robot.axle_length / 2
        return (np.abs(xi) + half * np.abs(w)) / r - self.max_wheel_speed

    def ratio(self, xi, w) -> np.ndarray:
        """``max_wheel_speed / max(|omega_R|, |omega_L|)`` (inf for a robot at rest); the scale is its
        ``min(1, .)``, and the saturated branch's right-hand side uses the ratio itself.

        Parameters
        ----------
        xi : array_like
            Commanded speed (m/s).
        w : array_like
            Commanded turn rate (rad/s), broadcast against ``xi``.

        Returns
        -------
        ndarray
        """
        r, half = self.robot.wheel_radius, self.robot.axle_length / 2
        peak = (np.abs(xi) + half * np.abs(w)) / r
        with np.errstate(divide="ignore"):
            return np.where(peak > 0, self.max_wheel_speed / np.where(peak > 0, peak, 1.0), np.inf)

    def scale(self, xi, w) -> np.ndarray:
        """``sigma = min(1, ratio)``: the factor of the realised ``v`` and ``w`` (same as :func:`wheel_scale`).

        Parameters
        ----------
        xi : array_like
            Commanded speed (m/s).
        w : array_like
            Commanded turn rate (rad/s), broadcast against ``xi``.

        Returns
        -------
        ndarray
        """
        return np.minimum(1.0, self.ratio(xi, w))


# ---------------------------------------------------------------------------------------------- presets
@dataclass(frozen=True, kw_only=True)
class RobotPreset:
    """Documented dimensions of a robot. ``assumed`` lists the values that are not from a source."""

    name: str
    wheel_radius: float
    axle_length: float
    max_wheel_speed: float
    radius: float
    source: str
    assumed: tuple[str, ...] = ()

    def drive(self) -> DifferentialDrive:
        """The preset's geometry as a :class:`~unimarch.model.unicycle.DifferentialDrive` (radius included)."""
        return DifferentialDrive(wheel_radius=self.wheel_radius, axle_length=self.axle_length, radius=self.radius)


ROBOT_PRESETS: dict[str, RobotPreset] = {
    # The paper (Sec. 4.3) names the Yujin YSR-A (a FIRA MiroSot soccer robot with two brushless motors,
    # 512-pulse encoders and built-in velocity controllers) but gives none of its dimensions. MiroSot
    # robots must fit a 7.5 cm cube (FIRA MiroSot rules), which bounds the axle length; the wheel radius,
    # the axle length and the wheel speed limit below are our assumptions within that bound.
    "ysr-a-assumed": RobotPreset(
        name="Yujin YSR-A (dimensions assumed)",
        wheel_radius=0.025,
        axle_length=0.07,
        max_wheel_speed=40.0,
        radius=0.0375,
        source="Hernandez-Martinez et al. 2013, Sec. 4.3 (model only); FIRA MiroSot rules: robot within "
        "7.5 cm x 7.5 cm x 7.5 cm",
        assumed=(
            "wheel_radius = 25 mm (assumed)",
            "axle_length = 70 mm (assumed, < 75 mm body)",
            "radius = 37.5 mm (assumed: the disc inscribed in the 7.5 cm square body; its corners reach 53 mm)",
            "max_wheel_speed = 40 rad/s, i.e. 1 m/s at the rim (assumed; MiroSot robots are often "
            "faster, so this is conservative)",
        ),
    ),
    # e-puck: http://www.e-puck.org (Mechanics): wheel diameter about 41 mm, distance between the wheels
    # about 53 mm, maximum about 1000 steps/s = one wheel revolution per second.
    "e-puck": RobotPreset(
        name="EPFL e-puck",
        wheel_radius=0.0205,
        axle_length=0.053,
        max_wheel_speed=2.0 * math.pi,
        radius=0.035,
        source="e-puck.org, 'Mechanics of the e-puck': wheel diameter ~41 mm, wheel distance ~53 mm, "
        "max ~1000 steps/s = 1 rev/s; body diameter 70 mm",
    ),
    # TurtleBot3 Burger: ROBOTIS e-Manual 'Specifications' (max 0.22 m/s, 2.84 rad/s) and the
    # turtlebot3 description/firmware (wheel radius 0.033 m, wheel separation 0.160 m).
    "turtlebot3-burger": RobotPreset(
        name="ROBOTIS TurtleBot3 Burger",
        wheel_radius=0.033,
        axle_length=0.160,
        max_wheel_speed=0.22 / 0.033,
        radius=0.105,
        source="ROBOTIS e-Manual, TurtleBot3 Specifications (max translational velocity 0.22 m/s, footprint "
        "138 x 178 mm); turtlebot3 URDF/firmware: wheel radius 0.033 m, separation 0.160 m; "
        "turtlebot3_navigation2 burger.yaml: robot_radius 0.105 m",
        assumed=(
            "max_wheel_speed = 0.22 m/s / 0.033 m = 6.67 rad/s (derived from the vehicle's top "
            "speed, not a motor rating)",
        ),
    ),
}


def robot_preset(name: str) -> RobotPreset:
    """The preset ``name`` of :data:`ROBOT_PRESETS`; an unknown name fails with "did you mean"."""
    from ..validate import suggest

    if name not in ROBOT_PRESETS:
        hint = suggest(name, ROBOT_PRESETS)
        fix = f"did you mean {hint!r}?" if hint else f"choose one of {', '.join(sorted(ROBOT_PRESETS))}"
        raise InputError(f"robot.preset {name!r} is not a known robot; {fix}")
    return ROBOT_PRESETS[name]


#: The keys of a ``[robot]`` table a named preset fills in.
PRESET_KEYS = ("wheel_radius", "axle_length", "max_wheel_speed", "radius")


def with_preset(table: dict) -> dict:
    """A ``[robot]`` table with its named ``preset``'s values where the table has none (explicit keys win);
    a table without a known preset is returned as it is (a copy).

    Parameters
    ----------
    table : dict
        The ``[robot]`` table (keys of the scenario schema, ``preset`` optional).

    Returns
    -------
    dict
        A new table.
    """
    out = dict(table)
    preset = ROBOT_PRESETS.get(out.get("preset"))
    if preset is not None:
        for key in PRESET_KEYS:
            out.setdefault(key, getattr(preset, key))
    return out
