"""The physical robot: what a rigid-body model of a differential-drive robot needs beyond its geometry.

:class:`PhysicalRobot` holds the dimensions, masses, inertias, frictions, the motor torque limit and the
wheel-velocity servo that stands for a robot's built-in velocity controller; it is validated once and
immutable. :data:`PHYSICAL_PRESETS` gives the paper's YSR-A with every number stated as assumed, with its
reasoning (the paper gives none of them). :mod:`.mjcf` turns a robot into a MuJoCo model; nothing here
imports MuJoCo.

The body frame
--------------
The body's origin is the midpoint of the wheel axis (the paper's output point ``z``), at wheel-axis height;
``x`` points forward, ``y`` to the left; the right wheel sits at ``y = -L/2``. The footprint is a vertical
cylinder of ``radius`` centred on that origin, so two bodies touch exactly when the proximity report's
centre distance reaches ``2 radius``.

The chassis stays level: pitch and roll are not modelled (the skids hold it), so the motors' reaction
torque does not tilt it and transfers no weight. Its centre of mass sits ``com_offset`` behind the axle,
so the rear skid, ``CASTER_POSITION_SHARE x radius`` behind it, carries the share ``com_offset / x_skid`` of
the chassis' weight (:attr:`PhysicalRobot.skid_load`) and drags with Coulomb friction ``caster_friction``
at its point; the wheels carry the rest. (A free chassis on stiff skid contacts rocks and hops under full
torque at these sizes: MuJoCo then shows contact chatter rather than the robot.)
"""

from __future__ import annotations

from dataclasses import dataclass, fields

from ... import validate
from ...errors import InputError
from ...model.unicycle import DifferentialDrive

__all__ = ["PhysicalRobot", "PHYSICAL_PRESETS", "PHYSICAL_KEYS", "physical_robot", "CASTER_POSITION_SHARE", "GRAVITY"]

#: The skid's distance behind the axle as a share of the footprint radius (it stays inside the footprint).
CASTER_POSITION_SHARE = 0.8
#: m/s^2, as MuJoCo's default.
GRAVITY = 9.81

#: ``[robot]`` keys of the physics plant (beyond wheel_radius, axle_length, radius) and what each means.
PHYSICAL_KEYS: dict[str, str] = {
    "body_mass": "kg, the chassis with everything but the wheels (> 0)",
    "wheel_mass": "kg, one wheel with its hub (> 0)",
    "body_height": "m, height of the footprint cylinder (> 0)",
    "wheel_width": "m, so that L/2 + width/2 <= radius (> 0)",
    "com_offset": "m, the chassis' centre of mass behind the axle (>= 0, short of the skid at 0.8 radius)",
    "body_inertia": "kg m^2, [Ixx, Iyy, Izz] about the chassis' centre of mass (each > 0); "
    "default a solid cylinder of the footprint",
    "wheel_inertia": "kg m^2, one wheel about its axle, rotor and gear included (> 0); default a solid disc",
    "wheel_friction": "wheel-floor Coulomb coefficient (>= 0)",
    "caster_friction": "skid-floor Coulomb coefficient (>= 0)",
    "max_torque": "N m at one wheel, the motor's torque limit (> 0)",
    "servo_bandwidth": "rad/s, natural frequency of the wheel-velocity loop (> 0)",
}


