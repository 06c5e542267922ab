"""The ``[live]`` section of a scenario: robot names, topic templates, message types, QoS and timeouts.

Every key is optional; the defaults run the emulator and the controllers against each other on one
machine. To point unimarch at a lab's robots, change the topic templates (no code needed)::

    [live]
    robot_names = ["tb1", "tb2", "tb3"]                # paper robots R1, R2, R3 (leader last)
    pose_topic = "/vrpn_mocap/{robot}/pose"            # a motion-capture driver's PoseStamped
    command_topic = "/{robot}/diff_drive_controller/cmd_vel"
    command_type = "TwistStamped"                      # Jazzy's diff_drive_controller; "Twist" for turtlesim

A template may use ``{robot}`` (the robot's name), ``{number}`` (the paper's 1-based number) and
``{index}`` (the 0-based array index). See ``docs/live.md`` for every key.
"""

from __future__ import annotations

import math
import os
import re
import string
from dataclasses import dataclass
from pathlib import Path

from ..errors import InputError

__all__ = [
    "LiveSettings",
    "live_settings",
    "LIVE_KEYS",
    "POSE_TYPES",
    "COMMAND_TYPES",
    "COMMAND_STAMPS",
    "DDS_CONFIGS",
    "domain_id_from_env",
    "EstopSettings",
    "estop_settings",
]

POSE_TYPES = {
    "PoseStamped": "geometry_msgs/msg/PoseStamped",
    "Odometry": "nav_msgs/msg/Odometry",
    "turtlesim/Pose": "turtlesim/msg/Pose",
}
COMMAND_TYPES = {"TwistStamped": "geometry_msgs/msg/TwistStamped", "Twist": "geometry_msgs/msg/Twist"}
RELIABILITY = ("best_effort", "reliable")
POSE_AGE_FROM = ("stamp", "receipt")
#: ``controller``: commands stamped with the controller's clock; ``zero``: stamp 0, so a robot driver that
#: checks command age (diff_drive_controller's ``cmd_vel_timeout``) uses its own receive time
COMMAND_STAMPS = ("controller", "zero")
#: ``ros``: Cyclone configured as rmw_cyclonedds configures it from ROS_AUTOMATIC_DISCOVERY_RANGE,
#: ROS_STATIC_PEERS, ROS_LOCALHOST_ONLY and CYCLONEDDS_URI; ``loopback``: the shipped file (this machine
#: only, unicast); ``environment``: CYCLONEDDS_URI or Cyclone's defaults alone; or a file path
DDS_CONFIGS = ("ros", "loopback", "environment")
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_FIELDS = ("robot", "number", "index")

#: key -> (kind, default); defaults that depend on the control period T are computed in live_settings.
LIVE_KEYS: dict[str, tuple[str, object]] = {
    "robot_names": ("names", None),
    "pose_topic": ("robot_topic", "/{robot}/pose"),
    "command_topic": ("robot_topic", "/{robot}/cmd_vel"),
    "velocity_topic": ("robot_topic", "/{robot}/formation/velocity"),
    "acceleration_topic": ("robot_topic", "/{robot}/formation/acceleration"),
    "truth_topic": ("robot_topic", "/{robot}/ground_truth"),
    "estop_topic": ("topic", "/estop"),
    "start_topic": ("topic", "/formation/start_time"),
    "pose_type": (tuple(POSE_TYPES), "PoseStamped"),
    "command_type": (tuple(COMMAND_TYPES), "TwistStamped"),
    "frame_id": ("name", "world"),
    "pose_reliability": (RELIABILITY, "best_effort"),
    "command_reliability": (RELIABILITY, "reliable"),
    "command_depth": ("depth", 10),
    "command_stamp": (COMMAND_STAMPS, "controller"),
    "pose_timeout": ("seconds", "latency + 3 max(frame, T)"),
    "signal_timeout": ("seconds", "3 T"),
    "pose_wait": ("seconds", "T / 4"),
    "pose_age_from": (POSE_AGE_FROM, "stamp"),
    "hold_deceleration": ("deceleration", "robot.max_u, else 1.0"),
    "command_timeout": ("seconds", 0.1),
    "physics_rate": ("rate", 500.0),
    "realtime_priority": ("priority", 0),
    "domain_id": ("domain", None),
    "dds_config": ("config", "ros"),
}


