"""Smaller live fixes: canonical quaternions, the pose frame read from the wire, the e-stop's light path
(its settings without the scenario, no numpy), the new [live] keys' checks."""

import json
import math
import os
import subprocess
import sys

import pytest
from hypothesis import given
from hypothesis import strategies as st

from unimarch.config.presets import load_preset
from unimarch.errors import InputError
from unimarch.live.cdr import Codec, pose_frame_id, quaternion_from_yaw, yaw_from_quaternion
from unimarch.live.settings import estop_settings, live_settings


@given(st.floats(-1e4, 1e4))
def test_quaternions_are_canonical_for_any_continuous_heading(theta):
    x, y, z, w = quaternion_from_yaw(theta)
    assert w >= 0 and x == y == 0.0
    assert math.isclose(z * z + w * w, 1.0, rel_tol=1e-12)
    # the same rotation: the heading back, on the circle
    assert abs(math.remainder(yaw_from_quaternion(x, y, z, w) - theta, 2 * math.pi)) < 1e-9 * max(1, abs(theta))


def test_the_pose_frame_id_is_read_from_a_posestamped_and_an_odometry():
    pose = Codec("geometry_msgs/msg/PoseStamped", ("odom",)).encode(1, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0))
    assert pose_frame_id("geometry_msgs/msg/PoseStamped", pose) == "odom"
    odom = Codec("nav_msgs/msg/Odometry", ("map", "tb1/base_link")).encode(1, [0.0] * 85)
    assert pose_frame_id("nav_msgs/msg/Odometry", odom) == "map"


def test_estop_settings_read_only_their_keys_and_check_them_like_live_settings():
    s = estop_settings({"estop_topic": "/lab/estop", "domain_id": 7})
    assert (s.estop_topic, s.resolved_domain_id(), s.dds_config) == ("/lab/estop", 7, "ros")
    full = live_settings(load_preset("paper-4.3"))
    assert estop_settings(None).estop_topic == full.estop_topic and estop_settings(None).dds_config == full.dds_config
    with pytest.raises(InputError, match="live.estop_topic"):
        estop_settings({"estop_topic": "estop"})
    with pytest.raises(InputError, match="did you mean 'estop_topic'"):
        estop_settings({"estop_topik": "/e"})


@pytest.mark.parametrize(
    "key, value, message",
    [
        ("hold_deceleration", 0, "live.hold_deceleration must be a deceleration > 0"),
        ("command_depth", 0, "live.command_depth must be a whole number 1..1000"),
        ("command_stamp", "robot", "live.command_stamp must be one of 'controller', 'zero'"),
        ("dds_config", "lan", "live.dds_config: no Cyclone DDS XML file 'lan'"),
    ],
)
def test_new_keys_refuse_bad_values_in_one_line(key, value, message):
    with pytest.raises(InputError, match=message.replace(".", r"\.")):
        live_settings(load_preset("paper-4.3"), overrides={key: value})


def test_a_cold_estop_resolves_its_settings_without_numpy_or_the_scenario():
    """What a cold `unimarch live estop` imports before it opens DDS: the CLI, tomllib, the settings;
    numpy (and with it the scenario, scipy, numba) is never imported."""
    code = (
        "import sys, json; from unimarch.cli.live import _estop_settings; "
        "s = _estop_settings(None, 'paper-4.3', ('live.estop_topic=/stop_now',), None, None); "
        "print(json.dumps([s.estop_topic, 'numpy' in sys.modules, 'unimarch.config.scenario' in sys.modules]))"
    )
    done = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=60,
        env={**os.environ, "ROS_DOMAIN_ID": ""},
    )
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout) == ["/stop_now", False, False]


def test_a_bad_estop_topic_exits_2_in_one_line_before_any_network():
    done = subprocess.run(
        [sys.executable, "-m", "unimarch", "live", "estop", "--set", "live.estop_topic=e stop"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 2 and "live.estop_topic" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1 and "Traceback" not in done.stderr
