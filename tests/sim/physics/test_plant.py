"""The MuJoCo plant against closed forms: the unicycle arc, the torque-limited acceleration, contacts, slip."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from unimarch.errors import InputError
from unimarch.model.unicycle import zoh_propagate
from unimarch.sim.physics.robot import PHYSICAL_PRESETS, PhysicalRobot, physical_robot

pytest.importorskip("mujoco")

from unimarch.sim.physics.plant import SLIP_THRESHOLD, PhysicsPlant  # noqa: E402
from unimarch.sim.testbed_loop import Ramp  # noqa: E402

YSR = physical_robot({"preset": "ysr-a-assumed"})
PERIOD = 0.02


def drive(plant: PhysicsPlant, v, w, seconds: float, every_step: bool = False):
    """Hold the set-point ``(v, w)`` (per robot) for ``seconds``; the states at each step if asked."""
    n = plant.n
    ramp = Ramp(
        np.broadcast_to(np.asarray(v, float), (n,)).copy(),
        np.zeros(n),
        np.broadcast_to(np.asarray(w, float), (n,)).copy(),
    )
    steps = int(round(PERIOD / plant.h))
    taus = np.arange(steps) * plant.h if every_step else np.array([0.0])
    out, t = [], []
    for k in range(int(round(seconds / PERIOD))):
        motion = plant.propagate(ramp, PERIOD, taus, np.array([0.0]), np.array([]))
        out.append(motion.traj)
        t.append(k * PERIOD + taus)
    return np.concatenate(t), np.concatenate(out)


# ---------------------------------------------------------------------------------------------- parameters
@pytest.mark.parametrize(
    "change, field",
    [
        ({"body_mass": 0.0}, "robot.body_mass"),
        ({"wheel_mass": -0.1}, "robot.wheel_mass"),
        ({"wheel_friction": -0.2}, "robot.wheel_friction"),
        ({"caster_friction": -1e-3}, "robot.caster_friction"),
        ({"wheel_width": 0.02}, "robot.wheel_width"),  # outer face at 45 mm > 37.5 mm footprint
        ({"wheel_radius": 0.04}, "robot.wheel_radius"),  # a wheel larger than the body
        ({"com_offset": 0.03}, "robot.com_offset"),  # behind the skid at 30 mm: it tips over
        ({"com_offset": -0.001}, "robot.com_offset"),
        ({"max_torque": 0.0}, "robot.max_torque"),
        ({"servo_bandwidth": float("nan")}, "robot.servo_bandwidth"),
        ({"body_inertia": (1e-4, 1e-4, 5e-4)}, "robot.body_inertia"),  # Izz > Ixx + Iyy: no rigid body
        ({"body_inertia": (1e-4, 0.0, 1e-4)}, "robot.body_inertia[2]"),
    ],
)
def test_impossible_parameters_are_refused_in_one_line_naming_the_field(change, field):
    with pytest.raises(InputError) as info:
        dataclasses.replace(YSR, **change)
    message = str(info.value)
    assert field in message and "\n" not in message


def test_the_preset_states_every_value_as_assumed_with_a_reason():
    values, reasons = PHYSICAL_PRESETS["ysr-a-assumed"]
    assert set(values) == set(reasons)
    assert all("(assumed)" in why and len(why) > 30 for why in reasons.values())
    fields = {f.name for f in dataclasses.fields(PhysicalRobot)} - {"body_inertia"}
    assert fields <= set(values), "every physical parameter of the preset is stated"


def test_derived_quantities_follow_their_closed_forms():
    r, m, jw = YSR.wheel_radius, YSR.mass, YSR.axle_inertia
    assert YSR.torque_limited_acceleration == pytest.approx(2 * YSR.max_torque / (r * m + 2 * jw / r))
    kp, ki = YSR.servo_gains
    J = jw + m * r * r / 2
    assert kp == pytest.approx(2 * YSR.servo_bandwidth * J) and ki == pytest.approx(YSR.servo_bandwidth**2 * J)


def test_a_missing_mujoco_names_the_extra(monkeypatch):
    import sys

    from unimarch.extras import MissingExtraError

    monkeypatch.setitem(sys.modules, "mujoco", None)
    with pytest.raises(MissingExtraError, match=r"pip install 'unimarch\[physics\]'"):
        PhysicsPlant(YSR, np.zeros((1, 4)), 500)


# ---------------------------------------------------------------------------------------------- validation
@pytest.mark.parametrize("v, w", [(0.1, 0.0), (0.1, 0.5), (-0.08, -0.8)])
def test_gentle_constant_commands_follow_the_exact_unicycle_arc(v, w):
    x0 = np.array([[0.1, -0.2, v, 0.3]])
    plant = PhysicsPlant(YSR, x0, 500, w0=np.array([w]))
    drive(plant, v, w, 5.0)
    exact = zoh_propagate(x0, np.array([[0.0, w]]), 5.0)[0]
    got = plant.state[0]
    assert np.hypot(*(got[:2] - exact[:2])) < 1e-3
    assert abs(got[3] - exact[3]) < 0.01
    assert plant.record.peak_torque[0] < 0.5 * YSR.max_torque, "the gentle regime: torques far from the limit"


def test_a_step_beyond_the_torque_limit_accelerates_at_the_torque_limited_rate():
    # no skid drag and tyres that hold, so the closed form of PhysicalRobot.torque_limited_acceleration applies
    robot = dataclasses.replace(YSR, caster_friction=0.0, wheel_friction=2.0)
    plant = PhysicsPlant(robot, np.zeros((1, 4)), 1000)
    t, states = drive(plant, 1.0, 0.0, 0.14, every_step=True)  # 40 rad/s at the wheels: far beyond the limit
    a = robot.torque_limited_acceleration
    window = (t >= 0.03) & (t <= 0.12)
    assert np.all(states[window, 0, 2] < 0.9), "still accelerating in the window"
    slope = np.polyfit(t[window], states[window, 0, 2], 1)[0]
    assert slope == pytest.approx(a, rel=0.05)
    assert plant.record.time_at_limit[0] >= 0.12
    assert plant.record.peak_torque[0] == pytest.approx(robot.max_torque)


def test_slippery_floor_makes_the_wheels_slip():
    grip = PhysicsPlant(YSR, np.zeros((1, 4)), 500)
    ice = PhysicsPlant(dataclasses.replace(YSR, wheel_friction=0.05), np.zeros((1, 4)), 500)
    for plant in (grip, ice):
        drive(plant, 1.0, 0.0, 0.3)
    assert ice.record.time_slipping[0] > 0.1
    assert ice.record.peak_slip[0] > 10 * SLIP_THRESHOLD
    assert grip.record.time_slipping[0] < ice.record.time_slipping[0] / 5
    # on ice the robot gets the friction-limited acceleration mu g at most: it lags behind
    assert ice.state[0, 0] < 0.5 * grip.state[0, 0]


def test_two_robots_driven_head_on_touch_when_their_footprints_meet():
    from unimarch.sim.proximity import closest_pairs

    gap = 0.2
    x0 = np.array([[0.0, 0.0, 0.1, 0.0], [gap, 0.0, 0.1, np.pi]])
    plant = PhysicsPlant(YSR, x0, 500)
    t, states = drive(plant, 0.1, 0.0, 0.8, every_step=True)
    distance, _ = closest_pairs(states[..., :2])
    touching = distance < 2 * YSR.radius
    assert touching.any()
    geometric = t[np.argmax(touching)]
    assert (0, 1) in plant.record.first_contact
    assert abs(plant.record.first_contact[(0, 1)] - geometric) <= 2 * plant.h
    # closing at 0.2 m/s from 0.2 m apart, the 75 mm footprints meet at (0.2 - 0.075) / 0.2 s
    assert geometric == pytest.approx((gap - 2 * YSR.radius) / 0.2, abs=0.02)
    assert plant.record.time_in_contact[0] > 0.1


@settings(max_examples=6, deadline=None)
@given(v=st.floats(-0.15, 0.15), w=st.floats(-1.0, 1.0), theta=st.floats(-3.0, 3.0))
def test_gentle_commands_follow_the_arc_for_any_speed_and_turn(v, w, theta):
    x0 = np.array([[0.0, 0.0, v, theta]])
    plant = PhysicsPlant(YSR, x0, 500, w0=np.array([w]))
    drive(plant, v, w, 2.0)
    exact = zoh_propagate(x0, np.array([[0.0, w]]), 2.0)[0]
    assert np.hypot(*(plant.state[0, :2] - exact[:2])) < 1e-3
    assert abs(plant.state[0, 3] - exact[3]) < 0.01


def test_the_compiled_servo_step_gives_the_numpy_plants_bits(monkeypatch):
    """Servos, skid drag and contacts through ``kernels/servo.py`` and through the plant's numpy ``_servo``."""
    pytest.importorskip("numba")
    from unimarch.sim.physics import plant as plant_module

    def run():
        x0 = np.array([[0.0, 0.0, 0.0, 0.0], [0.2, 0.0, 0.1, np.pi], [0.0, 0.5, 0.0, 1.0]])
        plant = PhysicsPlant(YSR, x0, 500)
        out = [
            drive(plant, [0.5, 0.2, -0.3], [0.0, 0.0, 6.0], 0.6, every_step=True)[1],
            drive(plant, [-0.2, 0.3, 0.05], [2.0, -1.0, 0.1], 0.4, every_step=True)[1],
        ]
        rec = plant.record
        return np.concatenate(out), rec.peak_torque, rec.time_at_limit, rec.peak_slip, rec.first_contact

    compiled = run()
    monkeypatch.setattr(plant_module, "_servo_kernel", lambda: None)
    reference = run()
    assert compiled[2].max() > 0 and compiled[4]  # the torque limit and a contact were reached
    for a, b in zip(compiled[:4], reference[:4], strict=True):
        assert np.array_equal(a, b)
    assert compiled[4] == reference[4]
