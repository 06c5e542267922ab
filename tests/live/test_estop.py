"""An e-stop is never lost: every e-stop reader (controller, emulator, recorder) gets it from any publisher
a ROS 2 user would use, and the robots stop within 2 control periods.

The publishers are **independent** of the project's code: their own ``std_msgs/msg/Bool`` type definition
with cyclonedds-python, their own QoS, Cyclone's default configuration (what a default ROS 2 node with
rmw_cyclonedds uses), each in a fresh participant so that every trial races discovery as a new
``ros2 topic pub`` process does:

* ``once``: reliable + volatile, waits until it has matched a reader of the project (not one of the test's
  sniffers), writes once, lingers 0.3 s, leaves (``ros2 topic pub --once``; a best-effort reader drops such
  a sample in about half the trials);
* ``latched``: reliable + transient local, waits for a reader of the project as ``once`` does (as
  ``ros2 topic pub --once --qos-durability transient_local`` does), writes once and lingers; the readers it
  had not matched then get the sample from its history (a writer that left before any reader matched it,
  0.3 s beside CPU hogs, had delivered it to nobody);
* ``best_effort``: best effort + volatile, waits for a match, then writes at 10 Hz for 0.3 s
  (``ros2 topic pub -r 10 --qos-reliability best_effort``; one best-effort sample can always be lost).

Everything runs inside a private network namespace (only ``lo``).
"""

import json
import os
import signal
import subprocess
import sys
import threading
import time

import pytest

pytest.importorskip("cyclonedds.domain")
pytest.importorskip("mcap_ros2.decoder")

from unimarch.live.netns import private_network_available, run_in_private_network  # noqa: E402

T = 0.02  # paper-4.3's control period
TRIALS = ["once"] * 20 + ["latched"] * 3 + ["best_effort"] * 3


def run_inside(name: str, *args: str, timeout: float = 240.0) -> dict:
    ok, why = private_network_available()
    if not ok:
        pytest.skip(f"needs a private network namespace: {why}")
    done = run_in_private_network(
        [sys.executable, __file__, name, *args], capture_output=True, text=True, timeout=timeout
    )
    assert done.returncode == 0, done.stderr[-4000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


# ------------------------------------------------------------------------------ the independent publisher
def independent_publisher():
    """Reads one kind per stdin line; for each a fresh participant publishes ``data: true`` as that kind,
    prints ``<write stamp ns>``, lingers, leaves and prints ``done``."""
    from dataclasses import dataclass

    from cyclonedds.core import Policy, Qos
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.idl import IdlStruct
    from cyclonedds.pub import DataWriter
    from cyclonedds.topic import Topic
    from cyclonedds.util import duration

    @dataclass
    class Bool(IdlStruct, typename="std_msgs::msg::dds_::Bool_"):
        data: bool = False

    for line in sys.stdin:
        kind = line.strip()
        if not kind:
            continue
        reliability = (
            Policy.Reliability.BestEffort
            if kind == "best_effort"
            else Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100))
        )
        durability = Policy.Durability.TransientLocal if kind == "latched" else Policy.Durability.Volatile
        qos = Qos(
            reliability,
            durability,
            Policy.History.KeepLast(1),
            Policy.DataRepresentation(use_cdrv0_representation=True),
        )
        participant = DomainParticipant(0)
        writer = DataWriter(participant, Topic(participant, "rt/estop", Bool), qos=qos)
        end = time.monotonic() + 30
        while not _matched_a_project_reader(writer):
            assert time.monotonic() < end, "no reader matched the e-stop publisher"
            time.sleep(0.001)
        stamp = time.time_ns()
        writer.write(Bool(data=True))
        print(stamp, flush=True)
        if kind == "best_effort":
            for _ in range(3):
                time.sleep(0.1)
                writer.write(Bool(data=True))
        else:
            time.sleep(0.3)
        participant.__del__()  # deletes the participant and its writer now, as an exiting process would
        print("done", flush=True)


#: USER_DATA of the test's own sniffing readers (the oracle of a sample's arrival, see :func:`sniff`)
SNIFFER_TAG = b"test_estop_sniffer"


def _matched_a_project_reader(writer) -> bool:
    """Whether the writer has matched a reader other than the test's sniffers: ``ros2 topic pub --once``
    waits for one subscriber, and with the project's processes the only subscribers it writes as soon as it
    has found one of them. Counting a sniffer would let it write when only the oracle had been matched, and
    no e-stop reader would get the volatile sample (as with any other subscriber, see docs/live.md)."""
    from cyclonedds.core import Policy

    try:
        handles = writer.get_matched_subscriptions()
    except IndexError:  # cyclonedds-python 11.0: a reader matched between its count and its list; poll again
        return False
    for handle in handles:
        try:
            sub = writer.get_matched_subscription_data(handle)
        except Exception:  # noqa: BLE001 - a reader gone meanwhile
            continue
        data = sub.qos[Policy.Userdata].data if sub is not None and Policy.Userdata in sub.qos else b""
        if SNIFFER_TAG not in bytes(data or b""):
            return True
    return False