def domain_id_from_env() -> int:
    """``ROS_DOMAIN_ID`` as ROS reads it: unset or empty is 0; otherwise an integer in 0..232."""
    raw = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if not raw:
        return 0
    try:
        value = int(raw)
    except ValueError:
        raise InputError(f"ROS_DOMAIN_ID must be a whole number 0..232; got {raw!r}") from None
    return _domain("ROS_DOMAIN_ID", value)


def _domain(where: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 232:
        raise InputError(f"{where} must be a whole number 0..232 (ROS 2's domain ids on Linux); got {value!r}")
    return value


@dataclass(frozen=True, kw_only=True)
class LiveSettings:
    """The validated ``[live]`` section (see the module docstring and ``docs/live.md``).

    Times are seconds; ``control_period`` is the scenario's ``simulation.control_period``.
    """

    robot_names: tuple[str, ...]
    pose_topic: str
    command_topic: str
    velocity_topic: str
    acceleration_topic: str
    truth_topic: str
    estop_topic: str
    start_topic: str
    pose_type: str
    command_type: str
    frame_id: str
    pose_reliability: str
    command_reliability: str
    command_depth: int
    command_stamp: str
    pose_timeout: float
    signal_timeout: float
    pose_wait: float
    pose_age_from: str
    hold_deceleration: float
    command_timeout: float
    physics_rate: float
    realtime_priority: int
    domain_id: int | None
    dds_config: str
    control_period: float

    @property
    def n(self) -> int:
        return len(self.robot_names)

    def topic(self, template: str, index: int) -> str:
        """The ROS topic of robot ``index`` (array index) for a template."""
        return template.format(robot=self.robot_names[index], number=index + 1, index=index)

    def topics(self, kind: str, index: int) -> str:
        """``kind`` in pose, command, velocity, acceleration, truth: the topic of robot ``index``."""
        return self.topic(getattr(self, f"{kind}_topic"), index)

    @property
    def pose_msg(self) -> str:
        return POSE_TYPES[self.pose_type]

    @property
    def command_msg(self) -> str:
        return COMMAND_TYPES[self.command_type]

    def robot_index(self, label: str) -> int:
        """Array index of a robot given as ``R2`` / ``2`` (paper number) or by its name."""
        text = str(label).strip()
        if text in self.robot_names:
            return self.robot_names.index(text)
        digits = text[1:] if text[:1] in "Rr" else text
        if digits.isdigit() and 1 <= int(digits) <= self.n:
            return int(digits) - 1
        raise InputError(f"robot {label!r} is not one of R1..R{self.n} or the names {', '.join(self.robot_names)}")

    def resolved_domain_id(self) -> int:
        """``live.domain_id`` if set, else ``ROS_DOMAIN_ID``, else 0."""
        return domain_id_from_env() if self.domain_id is None else self.domain_id


def _unknown(key: str) -> InputError:
    # on the error path only: validate imports numpy, which `live estop` never loads
    from ..validate import suggest

    hint = suggest(key, LIVE_KEYS)
    fix = f"; did you mean {hint!r}?" if hint else f"; allowed keys: {', '.join(sorted(LIVE_KEYS))}"
    return InputError(f"unknown key 'live.{key}'{fix}")


def _check_topic(where: str, value, per_robot: bool, n: int) -> str:
    if not isinstance(value, str):
        raise InputError(f"{where} must be a ROS topic name such as '/{{robot}}/cmd_vel'; got {value!r}")
    try:
        fields = {f for _, f, _, _ in string.Formatter().parse(value) if f is not None}
    except ValueError:
        raise InputError(f"{where} has unbalanced braces; got {value!r}") from None
    bad = fields - set(_FIELDS)
    if bad:
        raise InputError(f"{where} may use {{robot}}, {{number}} or {{index}}; got {{{sorted(bad)[0]}}} in {value!r}")
    if per_robot and n > 1 and not fields:
        raise InputError(
            f"{where} must contain {{robot}}, {{number}} or {{index}} so that every robot gets its "
            f"own topic; got {value!r}"
        )
    if not per_robot and fields:
        raise InputError(f"{where} is one topic for all robots; it cannot use {{...}}; got {value!r}")
    sample = value.format(robot="r", number=1, index=0)
    if (
        not sample.startswith("/")
        or sample.endswith("/")
        and sample != "/"
        or "//" in sample
        or not re.fullmatch(r"[A-Za-z0-9_/]+", sample)
        or any(p[:1].isdigit() for p in sample.split("/"))
    ):
        raise InputError(
            f"{where} must be an absolute ROS topic name (start with '/', letters, digits, '_' "
            f"and '/', no part starting with a digit, no '//'); got {value!r}"
        )
    return value


def default_pose_timeout(scenario, period: float) -> float:
    """``live.pose_timeout``'s default: the camera's latency plus three of its frame intervals (at least
    three control periods), so a pose of normal age plus a lost frame or two never holds a robot.

    Parameters
    ----------
    scenario : Scenario or None
        Its ``[measurement]`` (``camera_rate``, ``latency``); none: a synchronous camera without latency.
    period : float
        The control period T, seconds.

    Returns
    -------
    float
        Seconds.
    """
    meas = scenario.testbed.measurement if scenario is not None and scenario.testbed is not None else None
    frame = 1.0 / meas.camera_rate if meas is not None and meas.camera_rate else period
    latency = meas.latency if meas is not None else 0.0
    return latency + 3.0 * max(frame, period)


def _check_value(key: str, kind, value, n: int, period: float, scenario=None):
    """One ``[live]`` value checked (defaults resolved); :class:`InputError` naming the key otherwise."""
    where = f"live.{key}"
    if kind == "names":
        if value is None:
            value = [f"robot{k + 1}" for k in range(n)]
        if (
            not isinstance(value, list)
            or len(value) != n
            or not all(isinstance(v, str) and _NAME.match(v) for v in value)
        ):
            raise InputError(
                f"{where} must list {n} robot names (letters, digits, '_', one per [[robots]] "
                f"table, leader last); got {value!r}"
            )
        if len(set(value)) != n:
            raise InputError(f"{where} must not repeat a name; got {value!r}")
        value = tuple(value)
    elif kind in ("robot_topic", "topic"):
        value = _check_topic(where, value, kind == "robot_topic", n)
    elif isinstance(kind, tuple):
        if value not in kind:
            from ..validate import did_you_mean

            raise InputError(
                f"{where} must be one of {', '.join(map(repr, kind))}; got {value!r}" + did_you_mean(value, kind)
            )
    elif kind == "name":
        if not isinstance(value, str) or not value or not re.fullmatch(r"[A-Za-z0-9_/]+", value):
            raise InputError(f"{where} must be a frame name such as 'world'; got {value!r}")
    elif kind in ("seconds", "rate"):
        if value == "3 T":
            value = 3.0 * period
        elif value == "T / 4":
            value = 0.25 * period
        elif value == "latency + 3 max(frame, T)":
            value = default_pose_timeout(scenario, period)
        if (
            isinstance(value, bool)
            or not isinstance(value, (int, float))
            or not math.isfinite(value)
            or value < 0
            or (kind == "rate" and value <= 0)
        ):
            unit = "Hz, > 0" if kind == "rate" else "seconds, >= 0"
            raise InputError(f"{where} must be a number ({unit}); got {value!r}")
        value = float(value)
    elif kind == "priority":
        if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 99:
            raise InputError(
                f"{where} must be a whole number 0..99 (0: normal scheduling; 1..99: SCHED_FIFO "
                f"priority of the controller and emulator processes); got {value!r}"
            )
    elif kind == "deceleration":
        if value == "robot.max_u, else 1.0":
            limits = scenario.testbed.limits if scenario is not None and scenario.testbed is not None else None
            value = limits.max_u if limits is not None and limits.max_u is not None else 1.0
        if isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value) or value <= 0:
            raise InputError(f"{where} must be a deceleration > 0 in m/s^2 (inf: stop in one step); got {value!r}")
        value = float(value)
    elif kind == "depth":
        if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= 1000:
            raise InputError(
                f"{where} must be a whole number 1..1000 (KEEP_LAST depth; 1 with best_effort: "
                f"only the newest set-point, for lossy Wi-Fi); got {value!r}"
            )
    elif kind == "domain":
        value = None if value is None else _domain(where, value)
    elif kind == "config":
        if not isinstance(value, str) or not value:
            raise InputError(
                f"{where} must be 'ros', 'loopback', 'environment' or the path of a Cyclone DDS XML file; got {value!r}"
            )
        if value not in DDS_CONFIGS and not Path(value).is_file():
            raise InputError(
                f"{where}: no Cyclone DDS XML file {value!r}; give 'ros' (as a ROS 2 node with "
                "rmw_cyclonedds), 'loopback' (this machine only), 'environment' (CYCLONEDDS_URI or "
                "Cyclone's defaults) or a file path"
            )
    return value


