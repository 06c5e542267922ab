"""The live loop's logic without DDS: settings, the emulated robots, the controller core in virtual time."""

import math

import numpy as np
import pytest

from unimarch.config.presets import load_preset, preset_text
from unimarch.config.scenario import Scenario
from unimarch.errors import InputError
from unimarch.live.controller import ControlCore
from unimarch.live.emulator import RobotWorld
from unimarch.live.settings import live_settings
from unimarch.model.switching import Mode
from unimarch.model.unicycle import DifferentialDrive
from unimarch.sim.metrics import J_integral, total_error
from unimarch.sim.result import SimulationResult
from unimarch.sim.testbed import CommandPath, RobotLimits, Testbed

NS = 1_000_000_000
T0 = 1_765_000_000 * NS


def preset(name="paper-4.3", **changes):
    import tomllib

    data = tomllib.loads(preset_text(name))
    for key, value in changes.items():
        section, _, field = key.partition(".")
        data.setdefault(section, {})[field] = value
    return Scenario.from_dict(data)


# ------------------------------------------------------------------------------------------ settings
def test_live_settings_defaults_follow_the_control_period():
    s = live_settings(load_preset("paper-4.3"))
    assert s.robot_names == ("robot1", "robot2", "robot3")
    assert s.topics("command", 2) == "/robot3/cmd_vel" and s.topics("pose", 0) == "/robot1/pose"
    assert s.pose_timeout == pytest.approx(0.06) and s.pose_wait == pytest.approx(0.005)
    assert s.command_msg == "geometry_msgs/msg/TwistStamped" and s.dds_config == "ros"


def test_live_settings_take_templates_for_a_lab():
    sc = preset(
        **{
            "live.robot_names": ["tb1", "tb2", "tb3"],
            "live.pose_topic": "/vrpn_mocap/{robot}/pose",
            "live.command_topic": "/{robot}/diff_drive_controller/cmd_vel",
            "live.command_type": "Twist",
        }
    )
    s = live_settings(sc)
    assert s.topics("pose", 1) == "/vrpn_mocap/tb2/pose"
    assert s.topics("command", 0) == "/tb1/diff_drive_controller/cmd_vel"
    assert s.command_msg == "geometry_msgs/msg/Twist"
    assert s.robot_index("R3") == 2 and s.robot_index("tb1") == 0 and s.robot_index("2") == 1


@pytest.mark.parametrize(
    "key, value, message",
    [
        ("live.comand_topic", "/{robot}/x", "did you mean 'command_topic'"),
        ("live.pose_topic", "/robot/pose", "every robot gets its own topic"),
        ("live.pose_topic", "relative/{robot}", "absolute ROS topic"),
        ("live.pose_topic", "/{robot}/{name}", "{robot}, {number} or {index}"),
        ("live.estop_topic", "/{robot}/estop", "one topic for all robots"),
        ("live.command_type", "TwistStampd", "did you mean 'TwistStamped'"),
        ("live.robot_names", ["a", "a", "b"], "must not repeat"),
        ("live.robot_names", ["a", "b"], "must list 3 robot names"),
        ("live.pose_timeout", 0.001, "at least one control period"),
        ("live.domain_id", 300, "0..232"),
        ("live.velocity_topic", "/{robot}/pose", "the same topic"),
        ("live.realtime_priority", 120, "0..99"),
    ],
)
def test_bad_live_settings_fail_with_one_line_naming_the_key(key, value, message):
    with pytest.raises(InputError, match=None) as exc:
        live_settings(preset(**{key: value}))
    text = str(exc.value)
    assert message in text and "\n" not in text and key.split(".")[1].split("_")[0] in text


def test_a_live_table_survives_save_and_override():
    sc = preset(**{"live.command_type": "Twist"})
    assert sc.to_dict()["live"] == {"command_type": "Twist"}
    again = load_preset("paper-4.3").with_override("live.command_type", "Twist")
    assert live_settings(again).command_type == "Twist"


def test_ros_domain_id_comes_from_the_environment(monkeypatch):
    s = live_settings(load_preset("paper-4.3"))
    monkeypatch.setenv("ROS_DOMAIN_ID", "7")
    assert s.resolved_domain_id() == 7
    monkeypatch.setenv("ROS_DOMAIN_ID", "")
    assert s.resolved_domain_id() == 0
    monkeypatch.setenv("ROS_DOMAIN_ID", "x")
    with pytest.raises(InputError, match="ROS_DOMAIN_ID"):
        s.resolved_domain_id()


