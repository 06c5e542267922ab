"""The live loop's CDR bytes against two independent ROS 2 serializers (rosbags and cyclonedds-python).

No sockets are opened here: serialization only.
"""

import math

import numpy as np
import pytest

pytest.importorskip("rosbags.typesys")
pytest.importorskip("cyclonedds.idl")

from rosbags.typesys import Stores, get_types_from_msg, get_typestore  # noqa: E402

from unimarch.live import cdr  # noqa: E402
from unimarch.live.idl import IDL_TYPES  # noqa: E402

TS = get_typestore(Stores.ROS2_JAZZY)
TS.register(get_types_from_msg(cdr.TURTLE_POSE_MSG, cdr.TURTLE_POSE))
T = TS.types
# frame ids of every length mod 8 (they move the float64 block's alignment padding), UTF-8 included
FRAMES = ["", "a", "ab", "abc", "abcd", "world", "robø_1", "robot1/base_link", "x" * 9]


def _header(stamp_ns, frame):
    sec, nsec = cdr.split_stamp(stamp_ns)
    return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id=frame)


def _vec(v):
    return T["geometry_msgs/msg/Vector3"](x=v[0], y=v[1], z=v[2])


def _pose(v):
    return T["geometry_msgs/msg/Pose"](
        position=T["geometry_msgs/msg/Point"](x=v[0], y=v[1], z=v[2]),
        orientation=T["geometry_msgs/msg/Quaternion"](x=v[3], y=v[4], z=v[5], w=v[6]),
    )


def _twist(v):
    return T["geometry_msgs/msg/Twist"](linear=_vec(v[:3]), angular=_vec(v[3:6]))


def rosbags_message(name, stamp_ns, strings, values):
    """The rosbags message object with the same content as ``Codec(name, strings).encode(stamp_ns, values)``."""
    v = list(values)
    if name == "geometry_msgs/msg/Twist":
        return _twist(v)
    if name == "geometry_msgs/msg/TwistStamped":
        return T[name](header=_header(stamp_ns, strings[0]), twist=_twist(v))
    if name == "geometry_msgs/msg/AccelStamped":
        return T[name](
            header=_header(stamp_ns, strings[0]),
            accel=T["geometry_msgs/msg/Accel"](linear=_vec(v[:3]), angular=_vec(v[3:6])),
        )
    if name == "geometry_msgs/msg/PoseStamped":
        return T[name](header=_header(stamp_ns, strings[0]), pose=_pose(v))
    if name == "nav_msgs/msg/Odometry":
        return T[name](
            header=_header(stamp_ns, strings[0]),
            child_frame_id=strings[1],
            pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=_pose(v[:7]), covariance=np.array(v[7:43])),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=_twist(v[43:49]), covariance=np.array(v[49:85])),
        )
    raise AssertionError(name)


