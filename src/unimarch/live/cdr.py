"""The ROS 2 messages of the live loop and their classic-CDR (XCDR1) bytes, without a ROS install.

ROS 2 puts a message on the DDS wire as classic CDR: a 4-byte encapsulation header (``00 01 00 00`` for
little endian, ``00 00 00 00`` for big endian) followed by the fields in the ``.msg`` order, each aligned
to its own size counted from the end of the header; a string is a ``uint32`` length that counts the
terminating NUL, the UTF-8 bytes and the NUL. Every message used here has the shape

    [Header]  [strings ...]  [float64 ...]

(``std_msgs/Header`` is ``int32 sec, uint32 nanosec, string frame_id``), so one :class:`Layout` per type
and :mod:`struct` encode and decode them in a few microseconds; cyclonedds-python's own serializer is
pure Python and several times slower, and rosbags' needs a type store. ``tests/live/test_cdr.py``
holds these bytes equal to both, byte for byte.

Type names and hashes
---------------------
:data:`MESSAGES` maps each ROS type name (``geometry_msgs/msg/TwistStamped``) to its layout, its DDS type
name (``geometry_msgs::msg::dds_::TwistStamped_``, the rosidl convention) and its RIHS01 type hash, which
ROS 2 Iron and later announce in an endpoint's USER_DATA (``typehash=RIHS01_...;``); the hashes are
checked against rosbags' ``Typestore.hash_rihs01``.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field

from ..errors import InputError

__all__ = [
    "Layout",
    "Message",
    "MESSAGES",
    "Codec",
    "decode",
    "ENCAPSULATION_LE",
    "dds_type_name",
    "dds_topic_name",
    "message",
    "split_stamp",
    "join_stamp",
    "yaw_from_quaternion",
    "quaternion_from_yaw",
    "encode_bool",
    "decode_bool",
    "encode_time",
    "decode_time",
    "read_pose",
    "pose_frame_id",
    "read_twist",
    "encode_turtle_pose",
    "TURTLE_POSE",
    "TURTLE_POSE_MSG",
]

#: Classic CDR, little endian, no options: what rmw_cyclonedds and rosbags write.
ENCAPSULATION_LE = b"\x00\x01\x00\x00"
_NS = 1_000_000_000


@dataclass(frozen=True)
class Layout:
    """``[Header] [strings] [float64 x doubles]`` of one message type (after the encapsulation header)."""

    stamped: bool
    strings: int
    doubles: int


@dataclass(frozen=True)
class Message:
    """A ROS 2 message type: its name, layout, RIHS01 hash and field names of its float64 block."""

    name: str
    layout: Layout | None
    rihs01: str
    fields: tuple[str, ...] = field(default=())

    @property
    def dds_name(self) -> str:
        return dds_type_name(self.name)


_POSE = ("position.x", "position.y", "position.z", "orientation.x", "orientation.y", "orientation.z", "orientation.w")
_TWIST = ("linear.x", "linear.y", "linear.z", "angular.x", "angular.y", "angular.z")
_COV = tuple(f"covariance[{i}]" for i in range(36))

#: Every message type the live loop publishes or reads. Hashes: rosidl's RIHS01 (ROS 2 Iron and later).
MESSAGES: dict[str, Message] = {
    m.name: m
    for m in (
        Message(
            "builtin_interfaces/msg/Time",
            None,
            "RIHS01_b106235e25a4c5ed35098aa0a61a3ee9c9b18d197f398b0e4206cea9acf9c197",
            ("sec", "nanosec"),
        ),
        Message(
            "std_msgs/msg/Bool",
            None,
            "RIHS01_feb91e995ff9ebd09c0cb3d2aed18b11077585839fb5db80193b62d74528f6c9",
            ("data",),
        ),
        Message(
            "geometry_msgs/msg/Twist",
            Layout(False, 0, 6),
            "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a",
            _TWIST,
        ),
        Message(
            "geometry_msgs/msg/TwistStamped",
            Layout(True, 0, 6),
            "RIHS01_5f0fcd4f81d5d06ad9b4c4c63e3ea51b82d6ae4d0558f1d475229b1121db6f64",
            _TWIST,
        ),
        Message(
            "geometry_msgs/msg/AccelStamped",
            Layout(True, 0, 6),
            "RIHS01_ef1df9eabae0a708cc049a061ebcddc4e2a5f745730100ba680e086a9698b165",
            _TWIST,
        ),
        Message(
            "geometry_msgs/msg/PoseStamped",
            Layout(True, 0, 7),
            "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8",
            _POSE,
        ),
        Message(
            "nav_msgs/msg/Odometry",
            Layout(True, 1, 85),
            "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0",
            tuple(f"pose.pose.{f}" for f in _POSE)
            + tuple(f"pose.{c}" for c in _COV)
            + tuple(f"twist.twist.{f}" for f in _TWIST)
            + tuple(f"twist.{c}" for c in _COV),
        ),
    )
}

# turtlesim's pose: five float32 and no header (so its time is its arrival); RIHS01 as Jazzy publishes it.
MESSAGES["turtlesim/msg/Pose"] = Message(
    "turtlesim/msg/Pose",
    None,
    "RIHS01_739beba26bcba6920404ba722b7b8321348512f92ea5be235c47251940dd8aa9",
    ("x", "y", "theta", "linear_velocity", "angular_velocity"),
)
#: Its .msg text, for a bag's schema (rosbags' type store does not ship turtlesim).
TURTLE_POSE_MSG = "float32 x\nfloat32 y\nfloat32 theta\n\nfloat32 linear_velocity\nfloat32 angular_velocity\n"
TURTLE_POSE = "turtlesim/msg/Pose"

# Offsets into Odometry's float64 block.
ODOM_POSE, ODOM_TWIST = 0, 43


def message(name: str) -> Message:
    """The :class:`Message` of a ROS type name; raises :class:`InputError` for one the loop does not speak."""
    if name not in MESSAGES:
        raise InputError(
            f"message type {name!r} is not one the live loop speaks; use one of {', '.join(sorted(MESSAGES))}"
        )
    return MESSAGES[name]


def dds_type_name(ros_name: str) -> str:
    """``pkg/msg/Name`` -> ``pkg::msg::dds_::Name_`` (rosidl's DDS type name)."""
    pkg, kind, name = ros_name.split("/")
    return f"{pkg}::{kind}::dds_::{name}_"


def dds_topic_name(ros_topic: str) -> str:
    """ROS topic ``/robot1/cmd_vel`` -> DDS topic ``rt/robot1/cmd_vel`` (rmw's ``rt`` prefix)."""
    return "rt/" + ros_topic.lstrip("/")


def split_stamp(stamp_ns: int) -> tuple[int, int]:
    """Nanoseconds since the epoch -> ``builtin_interfaces/Time`` ``(sec, nanosec)``."""
    sec, nsec = divmod(int(stamp_ns), _NS)
    if not -(2**31) <= sec < 2**31:
        raise InputError(f"time stamp {stamp_ns} ns does not fit builtin_interfaces/Time (int32 seconds)")
    return sec, nsec


def join_stamp(sec: int, nsec: int) -> int:
    return sec * _NS + nsec


def yaw_from_quaternion(qx: float, qy: float, qz: float, qw: float) -> float:
    """Heading about z of a unit quaternion, in (-pi, pi] (the planar robot's theta)."""
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def quaternion_from_yaw(theta: float) -> tuple[float, float, float, float]:
    """``(x, y, z, w)`` of a rotation by ``theta`` about z, canonical (``w >= 0``) for any ``theta``
    (a continuous heading is wrapped into ``[-pi, pi]`` first)."""
    half = 0.5 * math.remainder(theta, 2.0 * math.pi)
    return 0.0, 0.0, math.sin(half), math.cos(half)


class Codec:
    """Encode and decode one message type with fixed strings (``frame_id``, ``child_frame_id``).

    Parameters
    ----------
    name : str
        ROS type name, a key of :data:`MESSAGES` with a :class:`Layout`.
    strings : tuple of str
        ``frame_id`` (stamped types) and then the type's other strings, fixed for this encoder.
    """

    def __init__(self, name: str, strings: tuple[str, ...] = ()) -> None:
        msg = message(name)
        if msg.layout is None:
            raise InputError(f"{name} has no float64 layout; use its own encode/decode functions")
        lay = msg.layout
        want = int(lay.stamped) + lay.strings
        if len(strings) != want:
            raise InputError(f"{name} needs {want} string(s) (frame ids); got {len(strings)}")
        self.message, self.layout = msg, lay
        fmt, args, offset = ["<4s"], [ENCAPSULATION_LE], 0
        if lay.stamped:
            fmt.append("iI")
            offset = 8
        for text in strings:
            data = text.encode("utf-8") + b"\0"
            pad = -offset % 4
            fmt.append(f"{pad}xI{len(data)}s")
            args.extend([len(data), data])
            offset += pad + 4 + len(data)
        pad = -offset % 8
        fmt.append(f"{pad}x{lay.doubles}d")
        self._struct = struct.Struct("".join(fmt))
        self._head = tuple(args[1:])
        self.size = self._struct.size

    def encode(self, stamp_ns: int | None, values) -> bytes:
        """The message's CDR bytes (with the encapsulation header); ``values`` is the float64 block."""
        if self.layout.stamped:
            sec, nsec = split_stamp(stamp_ns)
            return self._struct.pack(ENCAPSULATION_LE, sec, nsec, *self._head, *values)
        return self._struct.pack(ENCAPSULATION_LE, *self._head, *values)

    def decode(self, data: bytes) -> tuple[int | None, tuple[str, ...], tuple[float, ...]]:
        """``(stamp_ns, strings, float64 block)`` of a message of this type from any sender."""
        return decode(self.message.name, data)


_STRUCTS: dict[tuple[str, int], struct.Struct] = {}


def _cached(fmt: str, endian: str) -> struct.Struct:
    key = (fmt, endian == "<")
    s = _STRUCTS.get(key)
    if s is None:
        s = _STRUCTS[key] = struct.Struct(endian + fmt)
    return s


def _endian(data) -> str:
    if len(data) < 4 or data[0] != 0 or data[1] not in (0, 1):
        raise ValueError(f"not a classic-CDR payload (encapsulation {bytes(data[:4]).hex()})")
    return "<" if data[1] == 1 else ">"


def decode(name: str, data) -> tuple[int | None, tuple[str, ...], tuple[float, ...]]:
    """``(stamp_ns or None, strings, float64 block)`` of CDR ``data`` (either endianness) of type ``name``.

    Raises ``ValueError`` (or ``struct.error``) on a payload too short or not CDR.
    """
    lay = MESSAGES[name].layout
    end = _endian(data)
    body = memoryview(data)[4:]
    offset, stamp, strings = 0, None, []
    if lay.stamped:
        sec, nsec = _cached("iI", end).unpack_from(body, 0)
        stamp, offset = join_stamp(sec, nsec), 8
    for _ in range(int(lay.stamped) + lay.strings):
        offset += -offset % 4
        (length,) = _cached("I", end).unpack_from(body, offset)
        raw = bytes(body[offset + 4 : offset + 4 + length])
        if length < 1 or len(raw) != length:
            raise ValueError("string runs past the end of the payload")
        strings.append(raw[:-1].decode("utf-8", errors="replace"))
        offset += 4 + length
    offset += -offset % 8
    values = _cached(f"{lay.doubles}d", end).unpack_from(body, offset)
    return stamp, tuple(strings), values


def encode_bool(value: bool) -> bytes:
    """``std_msgs/Bool`` (5 bytes; a DataWriter pads it to 8, which every reader accepts)."""
    return ENCAPSULATION_LE + (b"\x01" if value else b"\x00")


def decode_bool(data) -> bool:
    _endian(data)
    if len(data) < 5:
        raise ValueError("std_msgs/Bool payload too short")
    return data[4] != 0


def encode_time(stamp_ns: int) -> bytes:
    """``builtin_interfaces/Time`` (used for the shared start time of the path m(t))."""
    return ENCAPSULATION_LE + struct.pack("<iI", *split_stamp(stamp_ns))


def decode_time(data) -> int:
    end = _endian(data)
    return join_stamp(*_cached("iI", end).unpack_from(data, 4))


def encode_turtle_pose(x: float, y: float, theta: float, v: float, w: float) -> bytes:
    """``turtlesim/msg/Pose`` (heading wrapped to (-pi, pi], as turtlesim reports it)."""
    theta = math.atan2(math.sin(theta), math.cos(theta))
    return ENCAPSULATION_LE + struct.pack("<5f", x, y, theta, v, w)


def read_pose(name: str, data) -> tuple[int | None, float, float, float]:
    """``(stamp_ns, x, y, theta)`` of a PoseStamped or an Odometry (its ``pose.pose``), or ``(None, x, y,
    theta)`` of a turtlesim Pose, which has no stamp."""
    if name == TURTLE_POSE:
        if len(data) < 24:
            raise ValueError("turtlesim/msg/Pose payload too short")
        x, y, theta = _cached("3f", _endian(data)).unpack_from(data, 4)
        return None, x, y, theta
    stamp, _, v = decode(name, data)
    return stamp, v[0], v[1], yaw_from_quaternion(v[3], v[4], v[5], v[6])


def pose_frame_id(name: str, data) -> str | None:
    """``header.frame_id`` of a PoseStamped or an Odometry; None for a turtlesim Pose (no header)."""
    if name == TURTLE_POSE:
        return None
    _, strings, _ = decode(name, data)
    return strings[0] if strings else None


def read_twist(name: str, data) -> tuple[int | None, float, float, float]:
    """``(stamp_ns or None, linear.x, linear.y, angular.z)`` of a Twist, TwistStamped or AccelStamped."""
    stamp, _, v = decode(name, data)
    return stamp, v[0], v[1], v[5]
