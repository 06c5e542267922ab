"""``unimarch live emulate``: the robots and the camera of a testbed, in one process, in real time.

The robots
----------
Unicycles (1) driven by velocity set-points, as a ros2_control diff-drive robot is: the newest command
``(v, w)`` (``linear.x``, ``angular.z``) is applied from the moment it arrives (its DDS source time, not
when this process wakes up to read it: see :func:`arrival_ns`), scaled so neither wheel
exceeds ``[robot] max_wheel_speed`` (curvature kept, :func:`~unimarch.sim.testbed.saturate_wheels`), and
realised through the first-order velocity loop ``[command] wheel_lag`` if set. Between events the motion is
integrated exactly (:func:`~unimarch.model.unicycle.zoh_propagate`; with a lag, in sub-steps of at most
``1 / live.physics_rate``); the loop also wakes at ``live.physics_rate`` (>= 250 Hz) to apply the command
timeout: a robot without a command for ``live.command_timeout`` seconds stops. An e-stop on
``live.estop_topic`` stops every robot at once and for good (as a robot base's e-stop input does). ``[command]
loss_probability`` drops received commands at random (the robot keeps its last set-point).

The world starts at the shared start time ``t0`` with the scenario's ``[[robots]]`` state (``xi`` as the
initial speed); before it the robots stand at their initial poses.

The camera
----------
Frames at ``t0 + j / [measurement] camera_rate`` (or on the control grid ``t0 + j T`` when no rate is given,
the synchronous camera of the sampled-data simulation), each robot's pose taken exactly at that instant,
with the ``[measurement]`` noise (on x, y and the continuous heading), dropped with ``drop_probability``,
and delivered ``latency`` seconds later, stamped with the capture time, as ``live.pose_type`` on
``live.pose_topic``. The true state (pose and realised ``v``, ``w``, no noise, no latency) goes out at the
same instants as ``nav_msgs/Odometry`` on ``live.truth_topic``, for scoring. Random numbers come from the
scenario's seed as in the simulated testbed (noise, drops, command losses: three independent streams).

Faults for tests and demos: ``blackouts`` withhold one robot's frames over a time interval.
"""

from __future__ import annotations

import heapq
import math
import struct
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..model.formation import paper_number
from ..model.unicycle import THETA, XI, X, Y, zoh_propagate
from ..sim.settings import step_count
from ..sim.testbed import Testbed, saturate_wheels
from .cdr import ODOM_TWIST, TURTLE_POSE, Codec, decode_bool, encode_turtle_pose, quaternion_from_yaw, read_twist
from .clock import ClockMap, percentiles, sleep_until
from .process import EventLog, StopFlag, mark_ready, run_on_dds, save_npz_atomic, say, wait_for_start

__all__ = ["RobotWorld", "EmulatorPlan", "arrival_ns", "run_emulator"]

ODOMETRY = "nav_msgs/msg/Odometry"
_MS = 1_000_000


def arrival_ns(source_ns: int, wake_ns: int, wake_mono_ns: int, window_ns: int) -> int:
    """Monotonic time at which a command reached the robot, for one read at a wake-up.

    A robot base applies a set-point when it arrives, whenever the emulator's loop gets the CPU to read it
    (without real-time priority a wake-up can be several milliseconds late). The arrival is taken as the
    sample's DDS source time (the writer's wall clock, the same clock when both run on one host; loopback
    transport adds tens of microseconds), when that lies within ``window_ns`` before the wake-up. A source
    time outside that window (another host's clock, a sample held back by the transport) is not trusted:
    the command is applied at the wake-up.

    Parameters
    ----------
    source_ns : int
        The sample's ``SampleInfo.source_timestamp``, wall-clock ns.
    wake_ns, wake_mono_ns : int
        The wake-up, wall-clock and monotonic ns.
    window_ns : int
        The oldest accepted age of a sample at the wake-up, ns (the emulator uses one control period).
    """
    age = wake_ns - source_ns
    return wake_mono_ns - age if 0 <= age <= window_ns else wake_mono_ns


