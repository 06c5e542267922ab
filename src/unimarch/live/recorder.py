"""``unimarch live record``: every topic of the scenario's live loop into a rosbag2 MCAP directory.

Recorded: each robot's pose, ground truth, command and shared signals (velocity; acceleration under eta2),
the e-stop and the shared start time, with the QoS their publishers offer (poses best effort, the rest
reliable; a best-effort reader receives from either kind of writer). The log time of a message is its
receive time. The bag is closed on SIGTERM/SIGINT (and at ``duration``); a recorder killed with SIGKILL
leaves a bag whose last chunk is lost.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

from ..model.laws import Law
from .bag import BagWriter
from .process import StopFlag, mark_ready, say, write_atomic

__all__ = ["RecordPlan", "recorded_streams", "run_recorder"]


@dataclass(frozen=True, kw_only=True)
class RecordPlan:
    bag: Path
    duration: float | None = None  # seconds from now; None: until SIGTERM/SIGINT
    stats: Path | None = None
    ready: Path | None = None
    name: str = "record"


def recorded_streams(scenario, settings) -> list[tuple[str, str, bool, bool]]:
    """``(topic, message type, reliable publisher, transient local)`` of every stream of the loop."""
    out = []
    pose_rel = settings.pose_reliability == "reliable"
    cmd_rel = settings.command_reliability == "reliable"
    for k in range(settings.n):
        out.append((settings.topics("pose", k), settings.pose_msg, pose_rel, False))
        out.append((settings.topics("truth", k), "nav_msgs/msg/Odometry", False, False))
        out.append((settings.topics("command", k), settings.command_msg, cmd_rel, False))
        out.append((settings.topics("velocity", k), "geometry_msgs/msg/TwistStamped", True, False))
        if Law(scenario.controller.law) == Law.ETA2:
            out.append((settings.topics("acceleration", k), "geometry_msgs/msg/AccelStamped", True, False))
    out.append((settings.estop_topic, "std_msgs/msg/Bool", True, True))
    out.append((settings.start_topic, "builtin_interfaces/msg/Time", True, True))
    return out


def run_recorder(scenario, settings, plan: RecordPlan) -> int:
    """Record until SIGTERM/SIGINT (or ``plan.duration``); returns the exit code."""
    from .transport import EstopReaders, Participant, RawReader, Waiter

    stop = StopFlag()
    participant = Participant(settings.resolved_domain_id(), settings.dds_config)
    bag = BagWriter(plan.bag)
    try:
        readers, conns, attached = [], [], []
        for topic, msg, reliable, latched in recorded_streams(scenario, settings):
            # the start time is ours (transient local); the e-stop is read as the controllers read it (any
            # publisher, a one-shot `ros2 topic pub --once` included); anything else is matched by a volatile
            # best-effort reader
            if topic == settings.estop_topic:
                reader = EstopReaders(participant, topic)
                attached += reader.readers
            else:
                tl = topic == settings.start_topic
                reader = RawReader(participant, topic, msg, reliable=tl, depth=64, transient_local=tl)
                attached.append(reader)
            readers.append(reader)
            conns.append(bag.add(topic, msg, reliable=reliable, depth=1 if latched else 10, transient_local=latched))
        waiter = Waiter(participant, attached)
        stop.wakers.append(waiter.wake)
        mark_ready(plan.ready)
        say(plan.name, f"recording {len(readers)} topics into {plan.bag}")
        end = None if plan.duration is None else time.monotonic() + plan.duration
        while not stop and (end is None or time.monotonic() < end):
            waiter.wait(50_000_000)
            for reader, conn in zip(readers, conns, strict=True):
                taken = reader.take()
                # the log time is read after the take, so that it never precedes the sample's arrival (a clock
                # read before the loop over the readers did, by 14 ms beside CPU hogs)
                now = time.time_ns()
                for data in taken:
                    bag.write(conn, now, data)
                if isinstance(reader, EstopReaders):
                    reader.relay()
    finally:
        bag.close()
        participant.close()
        counts = dict(bag.counts)
        if plan.stats is not None:
            write_atomic(plan.stats, json.dumps({"messages": counts}, indent=1))
        say(plan.name, f"closed {plan.bag}: {sum(counts.values())} messages on {len(counts)} topics")
    return 0