# ------------------------------------------------------------------------------------------ the robots
def test_the_world_is_frozen_before_the_start_and_moves_on_exact_arcs():
    world = RobotWorld(np.array([[0.0, 0.0, 0.5, 0.0]]))
    world.t = -1.0
    world.advance(-0.2)
    np.testing.assert_array_equal(world.pose(), [[0.0, 0.0, 0.0]])
    world.command(0, 0.5, 2.0)  # a circle of radius v / w = 0.25 m about (0, 0.25)
    for t in np.linspace(0.0, 1.0, 37)[1:]:
        world.advance(t)
    x, y, th = world.pose()[0]
    assert th == pytest.approx(2.0, abs=1e-12)
    assert x == pytest.approx(0.25 * math.sin(2.0), abs=1e-12)
    assert y == pytest.approx(0.25 * (1 - math.cos(2.0)), abs=1e-12)


def test_wheel_limits_keep_the_curvature():
    robot = DifferentialDrive(wheel_radius=0.025, axle_length=0.07)
    tb = Testbed(robot=robot, limits=RobotLimits(max_wheel_speed=10.0))
    world = RobotWorld(np.zeros((1, 4)), tb)
    world.command(0, 1.0, 4.0)
    v, w = world.state[0, 2], world.w[0]
    assert w / v == pytest.approx(4.0)
    assert max(abs(v + w * 0.035), abs(v - w * 0.035)) / 0.025 == pytest.approx(10.0)
    assert world.saturated[0] == 1


def test_the_velocity_loop_lags_by_its_time_constant():
    tau = 0.05
    world = RobotWorld(np.zeros((1, 4)), Testbed(command=CommandPath(wheel_lag=tau)), physics_dt=0.001)
    world.t = 0.0
    world.command(0, 1.0, 0.0)
    world.advance(tau)
    assert world.state[0, 2] == pytest.approx(1.0 - math.exp(-1.0), rel=1e-12)
    # x is the integral of v: tau (e^-1) for v = 1 - e^(-t/tau) over [0, tau]; midpoint sub-steps: O(h^2)
    assert world.state[0, 0] == pytest.approx(tau * math.exp(-1.0), rel=1e-3)


# ------------------------------------------------------------------------------------------ virtual time
def virtual_run(scenario, t_final, groups=None, faults=None, delay=None):
    """The controller cores and the emulated robots, ticking in virtual time with instant messages.

    ``groups``: robots per controller process (default: one process for all); ``faults(k, core_pose)``
    may withhold poses; ``delay(k)`` (seconds, < T) delays tick ``k``'s commands, as the live loop's
    transport and compute do. The robots have the scenario's wheel limits. Returns (result on the control
    grid, per-tick results of every core).
    """
    settings = live_settings(scenario)
    n, T = settings.n, settings.control_period
    T_ns = round(T * NS)
    groups = groups or [list(range(n))]
    cores = [ControlCore(scenario, settings, g) for g in groups]
    by_robot = {r: (c, c.rows.index(r)) for c in cores for r in c.rows}
    world = RobotWorld(scenario.initial_state, scenario.testbed)
    world.t = 0.0
    K = round(t_final / T)
    ts, states, ticks = [], [], []
    for k in range(K + 1):
        stamp = T0 + k * T_ns
        world.advance(k * T)
        pose = world.pose()
        ts.append(k * T)
        states.append(np.column_stack([pose[:, :2], world.state[:, 2], pose[:, 2]]))
        if k == K:
            break
        for core in cores:
            for j, r in enumerate(core.need):
                if faults is None or faults(k, r):
                    core.receive_pose(j, stamp, *pose[r], rx=stamp)
        step = {}
        for core in sorted(cores, key=lambda c: min(scenario.controller.formation.order.index(r) for r in c.rows)):
            res = core.step(k, stamp, stamp)
            step[id(core)] = res
            for i, r in enumerate(core.rows):  # shared signals reach followers in other processes at once
                if not res.active[i]:
                    continue
                for f in range(n):
                    if scenario.controller.formation.parents[f] == r and by_robot[f][0] is not core:
                        fc, fi = by_robot[f]
                        fc.receive_velocity(fi, *res.velocity[i], rx=stamp)
                        fc.receive_acceleration(fi, *res.acceleration[i], rx=stamp)
        if delay is not None:
            world.advance(k * T + min(delay(k), 0.9 * T))
        for core in cores:
            res = step[id(core)]
            for i, r in enumerate(core.rows):
                world.command(r, res.v[i], res.w[i])
        ticks.append({r: (step[id(by_robot[r][0])], by_robot[r][1]) for r in range(n)})
    zeros = np.zeros((K + 1, n))
    result = SimulationResult.assemble(
        scenario.controller,
        scenario.path,
        np.array(ts),
        np.array(states),
        np.zeros((K + 1, n, 2)),
        zeros.astype(np.int8),
        zeros[0].astype(np.int8),
        [],
        "virtual",
    )
    return result, ticks


