"""What the three live processes share: stop on SIGTERM/SIGINT, readiness, atomic stats files, events."""

from __future__ import annotations

import json
import os
import signal
import sys
import time
from pathlib import Path

from ..atomic import save_npz_atomic
from ..atomic import write_text_atomic as write_atomic

__all__ = [
    "StopFlag",
    "set_realtime",
    "run_on_dds",
    "mark_ready",
    "wait_for_start",
    "write_atomic",
    "save_npz_atomic",
    "EventLog",
    "say",
]


class StopFlag:
    """Set by SIGTERM, SIGINT or SIGHUP; the loops check it at least once per control period."""

    def __init__(self) -> None:
        self.signal: int | None = None
        self.wakers: list = []
        for sig in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP):
            signal.signal(sig, self._handle)

    def _handle(self, signum, _frame) -> None:
        self.signal = signum
        for wake in self.wakers:
            try:
                wake()
            except Exception:  # noqa: BLE001 - a handler must never raise
                pass

    def __bool__(self) -> bool:
        return self.signal is not None

    @property
    def name(self) -> str:
        return signal.Signals(self.signal).name if self.signal else ""


def set_realtime(priority: int, who: str) -> bool:
    """Run this process under SCHED_FIFO at ``priority`` (1..99; 0 leaves the normal scheduler).

    Needs CAP_SYS_NICE (root, or an rtprio limit); without it the process says so and runs normally. The
    kernel's real-time throttling (``sched_rt_runtime_us``) still leaves other processes a share of CPU.
    """
    if priority <= 0:
        return False
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        return True
    except (PermissionError, OSError, AttributeError) as exc:
        say(who, f"cannot use SCHED_FIFO priority {priority} ({exc}); running with normal scheduling")
        return False


def run_on_dds(node, scenario, settings, plan) -> int:
    """Run ``node(scenario, settings, plan, participant).run()`` on its own DDS participant, real-time first
    (DDS's threads inherit the policy) and the participant closed however it ends; returns the exit code.

    ``node.compile_before_realtime(scenario, settings, plan)``, where the node has it, runs before the switch
    to SCHED_FIFO: a numba compile (seconds on a cold cache) under SCHED_FIFO holds a core that long and,
    through the kernel's real-time throttling, stalls every other real-time process on the machine (another
    run's controllers and emulator: robots stopped by their command timeout)."""
    from .transport import Participant

    compile_first = getattr(node, "compile_before_realtime", None)
    if compile_first is not None:
        compile_first(scenario, settings, plan)
    set_realtime(settings.realtime_priority, plan.name)
    participant = Participant(settings.resolved_domain_id(), settings.dds_config)
    try:
        return node(scenario, settings, plan, participant).run()
    finally:
        participant.close()


def say(who: str, message: str) -> None:
    """One progress line on stderr, prefixed with the process's role."""
    print(f"[{who}] {message}", file=sys.stderr, flush=True)


def mark_ready(path: str | Path | None) -> None:
    """Create ``path`` (atomically) once the process is set up and warmed up."""
    if path:
        write_atomic(Path(path), f"{os.getpid()}\n")


def wait_for_start(path: Path, stop: StopFlag, timeout: float = 120.0) -> int | None:
    """The start time (ns since the epoch) written into ``path`` by the supervisor of a run, once it appears;
    None if stopped or timed out first (every process is ready before the supervisor picks the time)."""
    end = time.monotonic() + timeout
    while not stop and time.monotonic() < end:
        try:
            return int(Path(path).read_text(encoding="utf-8").split()[0])
        except (OSError, IndexError, ValueError):
            time.sleep(0.005)
    return None


class EventLog:
    """Timed events (watchdog holds and resumes, e-stop, signals, timeouts), also echoed on stderr."""

    def __init__(self, who: str, start_ns: int = 0) -> None:
        self.who, self.start_ns, self.events = who, start_ns, []

    def add(self, kind: str, robot: str = "", reason: str = "", *, stamp_ns: int | None = None) -> None:
        stamp = time.time_ns() if stamp_ns is None else stamp_ns
        t = (stamp - self.start_ns) / 1e9
        self.events.append(
            {
                "t": round(t, 6),
                "stamp_ns": int(stamp),
                "source": self.who,
                "robot": robot,
                "event": kind,
                "reason": reason,
            }
        )
        say(self.who, f"t = {t:+.3f} s {robot + ' ' if robot else ''}{kind}{': ' + reason if reason else ''}")

    def to_json(self) -> str:
        return json.dumps(self.events)