def live_settings(scenario, *, overrides: dict | None = None) -> LiveSettings:
    """Validate the scenario's ``[live]`` table (plus ``overrides``) into :class:`LiveSettings`.

    Raises :class:`InputError` with one line naming the key, the value and the fix.
    """
    raw = dict(scenario.to_dict().get("live") or {})
    raw.update(overrides or {})
    n = scenario.controller.n
    period = float(scenario.simulation.control_period)
    out: dict[str, object] = {}
    for key in raw:
        if key not in LIVE_KEYS:
            raise _unknown(key)
    for key, (kind, default) in LIVE_KEYS.items():
        out[key] = _check_value(key, kind, raw.get(key, default), n, period, scenario)
    for key in ("pose_timeout", "signal_timeout"):
        if out[key] < period:
            raise InputError(
                f"live.{key} must be at least one control period ({period} s), or every tick "
                f"would hold; got {out[key]!r}"
            )
    if out["pose_wait"] >= period:
        raise InputError(
            f"live.pose_wait must be shorter than the control period ({period} s); got {out['pose_wait']!r}"
        )
    if out["physics_rate"] < 250.0:
        raise InputError(
            f"live.physics_rate must be >= 250 Hz (the emulator's robot physics); got {out['physics_rate']!r}"
        )
    seen: dict[str, str] = {}
    for key in (
        "pose_topic",
        "command_topic",
        "velocity_topic",
        "acceleration_topic",
        "truth_topic",
        "estop_topic",
        "start_topic",
    ):
        for i, name in enumerate(out["robot_names"]):
            topic = out[key].format(robot=name, number=i + 1, index=i)
            if seen.get(topic, key) != key:
                raise InputError(f"live.{key} and live.{seen[topic]} give the same topic {topic!r}; make them differ")
            seen[topic] = key
    return LiveSettings(**out, control_period=period)