def sampled(scenario, t_final):
    return scenario.with_overrides(
        [("simulation.t_final", t_final), ("simulation.output_dt", 0.02), ("simulation.engine", "numpy")]
    ).run()


@pytest.mark.parametrize("law", ["eta1", "eta2", "eta3"])
@pytest.mark.parametrize("split", [False, True])
def test_the_controller_core_in_virtual_time_reproduces_the_sampled_data_simulation(law, split):
    """With instant messages the live logic is the sampled-data loop, except that a robot takes the
    constant speed xi + u T / 2 (the mean of the dynamic extension's ramp) instead of the ramp: a
    second-order difference: J agrees to 2.5e-4 relative (observed <= 1e-4; commanding the ramp's start
    value xi instead, a first-order choice, is 5e-4 off), the final error to 1e-5 m (observed 5e-7)."""
    sc = preset(**{"controller.law": law})
    virtual, _ = virtual_run(sc, 4.0, groups=[[0], [1], [2]] if split else None)
    sim = sampled(sc, 4.0)
    assert J_integral(virtual) == pytest.approx(J_integral(sim), rel=2.5e-4)
    assert float(total_error(virtual)[-1]) == pytest.approx(float(total_error(sim)[-1]), abs=1e-5)


def test_with_the_robots_wheel_limit_the_live_J_does_not_depend_on_the_loop_delay():
    """What makes the real-time tests of ``tests/live/test_session.py`` deterministic in what they assert.

    Plain paper-4.3 starts at rest in eta4 and leaves it at |xi| = delta, where the law commands w of
    300-570 rad/s for one period; a command delay of a few ms turns that into radians of heading error and
    J into a chaotic function of the delay (here the spread over the same delay draws exceeds 10 %; 20
    seeds of 2 ms + Exp(1 ms) gave 0.96 ... 4.0 x). With the robot's wheel limit (``paper-4.3-live``, the
    YSR-A's assumed 40 rad/s) the spike is clipped, curvature kept, and J stays within a few per cent of
    the sampled-data simulation of the same scenario for random delays of 0 ... 10 ms (observed
    0.99 ... 1.02 x; with no delay 0.990 x: the robot takes a held speed where the simulation ramps it)."""
    limited, plain = load_preset("paper-4.3-live"), preset()
    assert limited.testbed.limits.max_wheel_speed == 40.0
    ratios = {}
    for name, sc in (("limited", limited), ("plain", plain)):
        j_sim = J_integral(sampled(sc, 3.0))
        ratios[name] = []
        for seed in range(5):
            rng = np.random.default_rng(seed)
            virtual, _ = virtual_run(sc, 3.0, delay=lambda k, rng=rng: rng.uniform(0.0, 0.010))
            ratios[name].append(J_integral(virtual) / j_sim)
            assert float(total_error(virtual)[-1]) < 0.1
    assert 0.97 <= min(ratios["limited"]) and max(ratios["limited"]) <= 1.05, ratios
    assert max(ratios["plain"]) - min(ratios["plain"]) > 0.10, ratios  # the chaos the limit removes