@dataclass(frozen=True, kw_only=True)
class PhysicalRobot:
    """A differential-drive robot as rigid bodies: two driven wheels, two skids, a cylindrical chassis.

    Parameters
    ----------
    wheel_radius, axle_length, radius : float
        ``r``, ``L`` (between the wheels' mid-planes) and the footprint radius, metres (> 0).
    body_mass, wheel_mass : float
        Chassis mass and one wheel's mass, kg (> 0).
    body_height, wheel_width : float
        Chassis height and wheel width, metres (> 0).
    com_offset : float
        The chassis' centre of mass behind the axle, metres (>= 0, in front of the skid): the skid's load.
    body_inertia : tuple of 3 floats or None
        Chassis principal inertia ``[Ixx, Iyy, Izz]`` about its centre of mass, kg m^2; None: a solid
        cylinder of ``radius`` and ``body_height`` with ``body_mass``.
    wheel_inertia : float or None
        One wheel's inertia about its axle with everything that turns with it (rotor through the gear),
        kg m^2; None: a solid disc ``wheel_mass r^2 / 2``.
    wheel_friction, caster_friction : float
        Coulomb coefficients against the floor (>= 0).
    max_torque : float
        Largest motor torque at one wheel, N m (> 0).
    servo_bandwidth : float
        ``omega_n`` of each wheel's velocity loop, rad/s (> 0): a PI loop, critically damped on the
        straight-line inertia of one wheel (:attr:`servo_gains`).

    Raises
    ------
    InputError
        One line naming the field, the value and the fix, for any physically impossible value (a mass or
        a dimension <= 0, a friction < 0, a wheel that sticks out of the footprint, a centre of mass behind
        the skid, an inertia that violates the triangle inequality ...).
    """

    wheel_radius: float
    axle_length: float
    radius: float
    body_mass: float
    wheel_mass: float
    body_height: float
    wheel_width: float
    com_offset: float = 0.0
    body_inertia: tuple[float, float, float] | None = None
    wheel_inertia: float | None = None
    wheel_friction: float = 1.0
    caster_friction: float = 0.0
    max_torque: float = 1.0
    servo_bandwidth: float = 100.0

    def __post_init__(self) -> None:
        for name in (
            "wheel_radius",
            "axle_length",
            "radius",
            "body_mass",
            "wheel_mass",
            "body_height",
            "wheel_width",
            "max_torque",
            "servo_bandwidth",
        ):
            object.__setattr__(
                self, name, validate.positive(f"robot.{name}", getattr(self, name), PHYSICAL_KEYS.get(name, "metres"))
            )
        for name in ("wheel_friction", "caster_friction", "com_offset"):
            object.__setattr__(self, name, validate.non_negative(f"robot.{name}", getattr(self, name)))
        edge = self.axle_length / 2 + self.wheel_width / 2
        if edge > self.radius * (1 + 1e-12):
            raise InputError(
                f"robot.wheel_width = {self.wheel_width:g} m puts the wheel's outer face at "
                f"{edge:g} m from the centre, outside the footprint robot.radius = {self.radius:g} m; "
                f"choose wheel_width <= {2 * (self.radius - self.axle_length / 2):g} or a larger radius"
            )
        if self.wheel_radius >= self.radius:
            raise InputError(
                f"robot.wheel_radius = {self.wheel_radius:g} m is not inside the footprint "
                f"robot.radius = {self.radius:g} m; choose a wheel radius below the body's"
            )
        if self.com_offset >= self.skid_distance:
            raise InputError(
                f"robot.com_offset = {self.com_offset:g} m puts the centre of mass behind the skid at "
                f"{self.skid_distance:g} m (the robot would tip over); choose com_offset < "
                f"{self.skid_distance:g}"
            )
        if self.body_inertia is not None:
            inertia = self.body_inertia
            if not isinstance(inertia, (list, tuple)) or len(inertia) != 3:
                raise InputError(f"robot.body_inertia must be three numbers [Ixx, Iyy, Izz] (kg m^2); got {inertia!r}")
            values = tuple(
                validate.positive(f"robot.body_inertia[{k + 1}]", v, "kg m^2") for k, v in enumerate(inertia)
            )
            a, b, c = values
            if a + b < c or b + c < a or a + c < b:
                raise InputError(
                    f"robot.body_inertia = {list(values)} is not a rigid body's: each moment must be "
                    f"at most the sum of the other two; correct the moments"
                )
            object.__setattr__(self, "body_inertia", values)
        if self.wheel_inertia is not None:
            object.__setattr__(
                self, "wheel_inertia", validate.positive("robot.wheel_inertia", self.wheel_inertia, "kg m^2")
            )

    # ------------------------------------------------------------------------------------------ derived
    @property
    def mass(self) -> float:
        """Total mass, kg: chassis and both wheels."""
        return self.body_mass + 2 * self.wheel_mass

    @property
    def skid_distance(self) -> float:
        """The rear skid's distance behind the axle, m."""
        return CASTER_POSITION_SHARE * self.radius

    @property
    def skid_load(self) -> float:
        """The skid's share of the weight, N: ``m_body g com_offset / x_skid`` (moments about the axle)."""
        return self.body_mass * GRAVITY * self.com_offset / self.skid_distance

    @property
    def chassis_inertia(self) -> tuple[float, float, float]:
        """``[Ixx, Iyy, Izz]`` of the chassis about its centre of mass (given, or the solid cylinder)."""
        if self.body_inertia is not None:
            return self.body_inertia
        m, R, h = self.body_mass, self.radius, self.body_height
        side = m * (3 * R * R + h * h) / 12
        return side, side, m * R * R / 2

    @property
    def axle_inertia(self) -> float:
        """One wheel's inertia about its axle (given, or the solid disc), kg m^2."""
        return self.wheel_inertia if self.wheel_inertia is not None else self.wheel_mass * self.wheel_radius**2 / 2

    @property
    def wheel_load_inertia(self) -> float:
        """Inertia one wheel's motor sees when both wheels drive straight: ``J_w + M r^2 / 2``, kg m^2."""
        return self.axle_inertia + self.mass * self.wheel_radius**2 / 2

    @property
    def servo_gains(self) -> tuple[float, float]:
        """``(kp, ki)`` of the PI wheel-velocity loop: ``kp = 2 omega_n J``, ``ki = omega_n^2 J`` with
        ``J`` = :attr:`wheel_load_inertia` (critically damped on a straight line)."""
        J, wn = self.wheel_load_inertia, self.servo_bandwidth
        return 2.0 * wn * J, wn * wn * J

    @property
    def torque_limited_acceleration(self) -> float:
        """Straight-line acceleration with both motors at ``max_torque`` and no slip, drag or pitch, m/s^2.

        Each wheel: ``J_w a / r = tau - F r``; the robot: ``M a = 2 F``; so ``a = 2 tau / (r (M + 2 J_w / r^2))``.
        """
        r = self.wheel_radius
        return 2 * self.max_torque / (r * (self.mass + 2 * self.axle_inertia / r**2))

    def drive(self) -> DifferentialDrive:
        """The geometry the laws and the proximity report use."""
        return DifferentialDrive(wheel_radius=self.wheel_radius, axle_length=self.axle_length, radius=self.radius)

    def to_table(self) -> dict:
        """The robot as a ``[robot]`` table (every field given), what a saved run writes."""
        out = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if value is not None:
                out[f.name] = list(value) if isinstance(value, tuple) else value
        return out