def idl_message(name, stamp_ns, strings, values):
    """The same content as a cyclonedds-python IdlStruct (its own serializer, pure Python)."""
    I = IDL_TYPES  # noqa: E741
    v = [float(x) for x in values]

    def header():
        sec, nsec = cdr.split_stamp(stamp_ns)
        return I["std_msgs/msg/Header"](
            stamp=I["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id=strings[0]
        )

    def vec(a):
        return I["geometry_msgs/msg/Vector3"](*a)

    def twist(a):
        return I["geometry_msgs/msg/Twist"](linear=vec(a[:3]), angular=vec(a[3:6]))

    def pose(a):
        return I["geometry_msgs/msg/Pose"](
            position=I["geometry_msgs/msg/Point"](*a[:3]), orientation=I["geometry_msgs/msg/Quaternion"](*a[3:7])
        )

    if name == "geometry_msgs/msg/Twist":
        return twist(v)
    if name == "geometry_msgs/msg/TwistStamped":
        return I[name](header=header(), twist=twist(v))
    if name == "geometry_msgs/msg/AccelStamped":
        return I[name](header=header(), accel=I["geometry_msgs/msg/Accel"](linear=vec(v[:3]), angular=vec(v[3:6])))
    if name == "geometry_msgs/msg/PoseStamped":
        return I[name](header=header(), pose=pose(v))
    if name == "nav_msgs/msg/Odometry":
        return I[name](
            header=header(),
            child_frame_id=strings[1],
            pose=I["geometry_msgs/msg/PoseWithCovariance"](pose=pose(v[:7]), covariance=v[7:43]),
            twist=I["geometry_msgs/msg/TwistWithCovariance"](twist=twist(v[43:49]), covariance=v[49:85]),
        )
    raise AssertionError(name)


LAYOUT_TYPES = [name for name, m in cdr.MESSAGES.items() if m.layout is not None]


def _cases(rng, name):
    lay = cdr.MESSAGES[name].layout
    for frame in FRAMES:
        strings = ((frame,) if lay.stamped else ()) + tuple(frame[::-1] + "_child" for _ in range(lay.strings))
        stamp = int(rng.integers(0, 2**31 - 1)) * 1_000_000_000 + int(rng.integers(0, 1_000_000_000))
        values = rng.normal(size=lay.doubles) * 10.0 ** rng.integers(-6, 6, size=lay.doubles)
        yield (stamp if lay.stamped else None), strings, values


@pytest.mark.parametrize("name", LAYOUT_TYPES)
def test_bytes_equal_rosbags_and_cyclonedds_serializers(name, rng):
    for stamp, strings, values in _cases(rng, name):
        ours = cdr.Codec(name, strings).encode(stamp, values)
        theirs = bytes(TS.serialize_cdr(rosbags_message(name, stamp or 0, strings, values), name))
        assert ours == theirs, (name, strings)
        assert ours == idl_message(name, stamp or 0, strings, values).serialize(use_version_2=False)
        assert ours[:4] == cdr.ENCAPSULATION_LE


@pytest.mark.parametrize("name", LAYOUT_TYPES)
def test_decode_reads_rosbags_bytes_of_either_endianness_and_padded_payloads(name, rng):
    for stamp, strings, values in _cases(rng, name):
        msg = rosbags_message(name, stamp or 0, strings, values)
        for little in (True, False):
            raw = bytes(TS.serialize_cdr(msg, name, little_endian=little))
            raw += b"\0" * (-len(raw) % 4)  # what a DataWriter puts on the wire
            got_stamp, got_strings, got_values = cdr.decode(name, raw)
            assert got_stamp == stamp and got_strings == strings
            np.testing.assert_array_equal(got_values, values)


def test_bool_and_time_equal_rosbags():
    for value in (False, True):
        theirs = bytes(TS.serialize_cdr(T["std_msgs/msg/Bool"](data=value), "std_msgs/msg/Bool"))
        assert cdr.encode_bool(value) == theirs
        assert cdr.decode_bool(theirs + b"\0\0\0") is value
    stamp = 1_765_000_000_123_456_789
    theirs = bytes(
        TS.serialize_cdr(
            T["builtin_interfaces/msg/Time"](sec=1_765_000_000, nanosec=123_456_789), "builtin_interfaces/msg/Time"
        )
    )
    assert cdr.encode_time(stamp) == theirs
    assert cdr.decode_time(theirs) == stamp


@pytest.mark.parametrize("name", sorted(cdr.MESSAGES))
def test_type_hashes_and_dds_names_match_rosbags_and_the_idl_types(name):
    assert cdr.MESSAGES[name].rihs01 == TS.hash_rihs01(name)
    assert IDL_TYPES[name].__idl_typename__ == cdr.dds_type_name(name)


def test_dds_names_follow_rosidl_and_rmw_conventions():
    assert cdr.dds_type_name("geometry_msgs/msg/TwistStamped") == "geometry_msgs::msg::dds_::TwistStamped_"
    assert cdr.dds_topic_name("/robot1/cmd_vel") == "rt/robot1/cmd_vel"


def test_codec_refuses_wrong_strings_and_out_of_range_stamps():
    from unimarch.errors import InputError

    with pytest.raises(InputError, match="needs 2 string"):
        cdr.Codec("nav_msgs/msg/Odometry", ("world",))
    with pytest.raises(InputError, match="int32 seconds"):
        cdr.Codec("geometry_msgs/msg/TwistStamped", ("w",)).encode(2**31 * 1_000_000_000, [0.0] * 6)
    with pytest.raises(ValueError, match="classic-CDR"):
        cdr.decode("geometry_msgs/msg/TwistStamped", b"\x00\x07\x00\x00" + b"\0" * 80)


def test_turtlesim_pose_equals_rosbags_and_reads_back(rng):
    for _ in range(20):
        x, y, v, w = rng.normal(size=4)
        theta = rng.uniform(-3, 3)
        ours = cdr.encode_turtle_pose(x, y, theta, v, w)
        msg = T[cdr.TURTLE_POSE](
            x=np.float32(x),
            y=np.float32(y),
            theta=np.float32(theta),
            linear_velocity=np.float32(v),
            angular_velocity=np.float32(w),
        )
        assert ours == bytes(TS.serialize_cdr(msg, cdr.TURTLE_POSE))
        assert ours == IDL_TYPES[cdr.TURTLE_POSE](x, y, theta, v, w).serialize(use_version_2=False)
        stamp, *pose = cdr.read_pose(cdr.TURTLE_POSE, ours)
        assert stamp is None
        np.testing.assert_allclose(pose, [x, y, theta], rtol=1e-6, atol=1e-6)  # float32 on the wire


def test_yaw_round_trips_through_the_quaternion(rng):
    for theta in rng.uniform(-math.pi, math.pi, size=50):
        assert math.isclose(cdr.yaw_from_quaternion(*cdr.quaternion_from_yaw(theta)), theta, abs_tol=1e-12)
