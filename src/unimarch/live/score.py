"""A recorded live run (a bag, and the processes' statistics when there are any) scored like a simulation.

From the bag
------------
* **Time zero** is the shared start time: the first message on ``live.start_topic`` (the controllers
  publish it), or ``start_ns`` given by the caller.
* **Poses**: each robot's ``live.truth_topic`` (the emulator's exact state, ``nav_msgs/Odometry``) when the
  bag has it, else its ``live.pose_topic`` (what the camera or mocap reported). They are interpolated
  linearly (x, y, continuous heading, speed) onto the control grid ``t_k = k T``, ``0 <= t_k <= t_final``;
  frames of a camera synchronous with the control grid fall on it exactly.
* **Speed** (the ``xi`` column, as in a simulated testbed's result: the robot's realised speed): the
  ground truth's ``twist.linear.x``, else the commanded ``linear.x`` held from its arrival.
* **Inputs and modes**: the controllers' own records (``u``, ``w``, the mode of rule 16 at every tick) for
  the robots they cover; otherwise (a bag from elsewhere, a controller killed before it saved its record)
  ``w`` is the commanded ``angular.z``, ``u`` the slope of the commanded speed, and the mode is rule (16)
  applied to the commanded speed (an approximation: the controller's integrator is not on the wire).

Then :meth:`SimulationResult.assemble` (desired positions (5), errors (6)) gives a result like a
simulation's. Its metrics are the study's, as for every run (:func:`unimarch.study.run.live_run`, which
``unimarch live`` calls; ``live`` itself never imports ``study``): :func:`~unimarch.study.run.run_metrics`,
the live statistics of :func:`read_run` beside them under ``live_*`` keys (:data:`LIVE_METRIC_DESCRIPTIONS`)
and the J of the simulated counterpart.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..model.formation import paper_number
from ..model.switching import initial_mode, next_mode, wrap_angle
from ..sim.result import SimulationResult, switch_events
from .bag import read_bag
from .cdr import TURTLE_POSE, yaw_from_quaternion
from .clock import percentiles

__all__ = ["read_run", "LIVE_METRIC_DESCRIPTIONS"]

LIVE_METRIC_DESCRIPTIONS = {
    "live_source": "where the live metrics come from (a live run with its processes' records, or a bag alone)",
    "live_start_time": "shared start time t0 of the path m(t) (UTC)",
    "live_poses_from": "topic kind the trajectories were taken from (ground truth or camera/mocap poses)",
    "live_ticks": "control ticks computed (all controller processes)",
    "live_deadline_misses": "ticks that ended after the next deadline, plus ticks skipped after oversleeping",
    "live_deadline_miss_share": "deadline misses / ticks",
    "live_tick_lateness_p50_ms": "wake-up after the tick's deadline, median (ms)",
    "live_tick_lateness_p99_ms": "wake-up after the tick's deadline, 99th percentile (ms)",
    "live_tick_lateness_max_ms": "wake-up after the tick's deadline, largest (ms)",
    "live_pose_wait_p50_ms": "time a tick waited after its deadline for the camera frame of that tick, median (ms)",
    "live_compute_per_tick_p50_us": "law + commands + signals of one tick for all hosted robots, median (us)",
    "live_compute_per_agent_p50_us": "the same per hosted robot, median (us)",
    "live_pose_age_p50_ms": "age of the pose a command was computed from (capture to use), median (ms)",
    "live_pose_age_p99_ms": "age of the pose used, 99th percentile (ms)",
    "live_pose_age_max_ms": "age of the pose used, largest (ms)",
    "live_pose_to_command_p50_ms": "pose received to command sent, median (ms)",
    "live_pose_to_command_p99_ms": "pose received to command sent, 99th percentile (ms)",
    "live_pose_to_command_max_ms": "pose received to command sent, largest (ms)",
    "live_command_latency_p50_ms": "command sent (its stamp) to received by the robot, median (ms)",
    "live_command_latency_p99_ms": "command sent to received by the robot, 99th percentile (ms)",
    "live_messages_lost": "poses + commands + shared signals sent but never received (transport losses)",
    "live_poses_lost": "camera poses published but not received by a controller that reads them",
    "live_commands_lost": "commands sent but not received by the robot",
    "live_signals_lost": "shared signals (z', z'') sent but not received by a follower in another process",
    "live_frames_dropped_emulated": "camera frames dropped on purpose ([measurement] drop_probability)",
    "live_frames_blacked_out": "camera frames withheld by a blackout fault",
    "live_commands_dropped_emulated": "commands dropped on purpose ([command] loss_probability)",
    "live_commands_saturated": "commands the (emulated) robot scaled down to its wheel limit ([robot] "
    "max_wheel_speed, curvature kept), over all robots",
    "live_watchdog_events": "safety events: watchdog holds, e-stops received, robots stopped by the command timeout",
    "live_events": "the events, with their times since t0",
    "live_pose_gap_max_ms": "longest interval between two recorded poses of one robot (ms)",
    "live_bag_messages": "messages in the bag",
    "live_J_integral_simulated": "J_integral of the sampled-data simulation of the same scenario and t_final",
    "live_J_ratio": "live J_integral / simulated J_integral",
    "live_final_formation_error_simulated": "final formation error of that simulation (m)",
}


def _stamp(item) -> int:
    """A recorded message's stamp; a message without a header (turtlesim's pose) has its log time."""
    log, msg = item
    if not hasattr(msg, "header"):
        return int(log)
    st = msg.header.stamp
    return int(st.sec) * 1_000_000_000 + int(st.nanosec)


def _pose_fields(msg, kind: str):
    if kind == "turtle":
        return msg.x, msg.y, msg.theta
    p = msg.pose.pose if kind == "odometry" else msg.pose
    q = p.orientation
    return p.position.x, p.position.y, yaw_from_quaternion(q.x, q.y, q.z, q.w)


def _unwrap_from(theta: np.ndarray, start: float) -> np.ndarray:
    if theta.size == 0:
        return theta
    out = np.unwrap(theta)
    return out + (start + wrap_angle(out[0] - start) - out[0])


def _held(times: np.ndarray, values: np.ndarray, grid: np.ndarray, before: float) -> np.ndarray:
    """Zero-order hold of ``values`` set at ``times`` sampled at ``grid`` (``before`` ahead of the first)."""
    idx = np.searchsorted(times, grid, side="right") - 1
    return np.where(idx >= 0, values[np.maximum(idx, 0)] if values.size else before, before)


def _start_time(msgs: dict, settings, start_ns: int | None) -> int:
    if start_ns is not None:
        return int(start_ns)
    items = msgs.get(settings.start_topic)
    if items:
        t = items[0][1]
        return int(t.sec) * 1_000_000_000 + int(t.nanosec)
    raise InputError(
        f"the bag has no start time on {settings.start_topic!r} (live.start_topic); give the time "
        "the leader's path started with --start-at EPOCH_SECONDS"
    )


def _load(path: Path) -> dict:
    with np.load(path) as data:
        return {key: data[key] for key in data.files}


def _trajectories(msgs, settings, t0: int, x0, t_final: float):
    """The control grid, the states on it, the commanded speed and turn rate held, the longest pose gaps and
    whether the poses are the ground truth (the module docstring's *Poses* and *Speed*)."""
    n, T = settings.n, settings.control_period
    truth = [msgs.get(settings.topics("truth", k), []) for k in range(n)]
    use_truth = all(truth)
    source = truth if use_truth else [msgs.get(settings.topics("pose", k), []) for k in range(n)]
    kind = (
        "odometry"
        if use_truth or settings.pose_msg.endswith("Odometry")
        else "turtle"
        if settings.pose_msg == TURTLE_POSE
        else "pose"
    )
    missing = [f"R{paper_number(k)}" for k in range(n) if not source[k]]
    if missing:
        raise InputError(
            f"the bag has no poses of {', '.join(missing)} (topics like "
            f"{settings.topics('pose', 0)!r}); check live.robot_names and live.pose_topic"
        )
    last = min((_stamp(items[-1]) - t0) / 1e9 for items in source)
    t_end = min(t_final, last)
    if t_end <= T:
        raise InputError(f"the bag's poses end {last:.3f} s after the start time; nothing to score")
    K = int(math.floor(t_end / T + 1e-9))
    grid = np.arange(K + 1) * T
    states = np.empty((K + 1, n, 4))
    cmd_v, cmd_w, gaps = np.zeros((K + 1, n)), np.zeros((K + 1, n)), []
    for k in range(n):
        stamps = np.array([_stamp(item) for item in source[k]], dtype=np.int64)
        order = np.argsort(stamps, kind="stable")
        stamps = stamps[order]
        keep = np.concatenate([[True], np.diff(stamps) > 0])
        t = (stamps[keep] - t0) / 1e9
        fields = np.array([_pose_fields(source[k][i][1], kind) for i in order[keep]])
        gaps.append(float(np.max(np.diff(t))) if t.size > 1 else 0.0)
        theta = _unwrap_from(fields[:, 2], x0[k, 3])
        states[:, k, 0] = np.interp(grid, t, fields[:, 0])
        states[:, k, 1] = np.interp(grid, t, fields[:, 1])
        states[:, k, 3] = np.interp(grid, t, theta)
        commands = msgs.get(settings.topics("command", k), [])
        ct = np.array([(log - t0) / 1e9 for log, _ in commands])
        tw = [m.twist if hasattr(m, "twist") else m for _, m in commands]
        cmd_v[:, k] = _held(ct, np.array([c.linear.x for c in tw]), grid, x0[k, 2])
        cmd_w[:, k] = _held(ct, np.array([c.angular.z for c in tw]), grid, 0.0)
        if use_truth:
            speeds = np.array([source[k][i][1].twist.twist.linear.x for i in order[keep]])
            states[:, k, 2] = np.interp(grid, t, speeds)
        else:
            states[:, k, 2] = cmd_v[:, k]
    return grid, states, cmd_v, cmd_w, gaps, use_truth


def _inputs_and_modes(grid, cmd_v, cmd_w, ctrl_recs, x0, comm):
    """``(inputs, modes)`` on the grid: the controllers' own records where there are any, else from the
    commands (the module docstring's *Inputs and modes*)."""
    T, K = grid[1] - grid[0], grid.size - 1
    # from the commands: w held, u the slope of the commanded speed, rule (16) on the commanded speed
    inputs = np.stack([np.gradient(cmd_v, T, axis=0), cmd_w], axis=-1)
    modes = np.empty((K + 1, cmd_v.shape[1]), dtype=np.int8)
    modes[0] = initial_mode(x0[:, 2], comm)
    for j in range(1, K + 1):
        modes[j] = next_mode(modes[j - 1], cmd_v[j], comm)
    # ... replaced by the controllers' own records where there are any (a killed controller leaves none)
    for rec in ctrl_recs:
        ticks = rec["tick"]
        ok = ticks <= K
        for col, k in enumerate(rec["robots"]):
            got = np.zeros(K + 1, bool)
            got[ticks[ok]] = True
            u, w, mode = np.zeros(K + 1), np.zeros(K + 1), np.zeros(K + 1, np.int8)
            u[ticks[ok]], w[ticks[ok]], mode[ticks[ok]] = rec["u"][ok, col], rec["w"][ok, col], rec["mode"][ok, col]
            if not got[0]:
                mode[0] = initial_mode(x0[[k], 2], comm)[0]
            for j in range(1, K + 1):  # ticks it did not compute (slept through, or after it stopped)
                if not got[j]:
                    u[j], w[j], mode[j] = u[j - 1], w[j - 1], mode[j - 1]
            inputs[:, k, 0], inputs[:, k, 1], modes[:, k] = u, w, mode
    return inputs, modes


def read_run(
    bag_dir,
    scenario,
    settings,
    *,
    start_ns: int | None = None,
    t_final: float | None = None,
    controller_stats=(),
    emulator_stats=None,
    extra_events=(),
):
    """A recorded run as a simulation's result, with its live statistics; returns ``(SimulationResult,
    stats, events)``.

    The metrics of the result are the study's (:func:`unimarch.study.run.live_run` adds ``stats`` and the
    simulated counterpart), so a live run is scored as every run is. ``stats`` holds the ``live_*`` keys of
    :data:`LIVE_METRIC_DESCRIPTIONS` that come from the recording; ``events`` are the processes' timed events
    (holds, resumes, e-stops, command timeouts, faults), oldest first, as dictionaries with ``t`` (seconds
    since t0), ``source``, ``robot``, ``event`` and ``reason``.

    Parameters
    ----------
    bag_dir : path
        The rosbag2 MCAP directory.
    scenario, settings :
        The scenario that ran and its :class:`~unimarch.live.settings.LiveSettings` (robot names, topics).
    start_ns : int, optional
        The shared start time, if the bag does not have it.
    t_final : float, optional
        Length to score (default: the scenario's, cut to the data).
    controller_stats, emulator_stats : paths, optional
        The ``.npz`` records of the run's controller processes and emulator (``unimarch live run`` writes
        them); without them the inputs and modes are reconstructed from the commands.
    extra_events : sequence of dict, optional
        Events known to the caller (a fault it injected), merged with the processes' own.
    """
    msgs = read_bag(bag_dir)
    t0 = _start_time(msgs, settings, start_ns)
    ctrl_recs = [_load(Path(p)) for p in controller_stats]
    emu = _load(Path(emulator_stats)) if emulator_stats else None
    x0 = scenario.initial_state
    t_end = scenario.simulation.t_final if t_final is None else float(t_final)
    grid, states, cmd_v, cmd_w, gaps, use_truth = _trajectories(msgs, settings, t0, x0, t_end)
    inputs, modes = _inputs_and_modes(grid, cmd_v, cmd_w, ctrl_recs, x0, scenario.controller.commutation)
    switches = [ev for j in range(1, grid.size) for ev in switch_events(grid[j], modes[j - 1], modes[j])]
    result = SimulationResult.assemble(
        scenario.controller, scenario.path, grid, states, inputs, modes, modes[0].copy(), switches, "live"
    )
    stats, events = _live_stats(msgs, settings, t0, ctrl_recs, emu, gaps, use_truth, extra_events)
    return result, stats, events


def _ms(prefix: str, values, scale: float, keys=("p50", "p99", "max")) -> dict:
    p = percentiles(values, scale)
    return {f"{prefix}_{key}_ms": p[key] for key in keys}


def _live_stats(msgs, settings, t0, ctrl_recs, emu, gaps, use_truth, extra_events) -> dict:
    import datetime as dt

    out = {
        "live_source": "live run" if ctrl_recs else "bag",
        "live_start_time": dt.datetime.fromtimestamp(t0 / 1e9, dt.UTC).isoformat(timespec="milliseconds"),
        "live_poses_from": "ground truth" if use_truth else "poses",
    }
    events = list(extra_events)
    if ctrl_recs:
        ticks = sum(int(r["tick"].size) for r in ctrl_recs)
        misses = sum(int(r["deadline_misses"]) for r in ctrl_recs)
        late = np.concatenate([r["lateness_ns"] for r in ctrl_recs])
        compute = np.concatenate([r["compute_ns"] for r in ctrl_recs])
        per_agent = np.concatenate([r["compute_ns"] / max(1, r["robots"].size) for r in ctrl_recs])
        active = [r["active"] for r in ctrl_recs]
        age = np.concatenate([r["pose_age_ns"][a] for r, a in zip(ctrl_recs, active, strict=True)])
        p2c = np.concatenate([r["pose_to_command_ns"][a] for r, a in zip(ctrl_recs, active, strict=True)])
        out |= {
            "live_ticks": ticks,
            "live_deadline_misses": misses,
            "live_deadline_miss_share": misses / max(1, ticks + misses),
        }
        out |= _ms("live_tick_lateness", late, 1e-6)
        out["live_pose_wait_p50_ms"] = percentiles(np.concatenate([r["pose_wait_ns"] for r in ctrl_recs]), 1e-6)["p50"]
        out["live_compute_per_tick_p50_us"] = percentiles(compute, 1e-3)["p50"]
        out["live_compute_per_agent_p50_us"] = percentiles(per_agent, 1e-3)["p50"]
        out |= _ms("live_pose_age", age, 1e-6)
        out |= _ms("live_pose_to_command", p2c, 1e-6)
        for r in ctrl_recs:
            events.extend(json.loads(str(r["events"])))
    if emu is not None:
        out |= _ms("live_command_latency", emu["command_latency_ns"], 1e-6, ("p50", "p99"))
        events.extend(json.loads(str(emu["events"])))
    if ctrl_recs and emu is not None:
        sent = emu["frames_sent"]
        poses_lost = sum(
            int(sent[k] - got) for r in ctrl_recs for k, got in zip(r["pose_robots"], r["poses_received"], strict=True)
        )
        received = emu["commands_received"]
        commands_lost = sum(
            int(s - received[k]) for r in ctrl_recs for k, s in zip(r["robots"], r["commands_sent"], strict=True)
        )
        sig_sent = {int(k): int(s) for r in ctrl_recs for k, s in zip(r["robots"], r["signals_sent"], strict=True)}
        signals_lost = _signals_lost(ctrl_recs, sig_sent)
        out |= {
            "live_messages_lost": max(0, poses_lost) + max(0, commands_lost) + max(0, signals_lost),
            "live_poses_lost": poses_lost,
            "live_commands_lost": commands_lost,
            "live_signals_lost": signals_lost,
        }
    if emu is not None:
        out |= {
            "live_frames_dropped_emulated": int(emu["frames_dropped"].sum()),
            "live_frames_blacked_out": int(emu["frames_blacked_out"].sum()),
            "live_commands_dropped_emulated": int(emu["commands_dropped"].sum()),
            "live_commands_saturated": int(emu["saturated_commands"].sum()),
        }
    events.sort(key=lambda e: e["t"])
    notable = [e for e in events if e["event"] not in ("moving", "commands again")]
    out["live_watchdog_events"] = sum(
        1 for e in notable if e["event"] in ("hold", "estop") or e["reason"].startswith("command timeout")
    )
    out["live_events"] = [
        f"t={e['t']:.3f} s {e['source']}: {e['robot'] + ' ' if e['robot'] else ''}{e['event']}"
        + (f" ({e['reason']})" if e["reason"] else "")
        for e in notable
    ]
    out["live_pose_gap_max_ms"] = 1e3 * max(gaps) if gaps else None
    out["live_bag_messages"] = sum(len(v) for v in msgs.values())
    return out, events


def _signals_lost(ctrl_recs, sig_sent: dict) -> int:
    """Shared signals a follower in another process should have received from its predecessor."""
    lost = 0
    for r in ctrl_recs:
        for pred, got in zip(r["signal_parents"], r["signals_received"], strict=True):
            lost += sig_sent.get(int(pred), int(got)) - int(got)
    return lost