# ------------------------------------------------------------------------------------------ the harness
def sniff(quit_, arrivals):
    """The arrival of every e-stop sample at this process: Cyclone delivers a sample to all readers of a
    process (one DDSI instance per domain) in one go, so independent readers here (their own Bool, reliable
    and best effort, blind to this process's own writers) wake when the node's readers get it."""
    from dataclasses import dataclass

    from cyclonedds.core import InstanceState, Policy, Qos, ReadCondition, SampleState, ViewState, WaitSet
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.idl import IdlStruct
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic

    @dataclass
    class Bool(IdlStruct, typename="std_msgs::msg::dds_::Bool_"):
        data: bool = False

    participant = DomainParticipant(0)
    topic = Topic(participant, "rt/estop", Bool)
    waitset = WaitSet(participant)
    readers = []
    for reliability in (Policy.Reliability.Reliable(max_blocking_time=0), Policy.Reliability.BestEffort):
        qos = Qos(
            reliability,
            Policy.Durability.Volatile,
            Policy.History.KeepLast(8),
            Policy.IgnoreLocal.Process,
            Policy.Userdata(SNIFFER_TAG),
            Policy.DataRepresentation(use_cdrv0_representation=True),
        )
        reader = DataReader(participant, topic, qos=qos)
        waitset.attach(ReadCondition(reader, SampleState.Any | ViewState.Any | InstanceState.Any))
        readers.append(reader)
    while not quit_.is_set():
        if waitset.wait(10_000_000):
            now = time.time_ns()
            if any(sample.data for reader in readers for sample in reader.take(N=16)):
                arrivals.append(now)


def node(role: str):
    """A long-lived controller or emulator (the project's classes, their own sleep and take) answering the
    orchestrator on stdin: ``reset`` (moving robots, latch cleared) and ``report SINCE_NS``."""
    import numpy as np

    from unimarch.config.presets import load_preset
    from unimarch.live.controller import Controller, ControlPlan
    from unimarch.live.emulator import Emulator, EmulatorPlan
    from unimarch.live.process import set_realtime
    from unimarch.live.settings import live_settings
    from unimarch.live.transport import Participant

    set_realtime(10, role)  # as the docs advise for a lab (root here: the namespace is the caller's)
    sc = load_preset("paper-4.3")
    settings = live_settings(sc, overrides={"dds_config": "environment"})
    now = time.time_ns()
    quit_, arrivals = threading.Event(), []
    if role == "controller":
        obj = Controller(
            sc, settings, ControlPlan(hosted=(0, 1, 2), start_ns=now, t_final=600.0), Participant(0, "environment")
        )

        def loop():
            k = 0
            while not quit_.is_set():
                k += 1
                obj.wait_until(obj.t0_mono + k * obj.T_ns)
    else:
        obj = Emulator(sc, settings, EmulatorPlan(start_ns=now, t_final=600.0), Participant(0, "environment"))

        def loop():
            while not quit_.is_set():
                obj.waiter.wait(5_000_000)
                obj.take_estop()

    obj.set_start(now)
    threads = [
        threading.Thread(target=loop, daemon=True),
        threading.Thread(target=sniff, args=(quit_, arrivals), daemon=True),
    ]
    for th in threads:
        th.start()
    print("ready", flush=True)
    for line in sys.stdin:
        cmd, *args = line.split()
        if cmd == "reset":
            if role == "controller":
                obj.core.estop = False
            else:
                obj.estopped = False
                for i in range(obj.n):
                    obj.world.command(i, 0.2, 0.1)
                    obj.stopped[i] = False
                    obj.last_rx[i] = 1e9  # no command timeout meanwhile
            mark = len(obj.events.events)
            print("ok", flush=True)
        elif cmd == "report":
            since = int(args[0])
            hits = [e["stamp_ns"] for e in obj.events.events[mark:] if e["event"] == "estop"]
            stopped = (
                bool(obj.core.estop)
                if role == "controller"
                else bool(np.all(obj.world.set_v == 0) and np.all(obj.world.set_w == 0))
            )
            print(
                json.dumps(
                    {
                        "stop": hits[0] if hits else None,
                        "stopped": stopped,
                        "arrived": min((a for a in arrivals if a >= since), default=None),
                    }
                ),
                flush=True,
            )
    quit_.set()
    for th in threads:
        th.join(2)


def _die_with_parent() -> None:
    """In a child: SIGKILL when the parent (this script) dies, so a failed or timed-out trial run leaves no
    controller, emulator or recorder behind."""
    import ctypes

    ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG


def inside_trials(bag_dir: str):
    """A controller process, an emulator process and a recorder process stay up; the independent
    publisher sends one e-stop per trial; before each, the controller's and emulator's latches are reset."""
    env = {**os.environ, "CYCLONEDDS_URI": ""}
    ready = bag_dir + ".ready"
    children = []
    recorder = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "unimarch",
            "live",
            "record",
            "--preset",
            "paper-4.3",
            "--dds-config",
            "environment",
            "--out",
            bag_dir,
            "--ready-file",
            ready,
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        preexec_fn=_die_with_parent,
    )
    children.append(recorder)

    def spawn(*args):
        proc = subprocess.Popen(
            [sys.executable, __file__, *args],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=None if args[0] == "independent_publisher" else subprocess.DEVNULL,  # its failure is shown
            text=True,
            env=env,
            preexec_fn=_die_with_parent,
        )
        children.append(proc)
        return proc

    try:
        trials = _trials(recorder, spawn, ready)
        recorder.send_signal(signal.SIGINT)
        recorder.wait(20)
    finally:
        for proc in children:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    print(json.dumps({"trials": trials, "bag": read_estops(bag_dir)}))


def _trials(recorder, spawn, ready) -> list:
    nodes = {role: spawn("node", role) for role in ("controller", "emulator")}
    publisher = spawn("independent_publisher")

    def ask(proc, text):
        proc.stdin.write(text + "\n")
        proc.stdin.flush()
        return proc.stdout.readline().strip()

    for proc in nodes.values():
        assert proc.stdout.readline().strip() == "ready"
    end = time.monotonic() + 60
    while not os.path.exists(ready):
        assert recorder.poll() is None and time.monotonic() < end, recorder.stderr.read() if recorder.poll() else ""
        time.sleep(0.01)
    time.sleep(0.5)
    trials = []
    for kind in TRIALS:
        for proc in nodes.values():
            assert ask(proc, "reset") == "ok"
        stamp = int(ask(publisher, kind))
        assert publisher.stdout.readline().strip() == "done"
        time.sleep(0.05)
        trial = {"kind": kind, "written": stamp}
        for role, proc in nodes.items():
            # a sample that reached only the recorder comes to the nodes by its relay, and the recorder is not
            # real-time: beside CPU hogs give it up to 2 s (the stop is still checked against the arrival)
            deadline = time.monotonic() + 2.0
            while (got := json.loads(ask(proc, f"report {stamp}")))["stop"] is None and time.monotonic() < deadline:
                time.sleep(0.05)
            trial[role] = {
                k: (v - stamp if isinstance(v, int) and not isinstance(v, bool) else v) for k, v in got.items()
            }
        trials.append(trial)
    for proc in (*nodes.values(), publisher):
        proc.stdin.close()
        proc.wait(10)
    return trials


def read_estops(bag_dir: str) -> list:
    """Log times of the e-stop messages with data true, read with mcap + mcap-ros2 directly."""
    from pathlib import Path

    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    (file,) = Path(bag_dir).glob("*.mcap")
    with file.open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        return [m.log_time for _, _, m, decoded in reader.iter_decoded_messages(topics=["/estop"]) if decoded.data]


# ------------------------------------------------------------------------------------------ the test
@pytest.mark.slow
def test_an_estop_from_one_shot_latched_and_best_effort_publishers_is_never_lost(tmp_path):
    out = run_inside("inside_trials", str(tmp_path / "bag"))
    trials, bag = out["trials"], out["bag"]
    assert len(trials) == len(TRIALS)
    print(json.dumps(trials))
    for trial in trials:
        for role in ("controller", "emulator"):
            got = trial[role]
            # received: zero commands sent (controller), the robots' set-points zero (emulator) ...
            assert got["stop"] is not None and got["stopped"], trial
            # ... within 2 control periods of its arrival at that process. The sniffer is a participant of
            # its own: a one-shot writer that has matched only the node's participant sends its volatile
            # sample there alone, and the node relays it to the other processes, so the sniffer can miss it
            # (2 of 1040 process-trials in 20 runs beside two CPU hogs; those nodes stopped 11 ms after the
            # write). The write is then the only known lower bound of the arrival, which makes the check
            # stricter, not weaker.
            arrived = got["arrived"] if got["arrived"] is not None else 0  # times are relative to the write
            assert got["stop"] - arrived <= 2 * T * 1e9, trial
        # and the bag holds it, logged within 0.5 s of the first stop: not a window after the write, because
        # beside CPU hogs the publisher (not real-time) sent its sample 0.6 s late, and the nodes and the
        # recorder got it at the same time
        first_stop = min(trial[role]["stop"] for role in ("controller", "emulator"))
        near = [log - trial["written"] for log in bag if -1e9 <= log - trial["written"] <= 5e9]
        assert any(0 <= t <= first_stop + 0.5e9 for t in near), (
            f"{trial}: bag log times - write (ms) {[t // 10**6 for t in near]}"
        )


if __name__ == "__main__":
    globals()[sys.argv[1]](*sys.argv[2:])