def test_a_robot_without_poses_holds_its_followers_hold_and_both_resume_in_eta4():
    sc = load_preset("paper-4.3")
    blackout = (50, 100)  # ticks of R2's camera blackout

    def faults(k, robot):
        return not (robot == 1 and blackout[0] <= k < blackout[1])

    _, ticks = virtual_run(sc, 3.0, faults=faults)
    timeout_ticks = round(live_settings(sc).pose_timeout / sc.simulation.control_period)

    def state(k, robot):
        res, row = ticks[k][robot]
        return bool(res.active[row]), float(res.v[row]), float(res.w[row]), int(res.mode[row])

    held = [k for k in range(len(ticks)) if not state(k, 1)[0]]
    assert held[0] == blackout[0] + timeout_ticks  # the pose is stale after pose_timeout
    assert held[-1] == blackout[1] - 1  # the frame at the end of the blackout resumes it
    # a held robot brakes straight at live.hold_deceleration: xi_n = xi_0 - a n T down to 0, each period's
    # command the mean of its ramp (not zero in one step: the robot was at speed)
    a, T = live_settings(sc).hold_deceleration, sc.simulation.control_period
    res, row = ticks[held[0]][1]
    xi0 = float(res.xi[row])
    assert xi0 > 0.2
    for n, k in enumerate(held):
        ramp = [max(xi0 - a * m * T, 0.0) for m in (n, n + 1)]
        assert state(k, 1)[1] == pytest.approx(0.5 * sum(ramp), abs=1e-12) and state(k, 1)[2] == 0.0
        assert not state(k, 0)[0]  # R1 follows R2: holds too
        assert state(k, 2)[0]  # the leader is unaffected
    resumed = ticks[held[-1] + 1]
    for robot in (0, 1):
        # both resume from where braking left them: stopped (xi = 0, rule 16 starts it in eta4), or still
        # rolling after a short hold (then in the mode rule 16 gives that speed)
        res, row = resumed[robot]
        start, _ = ticks[held[0]][robot]
        braked = max(float(start.xi[ticks[held[0]][robot][1]]) - a * len(held) * T, 0.0)
        assert res.active[row] and res.xi[row] == pytest.approx(braked, abs=1e-12)
        if braked == 0.0:
            assert res.mode[row] == Mode.ETA4
    res, row = resumed[1]
    assert res.xi[row] == 0.0 and res.mode[row] == Mode.ETA4
    _, _, _, mode_before = state(blackout[0], 1)
    assert mode_before in (Mode.MARCHING, Mode.ETA4)


def test_watchdog_reasons_name_what_is_stale():
    sc = load_preset("paper-4.3")
    settings = live_settings(sc)
    core = ControlCore(sc, settings, [0])  # R1 alone; its predecessor R2 is remote
    res = core.step(0, T0, T0)
    assert not res.active[0] and core.reasons[0] == "no pose yet"
    for j in range(len(core.need)):
        core.receive_pose(j, T0, 0.1 * j, 0.0, 0.0, T0)
    res = core.step(1, T0 + 10_000_000, T0 + 10_000_000)
    assert not res.active[0] and core.reasons[0] == "predecessor R2's signals missing"
    core.receive_velocity(0, 0.1, 0.0, T0)
    core.receive_acceleration(0, 0.0, 0.0, T0)
    res = core.step(2, T0 + 20_000_000, T0 + 20_000_000)
    assert res.active[0] and res.changes == [("resume", "R1", "signals fresh again")]
    late = T0 + round(0.2 * NS)
    res = core.step(3, late, late)
    assert not res.active[0] and core.reasons[0].startswith("own pose 0.200 s old")
    core.estop = True
    assert core.watchdog(T0, T0).tolist() == [False] and core.reasons[0] == "e-stop"


def test_a_node_compiles_before_it_turns_real_time(monkeypatch):
    """A numba compile under SCHED_FIFO would hold a core for seconds and stall other real-time processes;
    run_on_dds calls the node's compile_before_realtime first, then set_realtime, then opens DDS."""
    from unimarch.live import process, transport

    order = []

    class Node:
        @staticmethod
        def compile_before_realtime(scenario, settings, plan):
            order.append("compile")

        def __init__(self, scenario, settings, plan, participant):
            order.append("node")

        def run(self):
            return 0

    class FakeParticipant:
        def __init__(self, *args):
            order.append("participant")

        def close(self):
            order.append("close")

    monkeypatch.setattr(process, "set_realtime", lambda priority, who: order.append("realtime"))
    monkeypatch.setattr(transport, "Participant", FakeParticipant)
    settings = live_settings(load_preset("paper-4.3-live"))
    assert process.run_on_dds(Node, None, settings, type("Plan", (), {"name": "x"})()) == 0
    assert order == ["compile", "realtime", "participant", "node", "close"]