@dataclass(frozen=True)
class _Assumed:
    value: object
    why: str


# The paper (Sec. 4.3) names the Yujin YSR-A and gives none of its physical data. Geometry follows the
# testbed's preset ysr-a-assumed (unimarch.sim.testbed.ROBOT_PRESETS); the rest is ours, each with why.
_YSR_A: dict[str, _Assumed] = {
    "wheel_radius": _Assumed(0.025, "as preset ysr-a-assumed"),
    "axle_length": _Assumed(0.07, "as preset ysr-a-assumed (< 75 mm body)"),
    "radius": _Assumed(0.0375, "as preset ysr-a-assumed: the disc inscribed in the 7.5 cm square body"),
    "body_height": _Assumed(0.075, "FIRA MiroSot: a robot fits a 7.5 cm cube"),
    "wheel_width": _Assumed(
        0.005, "5 mm, the widest wheel whose outer face stays inside the 37.5 mm disc with L = 70 mm"
    ),
    "body_mass": _Assumed(0.45, "MiroSot robots weigh some 0.4-0.6 kg; motors, batteries and board"),
    "wheel_mass": _Assumed(0.02, "a 50 mm plastic wheel with rubber tyre and hub"),
    "com_offset": _Assumed(
        0.005, "5 mm behind the axle, so the rear skid carries a sixth of the chassis' weight (0.74 N)"
    ),
    "wheel_inertia": _Assumed(
        1.4e-5,
        "disc 0.02 kg x (25 mm)^2 / 2 = 6.3e-6 plus a rotor of ~1.2e-7 kg m^2 "
        "through an assumed 8:1 gear (x 64 = 7.7e-6)",
    ),
    "wheel_friction": _Assumed(0.8, "rubber tyre on the field's painted wood or felt"),
    "caster_friction": _Assumed(0.1, "a polished plastic skid"),
    "max_torque": _Assumed(
        0.03,
        "0.03 N m per wheel: 4.5 m/s^2 straight-line, within the tyres' grip "
        "0.8 x 4.1 N on the wheels = 6.7 m/s^2 (a motor of a few watts through the "
        "assumed gear)",
    ),
    "servo_bandwidth": _Assumed(
        100.0, "100 rad/s: the built-in velocity loop settles within about two 20 ms control periods"
    ),
}


def _preset_values(table: dict[str, _Assumed]) -> dict:
    return {k: a.value for k, a in table.items()}


#: Robot presets with physics: name -> (the parameters, ``key -> reasoning`` of every assumed value).
PHYSICAL_PRESETS: dict[str, tuple[dict, dict[str, str]]] = {
    "ysr-a-assumed": (_preset_values(_YSR_A), {k: f"{a.value!r}: {a.why} (assumed)" for k, a in _YSR_A.items()}),
}


def physical_robot(table: dict) -> PhysicalRobot:
    """A :class:`PhysicalRobot` from a resolved ``[robot]`` table: its own keys, then its preset's.

    Parameters
    ----------
    table : dict
        ``wheel_radius``, ``axle_length``, ``radius`` and the :data:`PHYSICAL_KEYS` (other keys, such as
        ``max_wheel_speed``, are ignored); a ``preset`` of :data:`PHYSICAL_PRESETS` fills what is not given.

    Returns
    -------
    PhysicalRobot

    Raises
    ------
    InputError
        A required value neither given nor in the preset, or an impossible one.
    """
    values = {}
    name = table.get("preset")
    if name is not None and name in PHYSICAL_PRESETS:
        values.update(PHYSICAL_PRESETS[name][0])
    keys = ("wheel_radius", "axle_length", "radius", *PHYSICAL_KEYS)
    values.update({k: table[k] for k in keys if table.get(k) is not None})
    missing = [k for k in ("radius", "body_mass", "wheel_mass", "body_height", "wheel_width") if k not in values]
    if missing:
        known = ", ".join(sorted(PHYSICAL_PRESETS))
        what = PHYSICAL_KEYS.get(missing[0], "m")
        raise InputError(
            f"simulation.method = 'physics' needs robot.{missing[0]} ({what}); "
            f"set it in [robot] or set robot.preset to one with physics: {known}"
        )
    if "body_inertia" in values and values["body_inertia"] is not None:
        values["body_inertia"] = (
            tuple(values["body_inertia"]) if isinstance(values["body_inertia"], list) else values["body_inertia"]
        )
    return PhysicalRobot(**values)