class RobotWorld:
    """``n`` velocity-commanded unicycles; time ``t`` in seconds since the start (frozen before 0).

    Parameters
    ----------
    x0 : (n, 4)
        Initial ``[x, y, xi, theta]``; ``xi`` is the initial speed set-point.
    testbed : Testbed or None
        Wheel limits and geometry (``limits.max_wheel_speed``, ``robot``) and ``command.wheel_lag``.
    physics_dt : float
        Longest sub-step of the velocity loop when ``wheel_lag > 0``, seconds.
    """

    def __init__(self, x0, testbed: Testbed | None = None, physics_dt: float = 0.002) -> None:
        x0 = np.asarray(x0, dtype=float)
        self.n = x0.shape[0]
        self.state = x0.copy()  # [x, y, v_realised, theta]
        self.w = np.zeros(self.n)  # realised w
        self.set_v, self.set_w = x0[:, XI].copy(), np.zeros(self.n)
        self.t = 0.0
        tb = testbed or Testbed()
        self.robot, self.max_wheel = tb.robot, tb.limits.max_wheel_speed
        self.lag = tb.command.wheel_lag
        self.physics_dt = physics_dt
        self.saturated = np.zeros(self.n, dtype=int)

    def command(self, i: int, v: float, w: float) -> None:
        """New set-point of robot ``i`` (from now on), after the wheel limit."""
        if self.max_wheel is not None and self.robot is not None:
            sv, sw, scale = saturate_wheels(np.array([v]), np.array([w]), self.robot, self.max_wheel)
            self.saturated[i] += int(scale[0] < 1.0)
            v, w = float(sv[0]), float(sw[0])
        self.set_v[i], self.set_w[i] = v, w
        if self.lag == 0.0:
            self.state[i, XI], self.w[i] = v, w

    def advance(self, t: float) -> None:
        """Move every robot to time ``t`` (no-op for ``t <= self.t``; robots stand still before 0)."""
        if t <= self.t:
            return
        if self.t < 0.0:
            self.t = min(t, 0.0)
            if t <= 0.0:
                return
            if self.lag == 0.0:
                self.state[:, XI], self.w[:] = self.set_v, self.set_w
        dt = t - self.t
        if self.lag == 0.0:
            self.state = zoh_propagate(self.state, np.column_stack([np.zeros(self.n), self.w]), dt)
        else:
            steps = step_count(dt, self.physics_dt)
            h = dt / steps
            decay = math.exp(-h / self.lag)
            for _ in range(steps):
                v0, w0 = self.state[:, XI].copy(), self.w.copy()
                v1 = self.set_v + (v0 - self.set_v) * decay
                w1 = self.set_w + (w0 - self.set_w) * decay
                dth = self.set_w * h + (w0 - self.set_w) * self.lag * (1.0 - decay)
                v_mid, th_mid = 0.5 * (v0 + v1), self.state[:, THETA] + 0.5 * dth
                self.state[:, X] += v_mid * np.cos(th_mid) * h
                self.state[:, Y] += v_mid * np.sin(th_mid) * h
                self.state[:, THETA] += dth
                self.state[:, XI], self.w = v1, w1
        self.t = t

    def pose(self) -> np.ndarray:
        """``(n, 3)`` true ``[x, y, theta]`` (theta continuous)."""
        return self.state[:, [X, Y, THETA]].copy()


@dataclass(frozen=True, kw_only=True)
class EmulatorPlan:
    start_ns: int | None  # None: read it from start_file once ready
    t_final: float
    start_file: Path | None = None
    duration: float | None = None  # stop by itself this long after t0 (None: at SIGTERM/SIGINT)
    blackouts: tuple[tuple[int, float, float], ...] = field(default=())  # (robot index, from t, to t)
    stats: Path | None = None
    ready: Path | None = None
    name: str = "emulate"


