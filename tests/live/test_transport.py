"""DDS transport with ROS 2's conventions, checked on a real DDS stack inside a private network namespace.

Each test re-executes this file inside ``unshare --net`` (only ``lo``, brought up) and reads the JSON the
inside part prints; a machine where no namespace can be created skips the tests with the reason.
"""

import json
import os
import sys
import time

import pytest

pytest.importorskip("cyclonedds.domain")

from unimarch.live.netns import private_network_available, run_in_private_network  # noqa: E402

TWIST = "geometry_msgs/msg/TwistStamped"


def run_inside(name: str, timeout: float = 60.0) -> dict:
    ok, why = private_network_available()
    if not ok:
        pytest.skip(f"needs a private network namespace: {why}")
    done = run_in_private_network([sys.executable, __file__, name], capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def _wait(cond, seconds=5.0):
    end = time.monotonic() + seconds
    while not cond():
        if time.monotonic() > end:
            return False
        time.sleep(0.01)
    return True


# ------------------------------------------------------------------------------------------ inside the netns
def inside_isolated():
    import socket

    from unimarch.live.transport import in_private_network

    print(json.dumps({"interfaces": [n for _, n in socket.if_nameindex()], "private": in_private_network()}))


def inside_round_trip():
    """Our raw bytes read by cyclonedds' own typed reader, its typed writer read by our raw reader."""
    from cyclonedds.builtin import BuiltinDataReader, BuiltinTopicDcpsPublication
    from cyclonedds.core import Policy
    from cyclonedds.pub import DataWriter
    from cyclonedds.sub import DataReader

    from unimarch.live.cdr import Codec, decode
    from unimarch.live.idl import IDL_TYPES
    from unimarch.live.transport import Participant, RawReader, RawWriter, Waiter

    a, b = Participant(0), Participant(0)
    codec = Codec(TWIST, ("robot1",))
    ours = RawWriter(a, "/robot1/cmd_vel", TWIST)
    typed_reader = DataReader(b.participant, b.topic("/robot1/cmd_vel", TWIST))
    raw_reader = RawReader(b, "/robot2/cmd_vel", TWIST, reliable=True)
    typed_writer = DataWriter(a.participant, a.topic("/robot2/cmd_vel", TWIST))
    assert _wait(lambda: ours.matched() and raw_reader.matched())
    time.sleep(0.2)
    stamp = time.time_ns()
    ours.write(codec.encode(stamp, [0.25, 0.0, 0.0, 0.0, 0.0, -0.5]))
    T = IDL_TYPES
    msg = T[TWIST](
        header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=1, nanosec=2), frame_id="robot2"),
        twist=T["geometry_msgs/msg/Twist"](linear=T["geometry_msgs/msg/Vector3"](0.1, 0.0, 0.0)),
    )
    typed_writer.write(msg)
    waiter = Waiter(b, [raw_reader])
    got_raw = []
    end = time.monotonic() + 5
    while not got_raw and time.monotonic() < end:
        waiter.wait(100_000_000)
        got_raw = raw_reader.take()
    got_typed = []
    assert _wait(lambda: got_typed.extend(typed_reader.take(N=4)) or got_typed)
    pubs = {}
    spy = BuiltinDataReader(b.participant, BuiltinTopicDcpsPublication)
    assert _wait(lambda: pubs.update({s.topic_name: s for s in spy.take(N=50)}) or "rt/robot1/cmd_vel" in pubs)
    pub = pubs["rt/robot1/cmd_vel"]
    t = got_typed[0]
    print(
        json.dumps(
            {
                "typed": [
                    t.header.stamp.sec * 1_000_000_000 + t.header.stamp.nanosec,
                    t.header.frame_id,
                    t.twist.linear.x,
                    t.twist.angular.z,
                ],
                "stamp": stamp,
                "raw": [decode(TWIST, d)[1:] for d in got_raw],
                "type_name": pub.type_name,
                "user_data": pub.qos[Policy.Userdata].data.decode(),
                "xcdr1": pub.qos[Policy.DataRepresentation].use_cdrv0_representation,
                "xcdr2": pub.qos[Policy.DataRepresentation].use_xcdrv2_representation,
            }
        )
    )


