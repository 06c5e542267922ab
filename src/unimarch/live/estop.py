"""``unimarch live estop``: publish the emergency stop (``std_msgs/Bool`` true on ``live.estop_topic``).

Made for a cold start: it imports only cyclonedds and the Bool message's code (no numpy, no scenario
beyond its ``[live]`` keys ``estop_topic``, ``domain_id``, ``dds_config``), and writes before discovery
is complete (the latched sample reaches each reader as soon as it is matched). A real e-stop is still a
process started beforehand or hardware: see docs/live.md for what a cold start costs.

The topic is reliable and TRANSIENT_LOCAL: a controller that starts while this process still runs gets the
stop too. Controllers latch it (their robots stay stopped until the controller is restarted), so this
process may exit once its readers have acknowledged it; by default it stays until SIGINT/SIGTERM so that
late joiners are stopped as well.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from .cdr import encode_bool
from .process import StopFlag, mark_ready, say, wait_for_start, write_atomic

__all__ = ["EstopPlan", "run_estop"]


@dataclass(frozen=True, kw_only=True)
class EstopPlan:
    at_ns: int | None = None  # publish at this wall-clock time (None: now)
    after_start: float | None = None  # ... or this long after the start time read from start_file
    start_file: Path | None = None
    duration: float | None = None  # then stay this long (None: until SIGINT/SIGTERM)
    ready: Path | None = None
    stats: Path | None = None


def run_estop(settings, plan: EstopPlan) -> int:
    from .transport import Participant, RawWriter

    stop = StopFlag()
    participant = Participant(settings.resolved_domain_id(), settings.dds_config)
    try:
        writer = RawWriter(
            participant, settings.estop_topic, "std_msgs/msg/Bool", reliable=True, depth=1, transient_local=True
        )
        scheduled = plan.at_ns is not None or plan.after_start is not None
        if scheduled:  # a pre-started e-stop pays for the clock module before it says it is ready
            from .clock import ClockMap, sleep_until

            clock = ClockMap.measure()
        mark_ready(plan.ready)
        at = plan.at_ns
        if plan.after_start is not None:
            start = wait_for_start(plan.start_file, stop)
            if start is None:
                return 1
            at = start + int(plan.after_start * 1e9)
        if scheduled:
            target = clock.to_monotonic(at)
            while not stop and time.monotonic_ns() < target:
                sleep_until(min(target, time.monotonic_ns() + 50_000_000))
            if stop:
                return 0
        stamp = time.time_ns()
        writer.write(encode_bool(True))
        if plan.stats is not None:
            write_atomic(plan.stats, f"{stamp}\n")
        say("estop", f"emergency stop published on {settings.estop_topic} to {writer.matched()} reader(s)")
        writer.wait_for_acks(1.0)
        end = None if plan.duration is None else time.monotonic() + plan.duration
        while not stop and (end is None or time.monotonic() < end):
            time.sleep(0.05)
        return 0
    finally:
        participant.close()
