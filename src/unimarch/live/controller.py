"""``unimarch live control``: the hosted robots' controllers, at the control period, with absolute deadlines.

One tick ``k`` (deadline ``D_k = t0 + k T`` on CLOCK_MONOTONIC, ``t0`` the shared start time)
-----------------------------------------------------------------------------------------------
1. **Sleep until** ``D_k`` (taking every arriving message on the way, so receive times are exact), then wait
   at most ``live.pose_wait`` until every robot whose pose is needed has the newest frame a camera could
   have taken by ``D_k`` (captured within one camera interval before it; a camera synchronous with the
   control grid delivers its ``D_k`` frame about a millisecond after ``D_k``, a faster free-running one
   usually has it already).
2. **Watchdog.** A robot holds (zero command) while its own pose, its predecessor's pose or its
   predecessor's shared signals are older than ``live.pose_timeout`` / ``live.signal_timeout``, while its
   predecessor holds (hosted predecessors at once, remote ones because they stop publishing), after its law
   gave a non-finite input, and for good after an e-stop. A held robot's integrator is reset to ``xi = 0``
   (the robot is stopped), so on recovery rule (16) starts it in eta4. Every change is an event with its time.
3. **Law.** Rule (16) on each robot's own ``xi``, then the hosted robots' laws
   (:class:`~unimarch.live.agents.HostedLaws`: eqs. 7-9 and 15, each robot from its own signals only;
   compiled by default, :data:`LAW_PATHS`), the controller-side limits of ``[robot]`` (``max_u``,
   ``max_xi``) as in the simulated testbed.
4. **Send.** The command over ``[D_k, D_k+1)`` is ``v = xi + u T / 2`` (the mean of the dynamic extension's
   ramp ``xi + u s``, which a velocity-commanded robot cannot follow; second-order accurate), ``w``; then
   ``xi <- xi + u T``. Each active robot publishes ``z'`` (and ``z''`` under eta2) for its followers.

An e-stop (``std_msgs/Bool`` true on ``live.estop_topic``) sends zero commands immediately, not at the next
tick. SIGTERM/SIGINT and the end of the run send zero commands before the process exits.
"""

from __future__ import annotations

import math
import os
import struct
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..model.formation import paper_number
from ..model.laws import Law
from ..model.switching import hold_min_dwell, initial_mode, next_mode, wrap_angle
from ..model.unicycle import THETA, XI
from ..sim.settings import step_count
from ..sim.testbed_loop import predict_pose
from .agents import HostedLaws
from .cdr import Codec, decode_bool, encode_time, pose_frame_id, read_pose, read_twist
from .clock import ClockMap, percentiles, sleep_until
from .process import EventLog, StopFlag, mark_ready, run_on_dds, save_npz_atomic, say, wait_for_start

__all__ = ["ControlPlan", "ControlCore", "TickResult", "run_controller", "LAW_PATHS"]

#: how the hosted laws run (``UNIMARCH_LIVE_LAWS``): the compiled step (default), the stacked numpy laws, or
#: one numpy ``RobotAgent.command`` per robot
LAW_PATHS = ("compiled", "stacked", "each")
#: path-table rows computed at once when a tick falls outside the table (the controller computes the whole
#: run's table before the start)
_TABLE_CHUNK = 256

TWIST_STAMPED, ACCEL_STAMPED = "geometry_msgs/msg/TwistStamped", "geometry_msgs/msg/AccelStamped"
_MS = 1_000_000


@dataclass(frozen=True, kw_only=True)
class ControlPlan:
    """Which robots this process hosts (array indices), when the run starts and ends, where stats go."""

    hosted: tuple[int, ...]
    start_ns: int | None  # None: read it from start_file once ready
    t_final: float
    start_file: Path | None = None
    stats: Path | None = None
    ready: Path | None = None
    name: str = "control"