def test_the_controller_compiles_its_law_step_before_real_time():
    """The hook builds the hosted robots' core and calls its law step once (compiling it, if compiled)."""
    from unimarch.live.controller import Controller, ControlPlan

    sc = load_preset("paper-4.3-live")
    Controller.compile_before_realtime(sc, live_settings(sc), ControlPlan(hosted=(0, 1, 2), start_ns=None, t_final=1.0))


# ------------------------------------------------------------------------------------------ commands on arrival
def test_arrival_is_the_source_time_within_the_window_else_the_wake_up():
    from unimarch.live.emulator import arrival_ns

    wake, mono, ms = T0 + 50 * 1_000_000, 7 * NS, 1_000_000
    assert arrival_ns(wake - 3 * ms, wake, mono, 20 * ms) == mono - 3 * ms
    assert arrival_ns(wake - 20 * ms, wake, mono, 20 * ms) == mono - 20 * ms
    assert arrival_ns(wake - 21 * ms, wake, mono, 20 * ms) == mono  # another host's clock: not trusted
    assert arrival_ns(wake + 1 * ms, wake, mono, 20 * ms) == mono  # from the future: not trusted


class _Samples:
    """A command reader's waiting samples, as ``RawReader.take_samples`` gives them."""

    def __init__(self):
        self.waiting = []

    def take_samples(self):
        out, self.waiting = self.waiting, []
        return out


def test_a_late_wake_up_applies_each_command_when_it_arrived_and_frames_see_it_in_order():
    """The emulator woke 12 ms after a command arrived and after a frame was due: the robot turned from the
    command's source time (the exact arc of the new set-point from then on), and the frame taken in between
    shows the pose at the frame's time with the command already applied (closed-form unicycle arcs)."""
    from types import SimpleNamespace

    from unimarch.live.cdr import Codec
    from unimarch.live.clock import ClockMap
    from unimarch.live.emulator import Emulator
    from unimarch.live.process import EventLog

    twist = "geometry_msgs/msg/TwistStamped"
    emu = Emulator.__new__(Emulator)  # the loop's bookkeeping without DDS
    emu.world = RobotWorld(np.array([[0.0, 0.0, 0.4, 0.0]]))
    emu.clock, emu.t0_mono = ClockMap(T0), 0  # wall clock = T0 + monotonic; t = 0 at monotonic 0
    emu.cfg = SimpleNamespace(control_period=0.02, command_msg=twist)
    emu.tb, emu.frame_dt, emu.n = Testbed(), 0.02, 1
    emu.cmd_readers, emu.window = [_Samples()], (0, 2**62)
    emu.bad_messages, emu.cmd_latency, emu.cmd_at_wake, emu.estopped = 0, [], 0, False
    emu.cmd_received, emu.cmd_dropped = np.zeros(1, int), np.zeros(1, int)
    emu.last_rx, emu.timed_out, emu.stopped = np.zeros(1), np.zeros(1, bool), np.zeros(1, bool)
    emu.events, emu.labels = EventLog("emulate", T0), ["R1"]
    frames = []
    emu.count_readers = lambda: None
    emu.capture = lambda j: (emu.world.advance(j * emu.frame_dt), frames.append((j, emu.world.pose()[0])))

    ms = 1_000_000
    sent = 31 * ms  # the command left the controller at t = 31 ms (frame 2 is at 40 ms)
    codec = Codec(twist, ("world",))
    emu.cmd_readers[0].waiting = [
        (codec.encode(T0 + sent, [0.4, 0, 0, 0, 0, 1.5]), SimpleNamespace(source_timestamp=T0 + sent))
    ]
    j = emu.catch_up(43 * ms, 2)  # woke at 43 ms: 12 ms late, after frame 2 was due

    assert j == 3 and emu.cmd_at_wake == 0
    ((_, pose),) = frames

    def arc(t, v=0.4, w=1.5, ts=0.031):  # straight at v until ts, then the circle of radius v / w
        x0 = v * ts
        th = w * (t - ts)
        return x0 + v / w * math.sin(th), v / w * (1 - math.cos(th)), th

    np.testing.assert_allclose(pose, arc(0.040), atol=1e-12)
    emu.world.advance(0.043)
    np.testing.assert_allclose(emu.world.pose()[0], arc(0.043), atol=1e-12)
    assert emu.last_rx[0] == pytest.approx(0.031)
