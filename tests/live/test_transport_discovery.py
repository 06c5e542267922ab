"""Default ROS 2 nodes discover unimarch: ``dds_config = "ros"`` configures Cyclone as rmw_cyclonedds does
(ROS_AUTOMATIC_DISCOVERY_RANGE, ROS_STATIC_PEERS, ROS_LOCALHOST_ONLY, CYCLONEDDS_URI), and a topic that
matches nobody is reported with its name, the domain and the configuration. Command stamps
(``live.command_stamp``) are checked on the wire.

The DDS checks use an independent subscriber (cyclonedds-python with its own ``TwistStamped`` definition and
Cyclone's default configuration, as a default-configured ROS 2 node has) inside a private network namespace.
"""

import json
import os
import sys
import time

import pytest

from unimarch.live.transport import ros_discovery

# ------------------------------------------------------------------------------ rmw_cyclonedds' configuration
# Expected fragments from rmw_cyclonedds_cpp (Jazzy) rmw_node.cpp, check_create_domain: SUBNET keeps
# multicast and adds static peers; LOCALHOST disables multicast and adds localhost; OFF disables multicast
# and tags the domain with the pid; SYSTEM_DEFAULT adds nothing; CYCLONEDDS_URI is appended after a comma.


def test_subnet_without_peers_leaves_cyclone_as_it_is():
    config, text = ros_discovery({})
    assert config == "" and "SUBNET" in text and "CYCLONEDDS_URI unset" in text
    assert ros_discovery({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SYSTEM_DEFAULT", "ROS_STATIC_PEERS": "10.0.0.2"})[0] == ""


def test_subnet_static_peers_are_added_and_multicast_kept():
    config, _ = ros_discovery({"ROS_STATIC_PEERS": "10.0.0.2; robot.local"})
    assert "AllowMulticast" not in config
    assert '<Peers><Peer address="10.0.0.2"/><Peer address="robot.local"/></Peers>' in config


def test_localhost_turns_multicast_off_and_adds_localhost_as_a_peer():
    config, _ = ros_discovery({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_STATIC_PEERS": "10.0.0.2"})
    assert "<AllowMulticast>false</AllowMulticast>" in config
    assert '<Peers><Peer address="localhost"/><Peer address="10.0.0.2"/></Peers>' in config
    assert "<MaxAutoParticipantIndex>32</MaxAutoParticipantIndex>" in config


def test_localhost_only_wins_and_ignores_static_peers_as_jazzy_does():
    config, text = ros_discovery(
        {"ROS_LOCALHOST_ONLY": "1", "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "ROS_STATIC_PEERS": "10.0.0.2"}
    )
    assert '<Peers><Peer address="localhost"/></Peers>' in config and "10.0.0.2" not in config
    assert "ROS_LOCALHOST_ONLY=1" in text


def test_off_discovers_nothing_and_an_unknown_range_is_localhost():
    config, _ = ros_discovery({"ROS_AUTOMATIC_DISCOVERY_RANGE": "OFF"})
    assert f"<Tag>ros_discovery_off_{os.getpid()}</Tag>" in config and "<Peers>" not in config
    config, text = ros_discovery({"ROS_AUTOMATIC_DISCOVERY_RANGE": "sideways"})
    assert '<Peer address="localhost"/>' in config and "'sideways'" in text


def test_cyclonedds_uri_is_appended_after_the_fragment():
    config, text = ros_discovery({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "CYCLONEDDS_URI": "file:///x.xml"})
    assert config.endswith("</CycloneDDS>,file:///x.xml") and "CYCLONEDDS_URI=file:///x.xml" in text
    assert ros_discovery({"CYCLONEDDS_URI": "file:///x.xml"})[0] == "file:///x.xml"


# ------------------------------------------------------------------------------------------ on the wire
def run_inside(name: str, *args, env=None, timeout: float = 120.0) -> dict:
    pytest.importorskip("cyclonedds.domain")
    from unimarch.live.netns import private_network_available, run_in_private_network

    ok, why = private_network_available()
    if not ok:
        pytest.skip(f"needs a private network namespace: {why}")
    env = {
        **os.environ,
        "CYCLONEDDS_URI": "",
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "",
        "ROS_LOCALHOST_ONLY": "",
        "ROS_STATIC_PEERS": "",
        **(env or {}),
    }
    done = run_in_private_network(
        [sys.executable, __file__, name, *args], capture_output=True, text=True, timeout=timeout, env=env
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def independent_subscriber(topic: str, seconds: str):
    """A default-configured subscriber with its own TwistStamped definition (reliable, volatile, depth 500:
    nothing is overwritten however late it takes),
    in its own process; prints ``ready``, then, when stdin closes (at most ``seconds``), the stamps of what
    it received."""
    from dataclasses import dataclass, field

    from cyclonedds.core import Policy, Qos
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.idl import IdlStruct
    from cyclonedds.idl.types import float64, int32, uint32
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic

    @dataclass
    class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
        sec: int32 = 0
        nanosec: uint32 = 0

    @dataclass
    class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
        stamp: Time = field(default_factory=Time)
        frame_id: str = ""

    @dataclass
    class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
        x: float64 = 0.0
        y: float64 = 0.0
        z: float64 = 0.0

    @dataclass
    class Twist(IdlStruct, typename="geometry_msgs::msg::dds_::Twist_"):
        linear: Vector3 = field(default_factory=Vector3)
        angular: Vector3 = field(default_factory=Vector3)

    @dataclass
    class TwistStamped(IdlStruct, typename="geometry_msgs::msg::dds_::TwistStamped_"):
        header: Header = field(default_factory=Header)
        twist: Twist = field(default_factory=Twist)

    participant = DomainParticipant(0)
    qos = Qos(
        Policy.Reliability.Reliable(max_blocking_time=0),
        Policy.Durability.Volatile,
        Policy.History.KeepLast(500),
        Policy.DataRepresentation(use_cdrv0_representation=True),
    )
    reader = DataReader(participant, Topic(participant, "rt" + topic, TwistStamped), qos=qos)
    print("ready", flush=True)
    import threading

    got, done = [], threading.Event()
    threading.Thread(target=lambda: (sys.stdin.read(), done.set()), daemon=True).start()
    end = time.monotonic() + float(seconds)
    while time.monotonic() < end and not done.is_set():
        got.extend(reader.take(N=64))
        time.sleep(0.01)
    got.extend(reader.take(N=64))
    print(json.dumps([s.header.stamp.sec * 1_000_000_000 + s.header.stamp.nanosec for s in got]), flush=True)


def inside_commands_reach_a_default_node(dds_config: str, command_stamp: str = "controller"):
    """A controller with ``dds_config`` sends zero commands for 2 s; how many does a default node get, with
    which stamps; what does the controller report about its unmatched pose topics."""
    import subprocess

    from unimarch.config.presets import load_preset
    from unimarch.live.controller import Controller, ControlPlan
    from unimarch.live.settings import live_settings
    from unimarch.live.transport import MatchCheck, Participant

    sub = subprocess.Popen(
        [sys.executable, __file__, "independent_subscriber", "/robot1/cmd_vel", "20"],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    assert sub.stdout.readline().strip() == "ready"
    sc = load_preset("paper-4.3")
    settings = live_settings(sc, overrides={"dds_config": dds_config, "command_stamp": command_stamp})
    ctl = Controller(
        sc, settings, ControlPlan(hosted=(0, 1, 2), start_ns=time.time_ns(), t_final=1.0), Participant(0, dds_config)
    )
    ctl.matches = MatchCheck(ctl.matches.endpoints, ctl.matches.domain_id, ctl.matches.dds_config, after=1.5)
    sent, messages = [], []
    end = time.monotonic() + 5.0  # discovery first (a robot's driver runs long before a run)
    while time.monotonic() < end and ctl.cmd_writers[0].matched() == 0:
        time.sleep(0.01)
        messages.extend(ctl.matches.poll())
    end = time.monotonic() + 2.0
    while time.monotonic() < end:
        before = time.time_ns()
        ctl.send_zero()
        sent.append((before, time.time_ns()))
        time.sleep(0.02)
        messages.extend(ctl.matches.poll())
    time.sleep(0.2)
    sub.stdin.close()  # tells the subscriber to report
    stamps = json.loads(sub.stdout.readline())
    sub.wait(15)
    got = stamps
    in_window = sum(any(a <= st <= b for a, b in sent) for st in stamps)
    print(
        json.dumps(
            {
                "received": len(got),
                "sent": len(sent),
                "stamps_zero": sum(st == 0 for st in stamps),
                "stamps_at_send": in_window,
                "messages": messages,
            }
        )
    )


@pytest.mark.slow
@pytest.mark.parametrize("config, reaches", [("ros", True), ("loopback", False)])
def test_the_default_configuration_reaches_a_default_configured_ros_node(config, reaches):
    """With the default ``ros`` (as rmw_cyclonedds with an unset environment) a default node gets the
    commands; the loopback file (the former default, now for --private-network) does not reach it."""
    out = run_inside("inside_commands_reach_a_default_node", config)
    if reaches:
        # every command once matched (a few may precede the subscriber's side of discovery); how many the
        # 2 s loop sends depends on the machine's load
        assert out["sent"] > 20 and out["received"] >= out["sent"] - 10
    else:
        assert out["received"] == 0
    # no pose publisher at all, no subscriber on robot2's and robot3's commands (and on robot1's when it is
    # not reached): said once each, naming topic, domain and configuration
    unmatched = {m.split(" after ")[0] for m in out["messages"]}
    expected = {f"no publisher on the pose topic /robot{k}/pose" for k in (1, 2, 3)}
    expected |= {f"no subscriber on the command topic /robot{k}/cmd_vel" for k in ((2, 3) if reaches else (1, 2, 3))}
    assert unmatched == expected and len(out["messages"]) == len(expected)
    for message in out["messages"]:
        assert "domain 0" in message and f"DDS configuration '{config}'" in message
        assert ("ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET" in message) == reaches


@pytest.mark.slow
def test_discovery_off_reaches_nobody_as_in_ros():
    out = run_inside("inside_commands_reach_a_default_node", "ros", env={"ROS_AUTOMATIC_DISCOVERY_RANGE": "OFF"})
    assert out["received"] == 0
    assert "ROS_AUTOMATIC_DISCOVERY_RANGE=OFF" in out["messages"][0]
    assert any("no subscriber on the command topic /robot1/cmd_vel" in m for m in out["messages"])


@pytest.mark.slow
@pytest.mark.parametrize("stamp", ["controller", "zero"])
def test_command_stamps_on_the_wire(stamp):
    """``controller``: header.stamp is the controller's clock when it sent the command (diff_drive_controller
    then measures the age across machines: synchronise the clocks); ``zero``: stamp 0, so a driver that
    replaces a zero stamp by its own receive time measures the age on its own clock."""
    out = run_inside("inside_commands_reach_a_default_node", "ros", stamp)
    assert out["received"] > 20
    if stamp == "zero":
        assert out["stamps_zero"] == out["received"]
    else:
        assert out["stamps_at_send"] == out["received"] and out["stamps_zero"] == 0


if __name__ == "__main__":
    globals()[sys.argv[1]](*sys.argv[2:])