class Emulator:
    def __init__(self, scenario, settings, plan: EmulatorPlan, participant) -> None:
        from .transport import EstopReaders, MatchCheck, RawReader, RawWriter, Waiter

        self.sc, self.cfg, self.plan = scenario, settings, plan
        n = self.n = scenario.controller.n
        tb = scenario.testbed or Testbed()
        self.tb = tb
        if getattr(scenario, "physics", None) is not None:  # simulation.method = "physics": MuJoCo bodies
            from .physics_world import PhysicsWorld

            self.world = PhysicsWorld(scenario.initial_state, tb, scenario.physics)
            say(
                plan.name,
                f"robots: MuJoCo rigid bodies of [robot] (simulation.method = 'physics', "
                f"{scenario.physics.rate:g} Hz steps)",
            )
        else:
            self.world = RobotWorld(scenario.initial_state, tb, 1.0 / settings.physics_rate)
        meas = tb.measurement
        self.frame_dt = 1.0 / meas.camera_rate if meas.camera_rate else settings.control_period
        self.noise_rng, self.drop_rng, self.loss_rng = tb.generators()
        self.sigma = meas.sigma
        rel = settings.pose_reliability == "reliable"
        self.pose_writers = [
            RawWriter(participant, settings.topics("pose", k), settings.pose_msg, reliable=rel, depth=4)
            for k in range(n)
        ]
        self.truth_writers = [
            RawWriter(participant, settings.topics("truth", k), ODOMETRY, reliable=False, depth=4) for k in range(n)
        ]
        crel = settings.command_reliability == "reliable"
        self.cmd_readers = [
            RawReader(
                participant,
                settings.topics("command", k),
                settings.command_msg,
                reliable=crel,
                depth=settings.command_depth,
            )
            for k in range(n)
        ]
        self.estop_readers = EstopReaders(participant, settings.estop_topic)
        self.estopped = False
        self.waiter = Waiter(participant, self.cmd_readers + self.estop_readers.readers)
        names = settings.robot_names
        if settings.pose_msg == ODOMETRY:
            self.pose_codecs = [Codec(ODOMETRY, (settings.frame_id, f"{names[k]}/base_link")) for k in range(n)]
        elif settings.pose_msg == TURTLE_POSE:
            self.pose_codecs = [None] * n
        else:
            self.pose_codecs = [Codec(settings.pose_msg, (settings.frame_id,)) for _ in range(n)]
        self.truth_codecs = [Codec(ODOMETRY, (settings.frame_id, f"{names[k]}/base_link")) for k in range(n)]
        self.labels = [f"R{paper_number(k)}" for k in range(n)]
        self.stop = StopFlag()
        self.stop.wakers.append(self.waiter.wake)
        self.clock = ClockMap.measure()
        self.events = EventLog(plan.name)
        self.matches = MatchCheck(
            [(f"no publisher on the command topic {r.topic}", r) for r in self.cmd_readers]
            + [(f"no subscriber on the pose topic {w.topic}", w) for w in self.pose_writers],
            participant.domain_id,
            settings.dds_config,
        )
        self.last_rx = np.zeros(n)  # world time of each robot's last command
        self.timed_out = np.zeros(n, bool)
        self.window = (0, -1)  # set by set_start
        self.t0_mono = None
        self.frames_sent = np.zeros(n, int)
        self.frames_dropped = np.zeros(n, int)
        self.frames_blacked = np.zeros(n, int)
        self.cmd_received = np.zeros(n, int)
        self.cmd_dropped = np.zeros(n, int)
        self.cmd_latency: list[int] = []
        self.cmd_at_wake = 0  # commands applied at the wake-up (source time not trusted)
        self.bad_messages = 0
        self.stopped = np.zeros(n, bool)  # set-point (0, 0)
        self.pending: list = []  # (deliver monotonic ns, seq, capture stamp, poses, mask)
        self.truth_readers = [True] * n
        self._seq = 0

    def set_start(self, start_ns: int) -> None:
        self.start_ns = int(start_ns)
        self.t0_mono = self.clock.to_monotonic(self.start_ns)
        self.events.start_ns = self.start_ns
        self.window = (self.start_ns, self.start_ns + int((self.plan.t_final - 2 * self.cfg.control_period) * 1e9))

    def _world_time(self, mono: int) -> float:
        return (mono - self.t0_mono) / 1e9

    def _mono(self, t: float) -> int:
        return self.t0_mono + int(round(t * 1e9))

    def _set(self, i: int, v: float, w: float, why: str, t: float) -> None:
        self.world.command(i, v, w)
        now_stopped = v == 0.0 and w == 0.0
        if now_stopped != self.stopped[i]:
            self.stopped[i] = now_stopped
            stamp = self.clock.to_realtime(self._mono(t))
            self.events.add("stopped" if now_stopped else "moving", self.labels[i], why, stamp_ns=stamp)

    def take_estop(self) -> None:
        """An e-stop (``std_msgs/Bool`` true) stops every robot now and for good, as a robot base's e-stop
        input does: later commands are counted but not applied."""
        for data in self.estop_readers.take():
            try:
                on = decode_bool(data)
            except ValueError:
                self.bad_messages += 1
                continue
            if on and not self.estopped:
                now = time.monotonic_ns()
                t = self._world_time(now)
                self.world.advance(t)
                self.estopped = True
                for i in range(self.n):
                    self._set(i, 0.0, 0.0, "e-stop", t)
                self.events.add(
                    "estop",
                    reason="emergency stop received; every robot stops for good",
                    stamp_ns=self.clock.to_realtime(now),
                )
        self.estop_readers.relay()

    def read_commands(self, now: int) -> list[tuple[int, int, int | None, float, float]]:
        """Every command waiting, as ``(arrival monotonic ns, robot, header stamp, v, w)`` by arrival."""
        rx = self.clock.to_realtime(now)
        window = int(self.cfg.control_period * 1e9)
        got = []
        for i, reader in enumerate(self.cmd_readers):
            for data, info in reader.take_samples():
                try:
                    stamp, v, _, w = read_twist(self.cfg.command_msg, data)
                except (ValueError, struct.error):
                    self.bad_messages += 1
                    continue
                at = arrival_ns(info.source_timestamp, rx, now, window)
                self.cmd_at_wake += at == now
                got.append((at, i, stamp, v, w))
                if stamp is not None:
                    self.cmd_latency.append(rx - stamp)
        got.sort(key=lambda c: c[0])
        return got

    def apply_command(self, at: int, i: int, stamp: int | None, v: float, w: float) -> None:
        """Robot ``i``'s new set-point from ``at`` (monotonic ns) on, the world moved there first."""
        t = max(self._world_time(at), self.world.t)
        self.world.advance(t)
        rx = self.clock.to_realtime(at)
        if self.window[0] <= (stamp if stamp is not None else rx) <= self.window[1]:
            self.cmd_received[i] += 1
        loss = self.tb.command.loss_probability
        if loss > 0 and self.loss_rng.random() < loss:
            self.cmd_dropped[i] += 1
            return
        if self.estopped:
            return
        self.last_rx[i] = max(t, 0.0)
        if self.timed_out[i]:
            self.timed_out[i] = False
            self.events.add("commands again", self.labels[i], stamp_ns=rx)
        self._set(i, v, w, "zero command" if v == 0.0 and w == 0.0 else "command", t)

    def catch_up(self, now: int, j: int) -> int:
        """Commands and camera frames up to ``now`` in the order they happened; the next frame's index.

        A command that arrived before a frame was due moves the robot before that frame is taken, so
        neither a late wake-up nor the order of the reads changes what the camera sees."""
        commands = self.read_commands(now)
        k = 0
        while True:
            frame_at = self._mono(j * self.frame_dt)
            if k < len(commands) and (commands[k][0] <= frame_at or frame_at > now):
                self.apply_command(*commands[k])
                k += 1
            elif frame_at <= now:
                if j % 25 == 0:
                    self.count_readers()
                self.capture(j)
                j += 1
            else:
                return j

    def check_timeouts(self, t: float) -> None:
        if t <= 0.0:
            return
        late = (t - self.last_rx > self.cfg.command_timeout) & ~self.timed_out
        for i in np.flatnonzero(late):
            self.timed_out[i] = True
            self._set(i, 0.0, 0.0, f"command timeout: none for {self.cfg.command_timeout:g} s", t)

    def capture(self, j: int) -> None:
        """Frame ``j`` at ``t0 + j frame_dt``: truth now, the measured poses after the latency."""
        t = j * self.frame_dt
        self.world.advance(t)
        stamp = self.start_ns + int(round(t * 1e9))
        true = self.world.pose()
        for i in range(self.n):
            if not self.truth_readers[i]:
                continue
            x, y, th = true[i]
            vals = np.zeros(85)
            vals[:7] = (x, y, 0.0, *quaternion_from_yaw(th))
            vals[ODOM_TWIST], vals[ODOM_TWIST + 5] = self.world.state[i, XI], self.world.w[i]
            self.truth_writers[i].write(self.truth_codecs[i].encode(stamp, vals))
        noise = self.noise_rng.standard_normal(true.shape) * self.sigma
        mask = np.ones(self.n, bool)
        meas = self.tb.measurement
        for i in range(self.n):
            if meas.drop_probability > 0 and self.drop_rng.random() < meas.drop_probability:
                mask[i] = False
                self.frames_dropped[i] += 1
        for k, t_from, t_to in self.plan.blackouts:
            if t_from <= t < t_to and mask[k]:
                mask[k] = False
                self.frames_blacked[k] += 1
        poses = true + noise if np.any(self.sigma > 0) else true
        deliver = self._mono(t + meas.latency)
        self._seq += 1
        heapq.heappush(self.pending, (deliver, self._seq, stamp, poses, mask))

    def count_readers(self) -> None:
        """Ground truth is encoded only for robots someone records (a recorder, a scorer)."""
        self.truth_readers = [w.matched() > 0 for w in self.truth_writers]

    def deliver(self, now: int) -> None:
        while self.pending and self.pending[0][0] <= now:
            _, _, stamp, poses, mask = heapq.heappop(self.pending)
            for i in np.flatnonzero(mask):
                x, y, th = poses[i]
                quat = quaternion_from_yaw(th)
                if self.cfg.pose_msg == TURTLE_POSE:
                    self.pose_writers[i].write(encode_turtle_pose(x, y, th, self.world.state[i, XI], self.world.w[i]))
                else:
                    if self.cfg.pose_msg == ODOMETRY:
                        vals = np.zeros(85)
                        vals[:7] = (x, y, 0.0, *quat)
                    else:
                        vals = (x, y, 0.0, *quat)
                    self.pose_writers[i].write(self.pose_codecs[i].encode(stamp, vals))
                if self.window[0] <= stamp <= self.window[1]:
                    self.frames_sent[i] += 1

    def run(self) -> int:
        plan = self.plan
        phys_ns = int(1e9 / self.cfg.physics_rate)
        for codec in self.truth_codecs[:1]:
            codec.encode(time.time_ns(), np.zeros(85))
        for reader in self.cmd_readers:
            reader.take()
        mark_ready(plan.ready)
        start = plan.start_ns if plan.start_ns is not None else wait_for_start(plan.start_file, self.stop)
        if start is None:
            say(plan.name, "no start time came; stopping")
            return 1
        self.set_start(start)
        now = time.monotonic_ns()
        j = math.ceil(self._world_time(now) / self.frame_dt)
        end = None if plan.duration is None else self._mono(plan.duration)
        say(
            plan.name,
            f"{self.n} robots, camera every {self.frame_dt * 1e3:g} ms, physics {self.cfg.physics_rate:g} "
            f"Hz, command timeout {self.cfg.command_timeout:g} s",
        )
        next_phys = now
        try:
            while not self.stop and (end is None or time.monotonic_ns() < end):
                frame_at = self._mono(j * self.frame_dt)
                wake = min(frame_at, next_phys, self.pending[0][0] if self.pending else frame_at)
                remaining = wake - time.monotonic_ns()
                if remaining > _MS:  # a WaitSet timeout can wake late: the last millisecond is a precise sleep
                    if not self.waiter.wait(remaining - _MS) and wake < next_phys:
                        sleep_until(wake)
                elif remaining > 0 and wake < next_phys:
                    sleep_until(wake)
                now = time.monotonic_ns()
                j = self.catch_up(now, j)
                self.take_estop()
                self.deliver(now)
                if now >= next_phys:
                    t = self._world_time(now)
                    self.world.advance(t)
                    self.check_timeouts(t)
                    next_phys = now + phys_ns
                    for message in self.matches.poll():
                        self.events.add("unmatched", reason=message)
        finally:
            why = f"stopped by {self.stop.name}" if self.stop else "end of its duration"
            self.events.add("stop", reason=why)
            self._save()
        return 0

    def _save(self) -> None:
        if self.plan.stats is None:
            return
        lat = percentiles(self.cmd_latency, 1e-6)
        save_npz_atomic(
            self.plan.stats,
            frames_sent=self.frames_sent,
            frames_dropped=self.frames_dropped,
            frames_blacked_out=self.frames_blacked,
            commands_received=self.cmd_received,
            commands_dropped=self.cmd_dropped,
            command_latency_ns=np.array(self.cmd_latency, dtype=np.int64),
            commands_applied_at_wake=np.array(self.cmd_at_wake),
            saturated_commands=self.world.saturated,
            bad_messages=np.array(self.bad_messages),
            frame_period=np.array(self.frame_dt),
            events=np.array(self.events.to_json()),
        )
        say(
            self.plan.name,
            f"{int(self.frames_sent.sum())} poses sent, {int(self.cmd_received.sum())} commands "
            f"received (latency p50 {lat['p50'] or 0:.2f} ms, p99 {lat['p99'] or 0:.2f} ms)",
        )


def run_emulator(scenario, settings, plan: EmulatorPlan) -> int:
    """Emulate the scenario's robots and camera until SIGTERM/SIGINT (or ``plan.duration``)."""
    return run_on_dds(Emulator, scenario, settings, plan)