class ControlCore:
    """The hosted robots' control logic without any I/O: what a tick computes from what has arrived.

    Holds the newest pose of every robot whose pose is needed (the hosted ones and their predecessors),
    the remote predecessors' shared signals, each hosted robot's integrator ``xi`` and mode; :meth:`step`
    is steps 2-4 of the module docstring for given clock readings, so it runs the same in real time and in
    virtual time (``tests/live/test_controller.py``).
    """

    def __init__(self, scenario, settings, hosted) -> None:
        self.sc, self.cfg = scenario, settings
        self.ctrl = scenario.controller
        self.laws = HostedLaws(self.ctrl, hosted)
        self.rows = self.laws.hosted
        self.labels = [f"R{paper_number(k)}" for k in self.rows]
        h = self.h = len(self.rows)
        self.T = float(settings.control_period)
        self.T_ns = int(round(self.T * 1e9))
        self.eta2 = self.laws.law == Law.ETA2
        self.parents = [self.ctrl.formation.parents[k] for k in self.rows]
        self.need = list(dict.fromkeys(self.rows + [p for p in self.parents if p >= 0]))  # poses read
        self.own = np.array([self.need.index(k) for k in self.rows])
        self.pred = np.array([self.need.index(p) if p >= 0 else -1 for p in self.parents])
        self.remote = [i for i in range(h) if self.parents[i] >= 0 and self.laws.local_row[i] < 0]
        self.remote_mask = np.zeros(h, bool)
        self.remote_mask[self.remote] = True
        x0 = scenario.initial_state
        n_need = len(self.need)
        self.pose = np.full((n_need, 3), np.nan)  # x, y, unwrapped theta
        self.theta_ref = x0[self.need, THETA].copy()  # continuity reference for the unwrapping
        self.pose_stamp = np.full(n_need, -1, dtype=np.int64)
        self.pose_rx = np.full(n_need, -1, dtype=np.int64)
        # camera interval per robot: the smallest of its recent frame spacings (a dropped frame doubles one)
        self.frame_gaps = np.full((n_need, 16), self.T_ns, dtype=np.int64)
        self.frame_dt = np.full(n_need, self.T_ns, dtype=np.int64)
        # transport + camera latency per robot: the smallest recent (receipt - capture stamp), >= 0
        self.lat_window = np.full((n_need, 16), -1, dtype=np.int64)
        self.latency = np.zeros(n_need, dtype=np.int64)
        self.sig_vel = np.full((h, 2), np.nan)
        self.sig_acc = np.full((h, 2), np.nan)
        self.sig_rx = np.full(h, -1, dtype=np.int64)
        self.acc_rx = np.full(h, -1, dtype=np.int64)
        self.xi = x0[self.rows, XI].copy()
        self.mode = initial_mode(self.xi, self.ctrl.commutation)
        self.eta4_since = np.zeros(h)
        self.holding = np.zeros(h, bool)
        self.reasons = [""] * h
        self.estop = False
        limits = scenario.testbed.limits if scenario.testbed is not None else None
        meas = scenario.testbed.measurement if scenario.testbed is not None else None
        self.predict_always = meas is not None and meas.compensation == "predict"
        # the commands each hosted robot was sent (stamp s, v, w), newest last, for predict_pose
        self.sent = [[] for _ in range(h)]
        self.keep_sent = max(4, math.ceil(float(settings.pose_timeout) / self.T) + 3)
        self.hosted_need = {j: self.rows.index(k) for j, k in enumerate(self.need) if k in self.rows}
        self.stale = np.zeros(h, dtype=np.int64)  # ticks of each robot computed on a late (bridged) frame
        self.bridging = np.zeros(h, bool)
        self.limits = limits
        self.min_dwell = scenario.testbed.min_dwell if scenario.testbed is not None else 0.0
        # the compiled step by default; the numpy laws (stacked, or one RobotAgent.command per robot: the
        # benchmarks' baselines) on request or where the step is unavailable
        want = os.environ.get("UNIMARCH_LIVE_LAWS", "compiled")
        self.note = ""
        if want == "compiled" and self.laws.step is None:
            want, self.note = "stacked", self.laws.why_not_compiled
        self.laws_path = want if want in LAW_PATHS else "compiled" if self.laws.step is not None else "stacked"
        self._evaluate = {"each": self.laws.evaluate_each, "stacked": self.laws.evaluate}.get(self.laws_path)
        self._table = None  # the path table's rows from tick _table_k0 on (compiled laws only)
        self._table_k0 = 0

    # ---------------------------------------------------------------------------------------- inputs
    def receive_pose(
        self, j: int, stamp: int, x: float, y: float, theta: float, rx: int, rx_rt: int | None = None
    ) -> bool:
        """A pose of needed robot ``j`` (index into ``need``) received at ``rx`` (monotonic) and ``rx_rt``
        (wall clock, for the learned latency; None: ``stamp``); False if older than the one held."""
        if rx_rt is not None:
            lat = self.lat_window[j]
            lat[:-1] = lat[1:]
            lat[-1] = max(0, rx_rt - stamp)
            self.latency[j] = lat[lat >= 0].min()
        if stamp <= self.pose_stamp[j]:
            return False
        ref = self.pose[j, 2] if self.pose_stamp[j] >= 0 else self.theta_ref[j]
        self.pose[j] = (x, y, ref + float(wrap_angle(theta - ref)))
        if self.pose_stamp[j] >= 0:
            row = self.frame_gaps[j]
            row[:-1] = row[1:]
            row[-1] = stamp - self.pose_stamp[j]
            self.frame_dt[j] = max(row.min(), _MS // 10)
        self.pose_stamp[j], self.pose_rx[j] = stamp, rx
        return True

    def receive_velocity(self, i: int, vx: float, vy: float, rx: int) -> None:
        self.sig_vel[i], self.sig_rx[i] = (vx, vy), rx

    def receive_acceleration(self, i: int, ax: float, ay: float, rx: int) -> None:
        self.sig_acc[i], self.acc_rx[i] = (ax, ay), rx

    def has_frames(self, deadline_rt: int, wait_end_rt: int | None = None) -> bool:
        """No needed robot's frame of this tick can still come: every robot has the newest frame a camera
        could have taken by ``D_k`` (captured after ``D_k - camera interval``, plus a margin), or its next
        frame is not expected before ``wait_end_rt`` (the learned latency: a frame captured at ``D_k``
        arrives ``latency`` later), so a tick never waits for a frame that cannot arrive in time."""
        margin = np.minimum(_MS, self.frame_dt // 4)
        have = self.pose_stamp > deadline_rt - self.frame_dt + margin
        if wait_end_rt is not None:
            due = np.where(self.pose_stamp >= 0, self.pose_stamp + self.frame_dt, deadline_rt)
            have |= due + self.latency > wait_end_rt
        return bool(np.all(have))

    def late_frames(self, now_rt: int) -> np.ndarray:
        """Which needed robots' newest pose is older than a frame of normal age (latency plus one camera
        interval, plus a margin): a frame was lost or is late."""
        margin = np.maximum(_MS, self.frame_dt // 4)
        return (self.pose_stamp >= 0) & (now_rt - self.pose_stamp > self.latency + self.frame_dt + margin)

    # ---------------------------------------------------------------------------------------- the tick
    def watchdog(self, now_rt: int, now_mono: int) -> np.ndarray:
        """Which hosted robots may run their law this tick; ``self.reasons`` says why the others hold."""
        cfg = self.cfg
        if cfg.pose_age_from == "stamp":
            age = np.where(self.pose_stamp >= 0, (now_rt - self.pose_stamp) / 1e9, np.inf)
        else:
            age = np.where(self.pose_rx >= 0, (now_mono - self.pose_rx) / 1e9, np.inf)
        own = age[self.own]
        pred = np.where(self.pred >= 0, age[np.maximum(self.pred, 0)], 0.0)
        sig = np.where(self.sig_rx >= 0, (now_mono - self.sig_rx) / 1e9, np.inf)
        if self.eta2:
            sig = np.maximum(sig, np.where(self.acc_rx >= 0, (now_mono - self.acc_rx) / 1e9, np.inf))
        sig = np.where(self.remote_mask, sig, 0.0)
        active = ~((own > cfg.pose_timeout) | (pred > cfg.pose_timeout) | (sig > cfg.signal_timeout) | self.estop)
        flags = active.tolist()
        local = self.laws.local_row.tolist()
        for i in range(self.h):  # parents before followers: a hosted predecessor that holds stops its follower
            if flags[i] and local[i] >= 0 and not flags[local[i]]:
                flags[i] = False
        active = np.array(flags)
        self.reasons = [""] * self.h
        for i in np.flatnonzero(~active):
            self.reasons[i] = self._reason(i, own[i], pred[i], sig[i])
        return active

    def _reason(self, i, own, pred, sig) -> str:
        cfg = self.cfg

        def old(age):
            return "missing" if not math.isfinite(age) else f"{age:.3f} s old"

        pred_label = f"R{paper_number(self.need[self.pred[i]])}" if self.pred[i] >= 0 else ""
        if self.estop:
            return "e-stop"
        if own > cfg.pose_timeout:
            return "no pose yet" if not math.isfinite(own) else f"own pose {own:.3f} s old"
        if pred > cfg.pose_timeout:
            return f"predecessor {pred_label}'s pose {old(pred)}"
        if sig > cfg.signal_timeout:
            return f"predecessor {pred_label}'s signals {old(sig)}"
        return f"predecessor {pred_label} holds"

    def prepare(self, ticks: int) -> None:
        """Compute the path table of ticks ``0 .. ticks`` and run the compiled step once (compiling it, or
        loading it from the kernel cache), so that no tick pays either; nothing for the numpy laws.

        Parameters
        ----------
        ticks : int
            The run's number of ticks.
        """
        if self.laws_path != "compiled":
            return
        self._path_row(0, ticks + 1)
        h = self.h
        state = np.zeros((h, 4))
        state[:, XI] = 0.5
        nan = np.full((h, 2), np.nan)
        self.laws.evaluate_compiled(state, np.zeros(h, np.int8), np.zeros(h, bool), nan, nan, nan, self._table, 0)
        from ..sim.engine import hosted_modes

        hosted_modes(self.mode.copy(), self.xi.copy(), 1.0, 1.0, 0.0, 0.0, self.eta4_since.copy())

    def _path_row(self, k: int, rows: int = _TABLE_CHUNK) -> int:
        """Row of tick ``k`` in the path table (extended from ``k`` when it is not there)."""
        i = k - self._table_k0
        if self._table is not None and 0 <= i < self._table.shape[0]:
            return i
        from .agents import path_rows

        self._table = path_rows(self.sc.path, (k + np.arange(rows)) * self.T, self.ctrl.commutation)
        self._table_k0 = k
        return 0

    def _modes(self, k: int, t: float) -> None:
        """Rule (16) on each robot's own xi (from the second tick on), with the optional minimum dwell."""
        if k == 0:
            return
        if self.laws_path == "compiled":
            from ..sim.engine import hosted_modes

            c = self.ctrl.commutation
            hosted_modes(self.mode, self.xi, c.delta, c.delta_exit, float(self.min_dwell), t, self.eta4_since)
            return
        new = next_mode(self.mode, self.xi, self.ctrl.commutation)
        self.mode = hold_min_dwell(self.mode, new, t, self.eta4_since, self.min_dwell)

    def poses_now(self, now_rt: int) -> np.ndarray:
        """The needed robots' poses for a tick at ``now_rt``: as received, except that a hosted robot's pose
        is brought up to ``now_rt`` with the commands it was sent
        (:func:`~unimarch.sim.testbed_loop.predict_pose`) when its frame is late (a lost frame is bridged
        until ``live.pose_timeout``) or always under ``measurement.compensation = "predict"``."""
        pose = self.pose.copy()
        late = self.late_frames(now_rt)
        for j, i in self.hosted_need.items():
            if self.pose_stamp[j] < 0 or not (late[j] or self.predict_always) or not self.sent[i]:
                continue
            sent = self.sent[i]
            # times relative to now: epoch seconds in a float lose 0.2 us, radians at a high turn rate
            history = [
                (
                    (s0 - now_rt) / 1e9,
                    ((sent[n + 1][0] if n + 1 < len(sent) else now_rt) - s0) / 1e9,
                    v,
                    np.array([[0.0, w]]),
                )
                for n, (s0, v, w) in enumerate(sent)
            ]
            pose[j] = predict_pose(pose[j : j + 1], (self.pose_stamp[j] - now_rt) / 1e9, 0.0, history)[0]
        own_late = late[self.own]
        for i in np.flatnonzero(own_late & ~self.bridging & (self.stale == 0)):  # the first one; then counted
            self.changes.append(
                (
                    "late frame",
                    self.labels[i],
                    f"pose {(now_rt - self.pose_stamp[self.own[i]]) / 1e6:.0f} ms old; predicted with "
                    "the commands sent until a frame comes or live.pose_timeout (further ones counted "
                    "in the stats, not logged)",
                )
            )
        self.stale += own_late
        self.bridging = own_late
        return pose

    def step(self, k: int, now_rt: int, now_mono: int) -> TickResult:
        """Tick ``k`` (at ``t = k T`` on the path) from what has arrived by the given clock readings."""
        t = k * self.T
        self.changes = []
        active = self.watchdog(now_rt, now_mono)
        self._modes(k, t)
        pose = self.poses_now(now_rt)
        state = np.empty((self.h, 4))
        state[:, [0, 1, 3]] = pose[self.own]
        state[:, XI] = self.xi
        pred_pos = np.where(self.pred[:, None] >= 0, pose[np.maximum(self.pred, 0), :2], np.nan)
        if self.laws_path == "compiled":
            row = self._path_row(k)
            out = self.laws.evaluate_compiled(
                state, self.mode, active, pred_pos, self.sig_vel, self.sig_acc, self._table, row
            )
        else:
            m, dm, ddm = self.sc.path.evaluate(t)
            out = self._evaluate(state, self.mode, active, pred_pos, self.sig_vel, self.sig_acc, m, dm, ddm)
        u, w = out.inputs[:, 0].copy(), out.inputs[:, 1].copy()
        if self.limits is not None:  # the controller-side limits, as in the simulated testbed
            u = self.limits.clip_acceleration(u, self.xi, self.T)
        bad = active & ~(np.isfinite(u) & np.isfinite(w))
        for i in np.flatnonzero(bad):
            self.reasons[i] = "the law's input is not finite (diverged)"
        active &= ~bad
        # a held robot brakes straight at live.hold_deceleration (within its limits, not in one step); an
        # e-stop or a diverged law stops it at once
        brake = np.where(bad | self.estop, np.inf, self.cfg.hold_deceleration)
        xi_held = np.sign(self.xi) * np.maximum(np.abs(self.xi) - brake * self.T, 0.0)
        u, w = np.where(active, u, (xi_held - self.xi) / self.T), np.where(active, w, 0.0)
        u = np.where(np.isfinite(u), u, 0.0)
        v = np.where(active, self.xi + 0.5 * u * self.T, 0.5 * (self.xi + xi_held))
        xi = state[:, XI].copy()
        self.xi = np.where(active, self.xi + u * self.T, xi_held)
        v_sent, w_sent = v.copy(), w.copy()
        for i in range(self.h):
            sent = self.sent[i]
            sent.append((now_rt, float(v_sent[i]), float(w_sent[i])))
            if len(sent) > self.keep_sent:
                del sent[0]
        changes = self.changes
        for i in np.flatnonzero(active == self.holding):
            changes.append(
                ("resume", self.labels[i], "signals fresh again")
                if active[i]
                else (
                    "hold",
                    self.labels[i],
                    self.reasons[i]
                    + ("" if self.estop or bad[i] else f"; braking at {self.cfg.hold_deceleration:g} m/s^2"),
                )
            )
            self.holding[i] = not active[i]
        return TickResult(
            active=active,
            v=v,
            w=w,
            u=u,
            xi=xi,
            mode=self.mode.copy(),
            velocity=out.velocity,
            acceleration=out.acceleration,
            changes=changes,
        )


@dataclass(frozen=True)
class TickResult:
    """What one tick decided for the hosted robots (rows in hosting order)."""

    active: np.ndarray  # (h,) the law ran (else: zero command, hold)
    v: np.ndarray  # (h,) commanded linear speed over the period
    w: np.ndarray  # (h,) commanded turn rate
    u: np.ndarray  # (h,) the dynamic extension's input (0 for held robots)
    xi: np.ndarray  # (h,) the integrator at the tick, before it advanced
    mode: np.ndarray  # (h,) rule (16)'s mode used
    velocity: np.ndarray  # (h, 2) z' each robot shares
    acceleration: np.ndarray  # (h, 2) z'' each robot shares (eta2)
    changes: list  # (event, robot, reason) of watchdog changes


class Controller:
    """One controller process: the DDS endpoints around a :class:`ControlCore` (see the module docstring)."""

    def __init__(self, scenario, settings, plan: ControlPlan, participant) -> None:
        from .transport import EstopReaders, MatchCheck, RawReader, RawWriter, Waiter

        self.sc, self.cfg, self.plan = scenario, settings, plan
        core = self.core = ControlCore(scenario, settings, plan.hosted)
        self.rows, self.labels, self.h, self.T, self.T_ns = core.rows, core.labels, core.h, core.T, core.T_ns
        self.eta2 = core.eta2
        parents = core.parents
        be = settings.pose_reliability == "reliable"
        self.pose_readers = [
            RawReader(participant, settings.topics("pose", k), settings.pose_msg, reliable=be, depth=4)
            for k in core.need
        ]
        self.vel_readers = {
            i: RawReader(participant, settings.topics("velocity", parents[i]), TWIST_STAMPED, depth=4)
            for i in core.remote
        }
        self.acc_readers = (
            {
                i: RawReader(participant, settings.topics("acceleration", parents[i]), ACCEL_STAMPED, depth=4)
                for i in core.remote
            }
            if self.eta2
            else {}
        )
        self.estop_readers = EstopReaders(participant, settings.estop_topic)
        rel = settings.command_reliability == "reliable"
        self.cmd_writers = [
            RawWriter(
                participant,
                settings.topics("command", k),
                settings.command_msg,
                reliable=rel,
                depth=settings.command_depth,
            )
            for k in self.rows
        ]
        self.vel_writers = [
            RawWriter(participant, settings.topics("velocity", k), TWIST_STAMPED, depth=1) for k in self.rows
        ]
        self.acc_writers = (
            [RawWriter(participant, settings.topics("acceleration", k), ACCEL_STAMPED, depth=1) for k in self.rows]
            if self.eta2
            else []
        )
        self.start_writer = RawWriter(
            participant, settings.start_topic, "builtin_interfaces/msg/Time", depth=1, transient_local=True
        )
        readers = self.pose_readers + list(self.vel_readers.values()) + list(self.acc_readers.values())
        self.waiter = Waiter(participant, readers + self.estop_readers.readers)
        stamped = settings.command_type == "TwistStamped"
        self.cmd_codecs = [
            Codec(settings.command_msg, (f"{settings.robot_names[k]}/base_link",) if stamped else ()) for k in self.rows
        ]
        self.sig_codec = Codec(TWIST_STAMPED, (settings.frame_id,))
        self.acc_codec = Codec(ACCEL_STAMPED, (settings.frame_id,))
        self.bad_messages = 0
        self.stop = StopFlag()
        self.stop.wakers.append(self.waiter.wake)
        self.clock = ClockMap.measure()
        self.events = EventLog(plan.name)
        self.matches = MatchCheck(
            [(f"no subscriber on the command topic {w.topic}", w) for w in self.cmd_writers]
            + [(f"no publisher on the pose topic {r.topic}", r) for r in self.pose_readers],
            participant.domain_id,
            settings.dds_config,
        )
        self.window = (0, -1)  # set by set_start
        self.pose_counted = [set() for _ in core.need]
        self.frame_checked = [False] * len(core.need)
        self.zero_stamp = settings.command_stamp == "zero"
        self.sig_counted = {i: set() for i in core.remote}
        self.sent_counted = [0] * self.h
        self.sig_sent = [0] * self.h

    def set_start(self, start_ns: int) -> None:
        """The shared start time t0; message counts cover stamps in ``[t0, t0 + t_final - 2 T]``."""
        self.start_ns = int(start_ns)
        self.t0_mono = self.clock.to_monotonic(self.start_ns)
        self.events.start_ns = self.start_ns
        self.window = (self.start_ns, self.start_ns + int((self.plan.t_final - 2 * self.T) * 1e9))

    # ---------------------------------------------------------------------------------------- messages
    def _in_window(self, stamp: int) -> bool:
        return self.window[0] <= stamp <= self.window[1]

    def drain(self) -> None:
        """Take every waiting message; poses keep the newest stamp, with the time they arrived."""
        now = time.monotonic_ns()
        now_rt = self.clock.to_realtime(now)
        core = self.core
        for j, reader in enumerate(self.pose_readers):
            for data in reader.take():
                try:
                    stamp, x, y, theta = read_pose(self.cfg.pose_msg, data)
                    if not self.frame_checked[j]:
                        self._check_frame(j, data)
                except (ValueError, struct.error):
                    self.bad_messages += 1
                    continue
                if stamp is None:  # a pose without a header (turtlesim): its time is its arrival
                    stamp = now_rt
                if self._in_window(stamp):
                    self.pose_counted[j].add(stamp)
                core.receive_pose(j, stamp, x, y, theta, now, now_rt)
        for i, reader in self.vel_readers.items():
            for data in reader.take():
                try:
                    stamp, vx, vy, _ = read_twist(TWIST_STAMPED, data)
                except (ValueError, struct.error):
                    self.bad_messages += 1
                    continue
                if self._in_window(stamp):
                    self.sig_counted[i].add(stamp)
                core.receive_velocity(i, vx, vy, now)
        for i, reader in self.acc_readers.items():
            for data in reader.take():
                try:
                    _, ax, ay, _ = read_twist(ACCEL_STAMPED, data)
                except (ValueError, struct.error):
                    self.bad_messages += 1
                    continue
                core.receive_acceleration(i, ax, ay, now)
        for data in self.estop_readers.take():
            try:
                on = decode_bool(data)
            except ValueError:
                self.bad_messages += 1
                continue
            if on and not core.estop:
                core.estop = True
                self.send_zero()  # now, not at the next tick
                self.events.add("estop", reason="emergency stop received; every hosted robot stops for good")
        self.estop_readers.relay()

    def _check_frame(self, j: int, data) -> None:
        """Warn once per pose topic whose ``header.frame_id`` is not ``live.frame_id`` (a pose in ``odom``
        taken as ``world``)."""
        self.frame_checked[j] = True
        frame = pose_frame_id(self.cfg.pose_msg, data)
        if frame is not None and frame != self.cfg.frame_id:
            self.events.add(
                "frame mismatch",
                f"R{paper_number(self.core.need[j])}",
                f"poses on {self.pose_readers[j].topic} are in frame {frame!r}, live.frame_id is "
                f"{self.cfg.frame_id!r}; used as {self.cfg.frame_id!r} (set live.frame_id or fix the "
                "pose source)",
            )

    def send_zero(self) -> None:
        stamp = time.time_ns()
        for i in range(self.h):
            self._command(i, stamp, 0.0, 0.0)

    def _command(self, i: int, stamp: int, v: float, w: float) -> None:
        codec = self.cmd_codecs[i]
        wire = None if not codec.layout.stamped else 0 if self.zero_stamp else stamp
        self.cmd_writers[i].write(codec.encode(wire, (v, 0.0, 0.0, 0.0, 0.0, w)))
        if self._in_window(stamp):
            self.sent_counted[i] += 1

    def wait_until(self, deadline: int) -> None:
        """Sleep until the monotonic ``deadline``, taking messages as they arrive."""
        while not self.stop:
            remaining = deadline - time.monotonic_ns()
            if remaining <= _MS:
                break
            if self.waiter.wait(min(remaining - _MS // 2, self.T_ns)):
                self.drain()
        if not self.stop:
            sleep_until(deadline)
            self.drain()

    def tick(self, k: int, deadline: int, rec: dict) -> None:
        now_rt, now_mono = time.time_ns(), time.monotonic_ns()
        res = self.core.step(k, now_rt, now_mono)
        stamp = time.time_ns()
        for i in range(self.h):
            self._command(i, stamp, float(res.v[i]), float(res.w[i]))
        tick_stamp = self.clock.to_realtime(deadline)
        for i in np.flatnonzero(res.active):
            vel = res.velocity[i]
            self.vel_writers[i].write(self.sig_codec.encode(tick_stamp, (vel[0], vel[1], 0.0, 0.0, 0.0, res.w[i])))
            self.sig_sent[i] += self._in_window(tick_stamp)
            if self.eta2:
                acc = res.acceleration[i]
                self.acc_writers[i].write(self.acc_codec.encode(tick_stamp, (acc[0], acc[1], 0.0, 0.0, 0.0, 0.0)))
        sent = time.monotonic_ns()
        for event, robot, reason in res.changes:
            self.events.add(event, robot, reason)
        core = self.core
        j = rec["n"]
        rec["k"][j], rec["start"][j], rec["done"][j] = k, now_mono, sent
        rec["wait"][j] = now_mono - deadline - rec["late"][j]
        rec["mode"][j], rec["xi"][j], rec["active"][j] = res.mode, res.xi, res.active
        rec["u"][j], rec["w"][j], rec["v"][j] = res.u, res.w, res.v
        rec["age"][j] = np.where(core.pose_stamp[core.own] >= 0, now_rt - core.pose_stamp[core.own], -1)
        rec["p2c"][j] = np.where(core.pose_rx[core.own] >= 0, sent - core.pose_rx[core.own], -1)
        rec["n"] = j + 1

    @staticmethod
    def compile_before_realtime(scenario, settings, plan: ControlPlan) -> None:
        """Compile the hosted robots' law step at normal priority (see :func:`~.process.run_on_dds`)."""
        core = ControlCore(scenario, settings, plan.hosted)
        h = len(core.rows)
        state = np.zeros((h, 4))
        state[:, XI] = 0.5
        core.laws.evaluate(
            state,
            np.zeros(h, np.int8),
            np.ones(h, bool),
            np.zeros((h, 2)),
            np.zeros((h, 2)),
            np.zeros((h, 2)),
            *scenario.path.evaluate(0.0),
        )

    def warm_up(self) -> None:
        """First calls of numpy's and struct's paths cost milliseconds; pay them before the start."""
        h = self.h
        state = np.zeros((h, 4))
        state[:, XI] = 0.5
        for _ in range(3):
            self.core.laws.evaluate(
                state,
                np.zeros(h, np.int8),
                np.ones(h, bool),
                np.zeros((h, 2)),
                np.zeros((h, 2)),
                np.zeros((h, 2)),
                *self.sc.path.evaluate(0.0),
            )
        self.core.prepare(step_count(self.plan.t_final, self.T))
        for codec in self.cmd_codecs[:1]:
            codec.encode(time.time_ns() if codec.layout.stamped else None, (0.0,) * 6)
        self.drain()

    def run(self) -> int:
        plan = self.plan
        K = step_count(plan.t_final, self.T)
        shape = (K, self.h)
        rec = {
            "n": 0,
            "k": np.zeros(K, np.int64),
            "late": np.zeros(K, np.int64),
            "start": np.zeros(K, np.int64),
            "done": np.zeros(K, np.int64),
            "wait": np.zeros(K, np.int64),
            "mode": np.zeros(shape, np.int8),
            "xi": np.zeros(shape),
            "active": np.zeros(shape, bool),
            "u": np.zeros(shape),
            "w": np.zeros(shape),
            "v": np.zeros(shape),
            "age": np.zeros(shape, np.int64),
            "p2c": np.zeros(shape, np.int64),
        }
        self.warm_up()
        mark_ready(plan.ready)
        start = plan.start_ns if plan.start_ns is not None else wait_for_start(plan.start_file, self.stop)
        if start is None:
            say(plan.name, "no start time came; stopping")
            return 1
        self.set_start(start)
        self.start_writer.write(encode_time(self.start_ns))
        if self.core.note:
            self.events.add("note", reason=self.core.note)
        say(
            plan.name,
            f"hosting {', '.join(self.labels)} ({self.core.laws.law}, {self.core.laws_path} laws); "
            f"{K} ticks of {self.T * 1e3:g} ms from t0 = {self.start_ns / 1e9:.3f}",
        )
        k = max(0, math.ceil((time.monotonic_ns() - self.t0_mono) / self.T_ns))
        misses = 0
        try:
            while k < K and not self.stop:
                deadline = self.t0_mono + k * self.T_ns
                self.wait_until(deadline)
                if self.stop:
                    break
                woke = time.monotonic_ns()
                behind = (woke - self.t0_mono) // self.T_ns
                if behind > k:  # whole periods slept through: they are missed, not caught up
                    misses += int(behind - k)
                    k = int(behind)
                    deadline = self.t0_mono + k * self.T_ns
                rec["late"][rec["n"]] = woke - deadline
                pose_end = deadline + int(self.cfg.pose_wait * 1e9)
                deadline_rt = self.clock.to_realtime(deadline)
                pose_end_rt = self.clock.to_realtime(pose_end)
                while not self.core.has_frames(deadline_rt, pose_end_rt) and not self.stop:
                    remaining = pose_end - time.monotonic_ns()
                    if remaining <= 0:
                        break
                    if self.waiter.wait(remaining):
                        self.drain()
                self.tick(k, deadline, rec)
                if rec["done"][rec["n"] - 1] > deadline + self.T_ns:
                    misses += 1
                for message in self.matches.poll():
                    self.events.add("unmatched", reason=message)
                k += 1
            # the last command holds until t_f = t0 + K T; the robots stop after it, so the run's final state
            # (what the score takes at t_f) is the formation's, not a braked one's
            self.wait_until(self.t0_mono + K * self.T_ns)
        finally:
            self.send_zero()
            why = f"stopped by {self.stop.name}" if self.stop else "end of the run"
            self.events.add("stop", reason=f"{why}: zero commands sent")
            for writer in self.cmd_writers:
                writer.wait_for_acks(0.2)
            self._save(rec, misses)
        return 0

    def _save(self, rec: dict, misses: int) -> None:
        if self.plan.stats is None:
            return
        n = rec["n"]
        late = rec["late"][:n]
        compute = rec["done"][:n] - rec["start"][:n]
        save_npz_atomic(
            self.plan.stats,
            robots=np.array(self.rows),
            tick=rec["k"][:n],
            lateness_ns=late,
            pose_wait_ns=rec["wait"][:n],
            compute_ns=compute,
            mode=rec["mode"][:n],
            xi=rec["xi"][:n],
            active=rec["active"][:n],
            u=rec["u"][:n],
            w=rec["w"][:n],
            v=rec["v"][:n],
            pose_age_ns=rec["age"][:n],
            pose_to_command_ns=rec["p2c"][:n],
            deadline_misses=np.array(misses),
            control_period=np.array(self.T),
            start_ns=np.array(self.start_ns),
            poses_received=np.array([len(s) for s in self.pose_counted]),
            pose_robots=np.array(self.core.need),
            signals_received=np.array([len(self.sig_counted[i]) for i in self.core.remote], dtype=int),
            signal_robots=np.array([self.rows[i] for i in self.core.remote], dtype=int),
            signal_parents=np.array([self.core.parents[i] for i in self.core.remote], dtype=int),
            commands_sent=np.array(self.sent_counted),
            signals_sent=np.array(self.sig_sent),
            late_frame_ticks=self.core.stale.copy(),
            bad_messages=np.array(self.bad_messages),
            events=np.array(self.events.to_json()),
        )
        p = percentiles(late, 1e-6)
        say(
            self.plan.name,
            f"{n} ticks, {misses} deadline misses, lateness p50 {p['p50'] or 0:.2f} ms "
            f"p99 {p['p99'] or 0:.2f} ms, compute p50 {np.median(compute) / 1e3 if n else 0:.0f} us",
        )


def run_controller(scenario, settings, plan: ControlPlan) -> int:
    """Host ``plan.hosted``'s controllers until ``t0 + t_final`` or SIGTERM/SIGINT; returns the exit code."""
    return run_on_dds(Controller, scenario, settings, plan)