def inside_domains():
    """Different domain ids do not talk; equal ones do (ROS_DOMAIN_ID semantics)."""
    from unimarch.live.transport import Participant, RawReader, RawWriter

    w7 = RawWriter(Participant(7), "/x", TWIST)
    r8 = RawReader(Participant(8), "/x", TWIST)
    r7 = RawReader(Participant(7), "/x", TWIST)
    matched7 = _wait(lambda: r7.matched() > 0, 3.0)
    print(json.dumps({"same": matched7, "other": r8.matched(), "writer": w7.matched()}))


def inside_estop_from_any_publisher():
    """An e-stop from a volatile publisher (`ros2 topic pub`'s default QoS) and from a transient-local one
    that published before the controller existed both reach it."""
    from unimarch.config.presets import load_preset
    from unimarch.live.cdr import encode_bool
    from unimarch.live.controller import Controller, ControlPlan
    from unimarch.live.settings import live_settings
    from unimarch.live.transport import Participant, RawWriter

    sc = load_preset("paper-4.3")
    settings = live_settings(sc)
    out = {}
    for kind in ("volatile", "latched"):
        pub = Participant(0)
        writer = RawWriter(
            pub, settings.estop_topic, "std_msgs/msg/Bool", reliable=True, depth=1, transient_local=kind == "latched"
        )
        if kind == "latched":
            writer.write(encode_bool(True))  # before the controller exists
        ctl = Controller(
            sc, settings, ControlPlan(hosted=(0, 1, 2), start_ns=time.time_ns(), t_final=1.0), Participant(0)
        )
        ctl.set_start(time.time_ns())
        if kind == "volatile":
            reader = ctl.estop_readers
            assert _wait(lambda r=reader: r.matched() > 0)
            time.sleep(0.2)
            writer.write(encode_bool(True))
        end = time.monotonic() + 5
        while not ctl.core.estop and time.monotonic() < end:
            ctl.waiter.wait(50_000_000)
            ctl.drain()
        out[kind] = ctl.core.estop
    print(json.dumps(out))


# ------------------------------------------------------------------------------------------ the tests
def test_the_private_namespace_has_only_loopback():
    out = run_inside("inside_isolated")
    assert out == {"interfaces": ["lo"], "private": True}


def test_raw_cdr_interoperates_with_cyclonedds_typed_endpoints_and_announces_ros_names():
    out = run_inside("inside_round_trip")
    assert out["typed"] == [out["stamp"], "robot1", 0.25, -0.5]
    assert out["raw"] == [[["robot2"], [0.1, 0.0, 0.0, 0.0, 0.0, 0.0]]]
    assert out["type_name"] == "geometry_msgs::msg::dds_::TwistStamped_"
    assert out["user_data"] == "typehash=RIHS01_5f0fcd4f81d5d06ad9b4c4c63e3ea51b82d6ae4d0558f1d475229b1121db6f64;"
    assert out["xcdr1"] and not out["xcdr2"]


def test_domain_ids_separate_participants():
    out = run_inside("inside_domains")
    assert out == {"same": True, "other": 0, "writer": 1}


def test_an_estop_reaches_a_controller_from_volatile_and_latched_publishers():
    assert run_inside("inside_estop_from_any_publisher") == {"volatile": True, "latched": True}


def test_a_missing_extra_exits_2_naming_it(tmp_path):
    import subprocess

    code = (
        "import sys; sys.modules['cyclonedds'] = None; sys.modules['cyclonedds.domain'] = None\n"
        "from unimarch.cli.main import main; sys.exit(main(['live', 'control', '--preset', 'paper-4.3']))"
    )
    done = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=60,
        env={**os.environ, "ROS_DOMAIN_ID": ""},
    )
    assert done.returncode == 2
    assert "[live] extra" in done.stderr and "pip install" in done.stderr
    assert "Traceback" not in done.stderr


if __name__ == "__main__":
    globals()[sys.argv[1]]()
