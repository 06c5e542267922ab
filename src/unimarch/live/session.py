"""``unimarch live run``: emulator, controllers and recorder as separate processes, supervised to the end.

Life of a run
-------------
1. Every process is started in its own process group (``start_new_session``) with ``PR_SET_PDEATHSIG``
   set to SIGTERM, so even a supervisor killed with SIGKILL takes its children with it. Each builds its
   DDS endpoints, warms up, and creates its *ready* file.
2. When all are ready the supervisor picks the shared start time ``t0`` (a little ahead, so discovery is
   done) and writes it into the *start* file they all wait for: no guessing of start-up times.
3. The controllers stop by themselves at ``t0 + t_final`` (sending zero commands); faults are injected at
   their times (``kill``: SIGKILL to the process group of the controller hosting a robot; ``blackout``:
   the emulator withholds a robot's frames; ``estop``: a ``live estop`` process publishes the e-stop).
4. Then the emulator and the e-stop process get SIGTERM, and the recorder last (so it records the final
   zero commands). A process that has not exited ``grace`` seconds (10) after SIGTERM gets SIGKILL, group
   and all (a loaded machine can take seconds to shut an interpreter down; a killed recorder loses its
   bag). The same clean-up runs on any error and when the supervisor itself gets SIGINT or SIGTERM, so no
   process of a run outlives it.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import InputError, SimulationError
from ..model.formation import paper_number
from .process import say, write_atomic

__all__ = ["Fault", "parse_fault", "LiveSession", "SessionRecord"]

_PR_SET_PDEATHSIG = 1


@dataclass(frozen=True)
class Fault:
    """A fault to inject: ``kill`` (robot, at), ``blackout`` (robot, at, until) or ``estop`` (at)."""

    kind: str
    at: float
    robot: int | None = None
    until: float | None = None

    def describe(self) -> str:
        who = f" R{paper_number(self.robot)}" if self.robot is not None else ""
        span = f"-{self.until:g}" if self.until is not None else ""
        return f"{self.kind}{who} at {self.at:g}{span} s"


def parse_fault(text: str, settings) -> Fault:
    """``kill:R2@1.5``, ``blackout:R2@1.0-2.0`` or ``estop@2.0`` (times in seconds after t0)."""
    kind, _, rest = text.partition(":")
    if kind.startswith("estop"):
        _, at_sign, when = text.partition("@")
        try:
            at = float(when)
        except ValueError:
            at = -1.0
        if not at_sign or at < 0:
            raise InputError(f"--fault estop expects estop@SECONDS, e.g. estop@2.0; got {text!r}")
        return Fault("estop", at)
    robot, at_sign, when = rest.partition("@")
    if kind not in ("kill", "blackout") or not at_sign:
        raise InputError(
            f"--fault must be kill:ROBOT@T, blackout:ROBOT@FROM-TO or estop@T (seconds after the start); got {text!r}"
        )
    index = settings.robot_index(robot)
    if kind == "kill":
        try:
            at = float(when)
        except ValueError:
            raise InputError(f"--fault kill expects kill:ROBOT@SECONDS; got {text!r}") from None
        if at < 0:
            raise InputError(f"--fault kill time must be >= 0; got {text!r}")
        return Fault("kill", at, index)
    start, dash, end = when.partition("-")
    try:
        t0, t1 = float(start), float(end)
    except ValueError:
        raise InputError(f"--fault blackout expects blackout:ROBOT@FROM-TO; got {text!r}") from None
    if not dash or not 0 <= t0 < t1:
        raise InputError(f"--fault blackout needs 0 <= FROM < TO; got {text!r}")
    return Fault("blackout", t0, index, t1)


def _die_with_parent(parent: int):
    libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)

    def setup() -> None:  # runs in the child between fork and exec
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
        if os.getppid() != parent:  # the parent died before prctl took effect
            os._exit(1)

    return setup


@dataclass
class Child:
    role: str
    name: str
    argv: list[str]
    log: Path
    ready: Path
    stats: Path
    robots: tuple[int, ...] = ()
    popen: subprocess.Popen | None = None
    killed_at: int | None = None

    @property
    def alive(self) -> bool:
        return self.popen is not None and self.popen.poll() is None

    def signal_group(self, sig: int) -> None:
        if self.popen is None:
            return
        try:
            os.killpg(self.popen.pid, sig)
        except (ProcessLookupError, PermissionError):
            pass

    def tail(self, lines: int = 15) -> str:
        try:
            return "\n".join(self.log.read_text(encoding="utf-8", errors="replace").splitlines()[-lines:])
        except OSError:
            return ""


@dataclass
class SessionRecord:
    """What happened: the start time, the processes, faults with their wall-clock times."""

    start_ns: int
    children: list[Child]
    events: list[dict] = field(default_factory=list)

    def stats_of(self, role: str) -> list[Path]:
        return [c.stats for c in self.children if c.role == role and c.stats.exists()]


class LiveSession:
    """Supervise one live run (see the module docstring).

    Parameters
    ----------
    scenario_file : Path
        The resolved scenario (overrides applied) every process loads.
    scenario, settings :
        The same scenario and its :class:`~unimarch.live.settings.LiveSettings`.
    workdir : Path
        Where the bag (``bag/``) and the processes' logs and records (``live/``) go.
    split : bool
        One controller process per robot (default: one process hosts all).
    faults : sequence of Fault
    cli_options : list of str
        Options every child gets (``--domain-id``, ``--dds-config``).
    record : bool
        Start the recorder (``live run`` always does; benchmarks may not).
    env : dict, optional
        The children's environment (default: this process's).
    """

    def __init__(
        self,
        scenario_file: Path,
        scenario,
        settings,
        workdir: Path,
        *,
        t_final: float,
        split: bool = False,
        faults=(),
        cli_options=(),
        lead: float = 0.6,
        grace: float = 10.0,
        ready_timeout: float = 90.0,
        record: bool = True,
        env: dict | None = None,
    ) -> None:
        self.scenario, self.settings = scenario, settings
        self.t_final, self.faults, self.lead, self.grace = float(t_final), list(faults), lead, grace
        self.ready_timeout = ready_timeout
        self.live_dir = workdir / "live"
        self.live_dir.mkdir(parents=True, exist_ok=True)
        self.bag = workdir / "bag"
        self.start_file = self.live_dir / "start_time"
        base = [sys.executable, "-m", "unimarch", "live"]
        common = [str(scenario_file), *cli_options]
        children = []

        def child(role, name, extra, robots=()):
            stem = name.replace(" ", "-").replace(",", "-")
            ready, stats = self.live_dir / f"{stem}.ready", self.live_dir / f"{stem}.npz"
            argv = [*base, role, *common, "--ready-file", str(ready), *extra]
            if role in ("control", "emulate"):
                argv += ["--stats", str(stats), "--start-file", str(self.start_file)]
            children.append(Child(role, name, argv, self.live_dir / f"{stem}.log", ready, stats, tuple(robots)))

        self.env = env
        if record:
            child("record", "recorder", ["--out", str(self.bag), "--stats", str(self.live_dir / "recorder.json")])
        blackouts = [f"{f'R{paper_number(f.robot)}'}@{f.at}-{f.until}" for f in self.faults if f.kind == "blackout"]
        child("emulate", "emulator", [x for b in blackouts for x in ("--blackout", b)])
        groups = [[k] for k in range(settings.n)] if split else [list(range(settings.n))]
        for robots in groups:
            label = ",".join(f"R{paper_number(k)}" for k in robots)
            name = "controller all" if len(groups) == 1 else f"controller {label}"
            child("control", name, ["--robots", label, "--t-final", repr(self.t_final)], robots)
        for f in self.faults:
            if f.kind == "estop":
                child(
                    "estop",
                    f"estop at {f.at:g}",
                    [
                        "--after-start",
                        repr(f.at),
                        "--start-file",
                        str(self.start_file),
                        "--stamp-file",
                        str(self.live_dir / "estop_time"),
                    ],
                )
            if f.kind == "kill" and not any(f.robot in c.robots for c in children if c.role == "control"):
                raise InputError(f"--fault {f.describe()}: no controller hosts that robot")
        self.children = children

    # ---------------------------------------------------------------------------------------- processes
    def _spawn(self) -> None:
        parent = os.getpid()
        for c in self.children:
            fh = c.log.open("w", encoding="utf-8")
            try:
                c.popen = subprocess.Popen(
                    c.argv,
                    stdin=subprocess.DEVNULL,
                    stdout=fh,
                    stderr=subprocess.STDOUT,
                    start_new_session=True,
                    preexec_fn=_die_with_parent(parent),
                    env=self.env,
                )
            finally:
                fh.close()

    def _wait_ready(self) -> None:
        end = time.monotonic() + self.ready_timeout
        while True:
            for c in self.children:
                if not c.alive and not c.ready.exists():
                    raise SimulationError(
                        f"live run: the {c.name} process exited before it was ready "
                        f"(exit {c.popen.returncode}):\n{c.tail()}"
                    )
            if all(c.ready.exists() for c in self.children):
                return
            if time.monotonic() > end:
                late = ", ".join(c.name for c in self.children if not c.ready.exists())
                raise SimulationError(f"live run: {late} not ready after {self.ready_timeout:g} s")
            time.sleep(0.02)

    def _stop(self, children, sig=signal.SIGTERM) -> None:
        for c in children:
            if c.alive:
                c.signal_group(sig)
        end = time.monotonic() + self.grace
        for c in children:
            if c.popen is None:
                continue
            try:
                c.popen.wait(timeout=max(0.0, end - time.monotonic()))
            except subprocess.TimeoutExpired:
                say("live run", f"{c.name} did not stop within {self.grace:g} s of SIGTERM; SIGKILL")
                c.signal_group(signal.SIGKILL)
                c.popen.wait()
            c.signal_group(signal.SIGKILL)  # anything it may have left in its group

    def _cleanup(self) -> None:
        self._stop([c for c in self.children if c.alive])
        for c in self.children:
            if c.popen is not None and c.popen.returncode is None:
                c.popen.wait()

    def run(self) -> SessionRecord:
        """Run to the end (or until a failure); every process has exited when this returns or raises."""
        previous = {sig: signal.getsignal(sig) for sig in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP)}

        def interrupted(signum, _frame):
            raise KeyboardInterrupt(signal.Signals(signum).name)

        for sig in previous:
            signal.signal(sig, interrupted)
        try:
            self._spawn()
            self._wait_ready()
            start_ns = time.time_ns() + int(self.lead * 1e9)
            write_atomic(self.start_file, f"{start_ns}\n")
            record = SessionRecord(start_ns, self.children)
            say("live run", f"all {len(self.children)} processes ready; t0 in {self.lead:g} s, run {self.t_final:g} s")
            self._supervise(record)
            return record
        finally:
            self._cleanup()
            for sig, handler in previous.items():
                signal.signal(sig, handler)

    def _supervise(self, record: SessionRecord) -> None:
        controllers = [c for c in self.children if c.role == "control"]
        kills = sorted((f for f in self.faults if f.kind == "kill"), key=lambda f: f.at)
        end = record.start_ns + int((self.t_final + 15.0) * 1e9)
        while any(c.alive for c in controllers):
            now = time.time_ns()
            while kills and now >= record.start_ns + int(kills[0].at * 1e9):
                fault = kills.pop(0)
                target = next(c for c in controllers if fault.robot in c.robots)
                target.signal_group(signal.SIGKILL)
                target.killed_at = time.time_ns()
                record.events.append(
                    {
                        "t": (target.killed_at - record.start_ns) / 1e9,
                        "stamp_ns": target.killed_at,
                        "source": "live run",
                        "robot": f"R{paper_number(fault.robot)}",
                        "event": "fault",
                        "reason": f"SIGKILL to the {target.name} process",
                    }
                )
                say("live run", f"fault: SIGKILL to {target.name}")
            for c in self.children:
                if c.role != "control" and not c.alive:
                    raise SimulationError(
                        f"live run: the {c.name} process stopped early (exit {c.popen.returncode}):\n{c.tail()}"
                    )
            if now > end:
                raise SimulationError("live run: the controllers did not finish 15 s after t_final")
            time.sleep(0.005)
        for c in controllers:
            if c.killed_at is None and c.popen.returncode != 0:
                raise SimulationError(f"live run: the {c.name} process failed (exit {c.popen.returncode}):\n{c.tail()}")
        time.sleep(0.3)  # the recorder takes the final zero commands
        self._stop([c for c in self.children if c.role in ("emulate", "estop")])
        self._stop([c for c in self.children if c.role == "record"])
        for c in self.children:
            if c.role != "control" and c.popen.returncode not in (0, -signal.SIGTERM):
                raise SimulationError(f"live run: the {c.name} process failed (exit {c.popen.returncode}):\n{c.tail()}")
