"""A lost frame does not stop the formation: the controller core in virtual time against emulated robots and
a camera with latency (paper-4.3-testbed's 64 fps and 30 ms), frames of one robot dropped on purpose.

Virtual time: no DDS, no scheduling; messages arrive exactly ``latency`` after capture, so every number is
deterministic. The oracle for the bridge is the emulated robot itself: a late frame's pose brought up to
date with the commands sent must be the robot's true pose at the tick.
"""

import numpy as np
import pytest

from unimarch.config.presets import load_preset
from unimarch.live.controller import ControlCore
from unimarch.live.emulator import RobotWorld
from unimarch.live.settings import live_settings

NS = 1_000_000_000
T0 = 1_700_000_000 * NS


def run(scenario, t_final, drop, overrides=None):
    """Ticks of one controller core hosting every robot; ``drop(j, robot)`` withholds frame ``j``.
    Returns (ticks, late-tick pose errors against the truth, the core)."""
    settings = live_settings(scenario, overrides=overrides)
    meas = scenario.testbed.measurement
    T, frame, latency = settings.control_period, 1.0 / meas.camera_rate, meas.latency
    core = ControlCore(scenario, settings, list(range(settings.n)))
    world = RobotWorld(scenario.initial_state)
    world.t = -1.0
    frames = []  # (deliver t, capture t, poses)
    j = -round(0.2 / frame)  # the camera runs before the start: the robots stand still
    ticks, bridge_errors = [], []
    for k in range(round(t_final / T)):
        t = k * T
        while j * frame <= t:  # frames captured by t
            world.advance(j * frame)
            frames.append((j * frame + latency, j * frame, world.pose(), j))
            j += 1
        world.advance(t)
        for item in [f for f in frames if f[0] <= t + 1e-12]:
            frames.remove(item)
            deliver, capture, poses, jj = item
            for r in range(settings.n):
                if not drop(jj, r):
                    stamp, rx = T0 + round(capture * NS), T0 + round(deliver * NS)
                    core.receive_pose(core.need.index(r), stamp, *poses[r], rx=rx, rx_rt=rx)
        now = T0 + round(t * NS)
        late = core.late_frames(now)
        if k > 0 and late.any():
            saved = core.stale.copy(), core.bridging.copy(), list(getattr(core, "changes", []))
            core.changes = []
            predicted = core.poses_now(now)  # what the tick below computes with
            core.stale[:], core.bridging[:], core.changes = saved[0], saved[1], saved[2]
            truth = world.pose()
            for jn in np.flatnonzero(late):
                r = core.need[jn]
                d = predicted[jn] - truth[r]
                d[2] = np.angle(np.exp(1j * d[2]))  # headings compared on the circle
                bridge_errors.append((k, float(np.max(np.abs(d)))))
        res = core.step(k, now, now)
        for i, r in enumerate(core.rows):
            world.command(r, res.v[i], res.w[i])
        ticks.append(res)
    return ticks, bridge_errors, core


@pytest.fixture(scope="module")
def testbed():
    # paper-4.3-testbed's camera without its noise and random drops: every loss here is on purpose
    return load_preset("paper-4.3-testbed").with_overrides(
        [
            ("measurement.sigma_x", 0.0),
            ("measurement.sigma_y", 0.0),
            ("measurement.sigma_theta", 0.0),
            ("measurement.drop_probability", 0.0),
        ]
    )


def every_fifth_of_the_leader(j, robot):
    return robot == 2 and j % 5 == 0


def test_the_default_timeout_bridges_lost_frames_with_the_poses_brought_up_to_date(testbed):
    ticks, errors, core = run(testbed, 3.0, every_fifth_of_the_leader)
    # the derived timeout: latency 30 ms + 3 frame intervals of max(1/64 s, T = 20 ms)
    assert core.cfg.pose_timeout == pytest.approx(0.03 + 3 * 0.02)
    # never a hold: one lost frame leaves a pose 30 + 15.6 + 15.6 ms old at most, below 90 ms
    assert all(res.active.all() for res in ticks)
    # the late frames were bridged: the leader's pose predicted with its commands is its true pose
    assert len(errors) > 20 and max(e for _, e in errors) < 1e-9
    assert core.stale[core.rows.index(2)] == len(errors) and core.stale.sum() == len(errors)


def test_the_former_3T_timeout_holds_the_formation_on_the_same_losses(testbed):
    """The defect: pose_timeout = 3 T = 60 ms is below a pose's normal age plus one lost frame (30 ms latency
    + up to two 15.6 ms intervals), so lost frames hold the leader and with it its followers."""
    ticks, _, core = run(testbed, 3.0, every_fifth_of_the_leader, overrides={"pose_timeout": 0.06})
    held = [k for k, res in enumerate(ticks) if not res.active.all()]
    assert held and all(not ticks[k].active.any() for k in held)  # the leader holds and so do its followers


def test_a_tick_does_not_wait_for_a_frame_that_cannot_come_in_time(testbed):
    """With 30 ms latency the next frame arrives 30 ms after its capture, beyond pose_wait (T/4 = 5 ms): the
    learned latency says so and the tick goes ahead; with a 1 ms transport the same frame is waited for."""
    _, _, core = run(testbed, 0.5, lambda j, r: False)
    assert core.latency.tolist() == [30_000_000] * 3  # learned from receipt - stamp
    deadline = T0 + 10 * NS
    core.pose_stamp[:] = deadline - 25_000_000  # newest frame: captured 25 ms before D_k
    wait_end = deadline + 5_000_000
    assert not core.has_frames(deadline)  # D_k's frame is not there ...
    assert core.has_frames(deadline, wait_end)  # ... and the next arrives 20.6 ms after D_k
    core.latency[:] = 1_000_000
    assert not core.has_frames(deadline, wait_end)  # 1 ms: it is due now, so the tick waits