@dataclass(frozen=True, kw_only=True)
class EstopSettings:
    """What ``unimarch live estop`` needs of ``[live]``: the topic, the domain and the DDS configuration."""

    estop_topic: str
    domain_id: int | None
    dds_config: str

    def resolved_domain_id(self) -> int:
        """``live.domain_id`` if set, else ``ROS_DOMAIN_ID``, else 0."""
        return domain_id_from_env() if self.domain_id is None else self.domain_id


_ESTOP_KEYS = ("estop_topic", "domain_id", "dds_config")


def estop_settings(live: dict | None, *, overrides: dict | None = None) -> EstopSettings:
    """The e-stop's three keys of a raw ``[live]`` table (plus ``overrides``), checked as
    :func:`live_settings` checks them; the rest of the scenario is not read, so an e-stop neither waits for
    nor depends on it.

    Parameters
    ----------
    live : dict or None
        The scenario's ``[live]`` table as read from TOML.
    overrides : dict, optional
        ``{key: value}`` of ``live.*`` given on the command line.

    Returns
    -------
    EstopSettings
    """
    raw = dict(live or {})
    raw.update(overrides or {})
    for key in raw:
        if key not in LIVE_KEYS:
            raise _unknown(key)
    return EstopSettings(
        **{key: _check_value(key, LIVE_KEYS[key][0], raw.get(key, LIVE_KEYS[key][1]), 1, 1.0) for key in _ESTOP_KEYS}
    )
