"""MJCF (MuJoCo's XML model format) of ``n`` identical robots on a floor, from a :class:`PhysicalRobot`.

Each robot is a level body (slides along the world's x, y, z and a yaw hinge; no pitch or roll, see
:mod:`.robot`) whose frame is the wheel-axis midpoint, with two hinged wheels driven by torque motors;
the skid is a site where the plant applies its load and drag. Who touches whom is set by MuJoCo's
collision bits: wheels touch only the floor, chassis only other chassis (so the contact list holds the
robot-robot contacts the proximity report predicts). The floor has zero friction because MuJoCo takes
the larger coefficient of the two geoms in contact: each robot's own coefficients then decide.
Standard library only; the plant (:mod:`.plant`) compiles the text with MuJoCo.
"""

from __future__ import annotations

from .robot import PhysicalRobot

__all__ = [
    "robot_mjcf",
    "body_name",
    "wheel_joint",
    "joint_names",
    "chassis_geom",
    "motor_name",
    "SOLREF_STEPS",
    "SOLIMP",
    "QPOS_PER_ROBOT",
]

#: qpos (and qvel) entries per robot: slides x, y, z, the yaw hinge, the two wheels.
QPOS_PER_ROBOT = 6

#: Contacts as stiff as MuJoCo allows at the step (time constant 2 steps, impedance 0.99): with MuJoCo's
#: defaults (20 ms, 0.9-0.95) a wheel sinks some 0.4 mm under its load and rolls on a radius 1 % short,
#: which drifts a 5 s arc by centimetres.
SOLREF_STEPS = 2
SOLIMP = "0.99 0.99 0.001"

# contype / conaffinity bits: two geoms collide when (a.contype & b.conaffinity) | (b.contype & a.conaffinity)
_FLOOR = 'contype="1" conaffinity="0"'
_ON_FLOOR = 'contype="0" conaffinity="1"'  # wheels, skids
_CHASSIS = 'contype="2" conaffinity="2"'


def body_name(k: int) -> str:
    """Name of robot ``k``'s (array index) chassis body."""
    return f"robot{k}"


def wheel_joint(k: int, side: str) -> str:
    """Name of robot ``k``'s wheel hinge, ``side`` ``"right"`` or ``"left"``."""
    return f"robot{k}_{side}"


def motor_name(k: int, side: str) -> str:
    """Name of robot ``k``'s wheel motor."""
    return f"robot{k}_{side}_motor"


def chassis_geom(k: int) -> str:
    """Name of robot ``k``'s footprint cylinder (the geom of robot-robot contacts)."""
    return f"robot{k}_chassis"


def _f(x: float) -> str:
    return repr(float(x))


def joint_names(k: int) -> tuple[str, ...]:
    """Robot ``k``'s joints in qpos order: slides x, y, z (world axes), yaw hinge, right and left wheel."""
    return (
        f"robot{k}_x",
        f"robot{k}_y",
        f"robot{k}_z",
        f"robot{k}_yaw",
        wheel_joint(k, "right"),
        wheel_joint(k, "left"),
    )


def _robot(k: int, robot: PhysicalRobot) -> str:
    r, L, R, h = robot.wheel_radius, robot.axle_length, robot.radius, robot.body_height
    ixx, iyy, izz = robot.chassis_inertia
    # what turns beyond the disc (rotor through the gear) is the joint's armature, as MuJoCo models it
    disc = robot.wheel_mass * r * r / 2
    jw = min(robot.axle_inertia, disc)
    armature = robot.axle_inertia - jw
    wheel_side = robot.wheel_mass * (3 * r * r + robot.wheel_width**2) / 12  # a disc about a diameter
    xs = robot.skid_distance
    x, y, z, yaw = joint_names(k)[:4]
    wheels = "".join(
        f"""
      <body name="{body_name(k)}_{side}_wheel" pos="0 {_f(pos)} 0">
        <joint name="{wheel_joint(k, side)}" type="hinge" axis="0 1 0" armature="{_f(armature)}"/>
        <inertial pos="0 0 0" mass="{_f(robot.wheel_mass)}" diaginertia="{_f(wheel_side)} {_f(jw)} {_f(wheel_side)}"/>
        <geom type="sphere" size="{_f(r)}" {_ON_FLOOR} condim="3" friction="{_f(robot.wheel_friction)} 0 0"
              rgba=".1 .1 .1 1"/>
      </body>"""
        for side, pos in (("right", -L / 2), ("left", L / 2))
    )
    return f"""
    <body name="{body_name(k)}" pos="0 0 {_f(r)}">
      <joint name="{x}" type="slide" axis="1 0 0"/>
      <joint name="{y}" type="slide" axis="0 1 0"/>
      <joint name="{z}" type="slide" axis="0 0 1"/>
      <joint name="{yaw}" type="hinge" axis="0 0 1"/>
      <inertial pos="{_f(-robot.com_offset)} 0 {_f(h / 2 - r)}" mass="{_f(robot.body_mass)}"
                diaginertia="{_f(ixx)} {_f(iyy)} {_f(izz)}"/>
      <geom name="{chassis_geom(k)}" type="cylinder" size="{_f(R)} {_f(h / 2)}" pos="0 0 {_f(h / 2 - r)}"
            {_CHASSIS} condim="3" friction="0.3 0 0" rgba=".2 .4 .8 .6"/>
      <site name="{body_name(k)}_skid" pos="{_f(-xs)} 0 {_f(-r)}" size="{_f(0.2 * r)}"/>{wheels}
    </body>"""


def robot_mjcf(robot: PhysicalRobot, n: int, timestep: float) -> str:
    """The MJCF text of ``n`` robots (all at the origin; the plant sets their poses) and a floor.

    Parameters
    ----------
    robot : PhysicalRobot
        Every robot's parameters.
    n : int
        Number of robots (bodies ``robot0`` ... in array order).
    timestep : float
        Physics step, seconds.

    Returns
    -------
    str
        The model; actuators are torque motors limited to ``robot.max_torque``, one per wheel, in the
        order right, left of robot 0, then robot 1 ...
    """
    motors = "".join(
        f'\n    <motor name="{motor_name(k, side)}" joint="{wheel_joint(k, side)}" ctrllimited="true" '
        f'ctrlrange="{_f(-robot.max_torque)} {_f(robot.max_torque)}"/>'
        for k in range(n)
        for side in ("right", "left")
    )
    bodies = "".join(_robot(k, robot) for k in range(n))
    return f"""<mujoco model="unimarch robots">
  <option timestep="{_f(timestep)}" integrator="implicitfast" cone="elliptic"/>
  <default>
    <geom solref="{_f(SOLREF_STEPS * timestep)} 1" solimp="{SOLIMP}"/>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 1" {_FLOOR} friction="0 0 0"/>{bodies}
  </worldbody>
  <actuator>{motors}
  </actuator>
</mujoco>
"""
