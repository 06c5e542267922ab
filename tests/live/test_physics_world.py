"""The live emulator's MuJoCo robots (`PhysicsWorld`) against its exact unicycles (`RobotWorld`)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")

from unimarch.config.presets import load_preset  # noqa: E402
from unimarch.live.emulator import RobotWorld  # noqa: E402
from unimarch.live.physics_world import PhysicsWorld  # noqa: E402


@pytest.fixture(scope="module")
def scenario():
    return load_preset("paper-4.3").with_overrides(
        [("simulation.method", "physics"), ("robot.preset", "ysr-a-assumed")]
    )


def test_gentle_commands_move_the_bodies_as_the_unicycles(scenario):
    x0 = scenario.initial_state.copy()
    x0[:, 2] = 0.1
    bodies, unicycles = PhysicsWorld(x0, scenario.testbed, scenario.physics), RobotWorld(x0, scenario.testbed)
    for world in (bodies, unicycles):
        for i in range(3):
            world.command(i, 0.1, 0.0)
    for t in np.arange(1, 151) * 0.02:  # the emulator's wake-ups, 3 s
        bodies.advance(t)
        unicycles.advance(t)
    assert np.max(np.linalg.norm(bodies.pose()[:, :2] - unicycles.pose()[:, :2], axis=1)) < 1e-3
    assert bodies.plant.t == pytest.approx(3.0)
    assert np.allclose(bodies.state[:, 2], 0.1, atol=1e-3)


def test_time_advances_in_whole_steps_and_never_back(scenario):
    world = PhysicsWorld(scenario.initial_state, scenario.testbed, scenario.physics)
    world.advance(0.0031)
    world.pose()
    assert world.plant.t == pytest.approx(0.002)  # one 2 ms step; the pose is that step's
    world.advance(0.001)
    world.pose()
    assert world.t == 0.0031 and world.plant.t == pytest.approx(0.002)
    world.advance(0.05)  # batched: nothing stepped until read or commanded
    assert world.plant.t == pytest.approx(0.002)
    world.command(0, 0.1, 0.0)
    assert world.plant.t == pytest.approx(0.05)


def test_the_wheel_limit_applies_and_a_large_turn_meets_the_torque_limit(scenario):
    world = PhysicsWorld(scenario.initial_state, scenario.testbed, scenario.physics)
    world.command(0, 0.0, 500.0)  # eta4-like turn rate: far beyond what the wheels and motors give
    world.advance(0.2)
    w = world.w[0]
    assert world.saturated[0] == 1
    assert world.plant.record.time_at_limit[0] > 0.02
    assert abs(w) < 40.0 * 0.025 / 0.035 + 1e-6  # the limited set-point: r * 40 rad/s / (L/2)


def test_driven_in_virtual_time_with_the_offline_runs_set_points_it_is_the_offline_run():
    """A second path to the same bodies: the offline loop (``sim/physics/loop.py``: ramps cut into physics
    steps inside ``PhysicsPlant.propagate``) and the live world (commands applied at the emulator's times,
    steps taken in batches when read or commanded). Fed the offline run's own set-point at each physics
    step (after its wheel limit, so the world is given none), the world must reach the offline states bit
    for bit at every period end, through the R1-R2 collision of paper-4.3-live at 1.674 s."""
    import math

    from unimarch.sim.physics.plant import PhysicsPlant

    sc = load_preset("paper-4.3-live").with_overrides([("simulation.method", "physics"), ("simulation.t_final", 2.0)])
    ramps, original = [], PhysicsPlant.propagate

    def recording(self, ramp, period, *args):
        ramps.append((ramp, period))
        return original(self, ramp, period, *args)

    PhysicsPlant.propagate = recording
    try:
        offline = sc.run()
    finally:
        PhysicsPlant.propagate = original
    world = PhysicsWorld(sc.initial_state, None, sc.physics)
    T, sub = sc.simulation.control_period, round(sc.simulation.control_period / sc.simulation.output_dt)
    for k, (ramp, period) in enumerate(ramps):
        steps = math.ceil(period / world.plant.h - 1e-9)
        h = period / steps
        for j in range(steps):
            world.advance(k * T + j * h)
            v = ramp.v0 + ramp.a * (j * h)
            for i in range(world.n):
                world.command(i, v[i], ramp.w[i])
        world.advance((k + 1) * T)
        assert np.array_equal(world.state, offline.states[(k + 1) * sub]), f"period {k}"
    ((pair, first, _),) = offline.contacts  # the plant's clock is a sum of steps: batched, it rounds apart
    assert list(world.plant.record.first_contact) == [pair]
    assert world.plant.record.first_contact[pair] == pytest.approx(first, abs=1e-12)
